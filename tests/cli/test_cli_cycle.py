"""``jturbo cycle`` (issue 20): bad input -> one-line error, exit 2, no output folder (acceptance 8); one
prediction run with the output folder, the --json keys and the net IMEP of the ideal gas-exchange loop.
(``--calibrate``: tests/engine/test_calibrate.py, which makes the one calibration run.)"""

from __future__ import annotations

import json

import numpy as np
import pytest
from cycle_fit import run_cycle_cli
from testpaths import ENGINE

from jturbo.cli.cycle import JSON_KEYS

HD = ENGINE / "hd_diesel_6cyl_1500rpm"
ENGINE = HD / "engine.csv"


run_cli = run_cycle_cli


def _engine_without(tmp_path, *names):
    lines = [ln for ln in ENGINE.read_text().splitlines() if ln.split(",")[0] not in names]
    p = tmp_path / "engine_partial.csv"
    p.write_text("\n".join(lines) + "\n")
    return p


def _bad_trace(tmp_path):
    p = tmp_path / "trace.csv"
    p.write_text("crank_angle_deg,p_cyl_bar\n-10,20\n-9.5,abc\n-9,22\n-8.5,23\n-8,24\n-7.5,25\n")
    return p


CASES = {
    "negative speed": (lambda t: ["--speed", "-1500", "--soi", "-8"], "engine_speed"),
    "EGR = 1": (lambda t: ["--soi", "-8", "--egr", "1.0"], "EGR"),
    "EGR > 1": (lambda t: ["--soi", "-8", "--egr", "1.5"], "EGR"),
    "injection before IVC": (lambda t: ["--soi", "-170"], "outside the closed cycle"),
    "injection after EVO": (lambda t: ["--soi", "130"], "outside the closed cycle"),
    "no SOI without a trace": (lambda t: [], "missing quantity soi"),
    "missing fuel mass": (lambda t: ["--soi", "-8", "--op", _engine_without(t, "fuel_mass_per_cycle_per_cylinder")],
                          "fuel_mass_per_cycle_per_cylinder"),
    "missing geometry": (lambda t: ["--soi", "-8", "--op", _engine_without(t, "stroke")], "stroke"),
    "unreadable trace": (lambda t: ["--calibrate", _bad_trace(t)], "line 3"),
    "missing trace": (lambda t: ["--calibrate", t / "nope.csv"], "nope.csv"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_one_line_exit_2_no_folder(case, tmp_path):
    """Acceptance 8: each bad input gives exit 2, one error line naming the problem, no output folder."""
    extra, needle = CASES[case]
    out_dir = tmp_path / "out"
    code, out, err = run_cli([ENGINE, *extra(tmp_path), "--out", out_dir, "--json"])
    assert code == 2, (code, err)
    assert out == ""
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("cycle [")]  # progress lines
    assert len(lines) == 1 and lines[0].startswith("jturbo: error:"), err
    assert needle in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out_dir.exists()
    assert not any(p.name.startswith(".out.tmp") for p in tmp_path.iterdir())


@pytest.fixture(scope="module")
def predicted(tmp_path_factory):
    out = tmp_path_factory.mktemp("cycle") / "run"
    code, stdout, err = run_cli([ENGINE, "--soi", "-8", "--out", out, "--json"])
    return code, stdout, err, out


def test_prediction_writes_folder_and_json(predicted):
    code, stdout, err, out = predicted
    assert code == 0, err
    obj = json.loads(stdout)
    assert list(obj)[: len(JSON_KEYS)] == list(JSON_KEYS)
    for k in JSON_KEYS[:-1]:
        assert obj[k] is not None and np.isfinite(obj[k]), k
    # the shared file gives geometry, speed, fuel, intake state, IVC/EVO, residuals: the injector and the
    # wall and exhaust pressure took defaults
    assert {"injector_holes", "rail_pressure", "wall_temperature", "exhaust_pressure"} <= set(obj["defaults_used"])
    for name in ("summary.json", "cycle.csv", "pressure.png", "heat_release.png", "zones.png"):
        assert (out / name).is_file(), name
    table = np.genfromtxt(out / "cycle.csv", delimiter=",", names=True)
    assert table["crank_angle_deg"][0] == pytest.approx(-154.0)
    assert table["crank_angle_deg"][-1] == pytest.approx(125.0)
    assert np.max(table["p_bar"]) == pytest.approx(obj["p_max_bar"], rel=1e-6)


def test_net_imep_ideal_loop_by_hand(predicted):
    """Net IMEP = closed-cycle work + the ideal loop (jturbo.engine.pumping), recomputed here from the
    written summary and trace with independent numpy geometry (exhaust pressure = intake pressure)."""
    _, stdout, _, out = predicted
    s = json.loads((out / "summary.json").read_text())
    t = np.genfromtxt(out / "cycle.csv", delimiter=",", names=True)
    B, S, L, CR = 0.108, 0.13, 0.2097, 16.0
    Vd = np.pi * B**2 / 4 * S
    Vc = Vd / (CR - 1)

    def vol(th):
        a = S / 2
        x = np.radians(th)
        return Vc + np.pi * B**2 / 4 * (L + a - a * np.cos(x) - np.sqrt(L**2 - (a * np.sin(x)) ** 2))

    pi = s["inputs"]["intake_pressure_bar"] * 1e5
    th, p = t["crank_angle_deg"], t["p_bar"] * 1e5
    n = -np.log(np.interp(125.0, th, p) / np.interp(105.0, th, p)) / np.log(vol(125.0) / vol(105.0))
    Ve, Vb, Vi = vol(125.0), vol(180.0), vol(-154.0)
    pe = s["p_evo_bar"] * 1e5
    w = s["work_J"] + pe * Ve / (n - 1) * (1 - (Ve / Vb) ** (n - 1)) + pi * (Vi - Vb)
    assert s["imep_net_bar"] == pytest.approx(w / Vd / 1e5, rel=1e-6)
    assert s["imep_net_bar"] < s["imep_gross_bar"] + 1.0  # the expansion EVO -> BDC adds < 1 bar


def test_existing_folder_is_not_overwritten(predicted, tmp_path):
    """A non-jturbo folder is refused before the work (exit 2) and left untouched."""
    d = tmp_path / "mine"
    d.mkdir()
    (d / "keep.txt").write_text("x")
    code, out, err = run_cli([ENGINE, "--soi", "-8", "--out", d])
    assert code == 2 and "jturbo: error:" in err
    assert (d / "keep.txt").read_text() == "x" and sorted(p.name for p in d.iterdir()) == ["keep.txt"]
