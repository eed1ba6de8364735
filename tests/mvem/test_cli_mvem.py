"""``jturbo mvem steady`` (issue 23): the JSON of the issue, a grid from lists, bad input -> exit 2 with one
line. In-process (jturbo.cli.main), so the compiled single-point steady solver is the one test_vep4.py uses."""

import json

import numpy as np
import pytest

from jturbo.cli import main
from jturbo.mvem import vep4
from jturbo.mvem.steady import compiled_steady_point

KEYS = ["throttle_deg", "speed_rpm", "wastegate", "converged", "p_im_Pa", "p_ic_Pa", "p_em_Pa", "omega_tc_rad_s",
        "W_air_kg_s", "torque_Nm"]


def test_steady_grid_json_matches_the_library(capsys):
    argv = ["mvem", "steady", "vep4_bounded", "--throttle-deg", "30", "90", "--speed-rpm", "3000",
            "--wastegate", "0.3", "0.6", "--json"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    pts = d["points"]
    assert list(d) == ["points"] and [list(p) for p in pts] == [KEYS] * 4
    # throttle outermost, then speed, then wastegate
    assert [(p["throttle_deg"], p["speed_rpm"], p["wastegate"]) for p in pts] == [
        (30.0, 3000.0, 0.3), (30.0, 3000.0, 0.6), (90.0, 3000.0, 0.3), (90.0, 3000.0, 0.6)]
    model, params, lim = vep4.config("vep4_bounded")
    solve = compiled_steady_point(model)
    for p in pts:
        assert p["converged"] is True
        o = solve(params, vep4.inputs(p["throttle_deg"], p["wastegate"], p["speed_rpm"]), lim["y_init"])
        for k in KEYS[4:]:
            np.testing.assert_allclose(p[k], float(o[k]), rtol=1e-12, err_msg=k)
    # physical sense: opening the wastegate lowers boost and turbo speed; opening the throttle raises air flow
    assert pts[1]["p_ic_Pa"] < pts[0]["p_ic_Pa"] and pts[3]["omega_tc_rad_s"] < pts[2]["omega_tc_rad_s"]
    assert pts[2]["W_air_kg_s"] > pts[0]["W_air_kg_s"]
    # the text table: a header and one row per point
    assert main(argv[:-1]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split() == KEYS and len(lines) == 5 and lines[1].split()[3] == "yes"


@pytest.mark.parametrize("extra, message", [
    (["vep5", "--throttle-deg", "30", "--speed-rpm", "3000"], "unknown MVEM configuration 'vep5'"),
    (["vep4", "--throttle-deg", "120", "--speed-rpm", "3000"], "--throttle-deg 120.0: throttle plate angle"),
    (["vep4", "--throttle-deg", "30", "--speed-rpm", "nan"], "--speed-rpm nan: engine speed"),
    (["vep4", "--throttle-deg", "30", "--speed-rpm", "3000", "--wastegate", "1.5"], "--wastegate 1.5: wastegate"),
    (["vep4", "--throttle-deg", "30", "--speed-rpm", "3000", "--lambda", "0"], "--lambda 0.0: lambda"),
])
def test_bad_input_exits_2_with_one_line(extra, message, capsys):
    assert main(["mvem", "steady"] + extra + ["--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jturbo: error: ") and message in err[0]


def test_a_parameter_folder_missing_a_quantity_exits_2(tmp_path, capsys):
    for f in vep4.DATA_DIR.glob("*.csv"):
        text = f.read_text()
        if f.name == vep4.SCALAR_FILE:
            text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("Turbo.inertia_tc,")) + "\n"
        (tmp_path / f.name).write_text(text)
    assert main(["mvem", "steady", str(tmp_path), "--throttle-deg", "30", "--speed-rpm", "3000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "parameter 'Turbo.inertia_tc' is missing" in err[0]


# ---- jturbo mvem simulate -------------------------------------------------------------------------------------

SIM_KEYS = ["config", "source", "duration_s", "n_samples", "rate_hz", "initial_state", "solver", "initial", "final",
            "min", "max", "files"]


def _read_traces(path):
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    data = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    return {h: data[:, i] for i, h in enumerate(head)}


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """ONE run of the built-in 'steps' scenario (throttle 30 -> 60 deg at 1 s, wastegate 0.3 -> 0.1 at 4 s)."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("sim") / "run"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["mvem", "simulate", "vep4_bounded", "--scenario", "steps", "--out", str(out), "--json"])
    return code, buf.getvalue(), out


def test_simulate_scenario_writes_the_folder_and_the_json(simulated):
    code, stdout, out = simulated
    assert code == 0
    d = json.loads(stdout)
    assert list(d) == SIM_KEYS
    assert d["files"] == ["traces.csv", "inputs.csv", "summary.json", "simulate.png"]
    assert all((out / f).is_file() for f in d["files"])
    assert json.loads((out / "summary.json").read_text()) == d
    assert d["initial_state"] == "steady state of the first input row"
    tr = _read_traces(out / "traces.csv")
    t = tr["time_s"]
    assert d["n_samples"] == t.size == 1001 and t[-1] == pytest.approx(10.0) and d["duration_s"] == pytest.approx(10.0)
    assert all(np.all(np.isfinite(v)) for v in tr.values())
    # the first sample is the root-solved steady state of the first row (independent solve)
    model, params, lim = vep4.config("vep4_bounded")
    o = compiled_steady_point(model)(params, vep4.inputs(30.0, 0.3, 3000.0), lim["y_init"])
    for k in ("p_im_Pa", "p_ic_Pa", "omega_tc_rad_s", "torque_Nm"):
        assert tr[k][0] == pytest.approx(float(o[k]), rel=1e-6)
        assert d["initial"][k] == pytest.approx(tr[k][0], rel=1e-12)
    # signs: opening the throttle fills the intake manifold within tens of ms; closing the wastegate spools up
    i = lambda s: int(round(s * 100))  # noqa: E731
    assert tr["p_im_Pa"][i(1.2)] > tr["p_im_Pa"][i(0.9)] + 5e3
    assert tr["omega_tc_rad_s"][i(9.9)] > tr["omega_tc_rad_s"][i(3.9)] + 500
    assert tr["p_ic_Pa"][i(9.9)] > tr["p_ic_Pa"][i(3.9)]
    # the wastegate position is the first-order lag (tau_wg = 0.1 s) of the command step 0.3 -> 0.1 at 4.001 s
    tau = 0.1
    for s in (4.1, 4.2, 4.5):
        expect = 0.1 + 0.2 * np.exp(-(s - 4.001) / tau)  # the 1 ms input ramp shifts it by < 1e-3
        assert tr["wastegate_position"][i(s)] == pytest.approx(expect, abs=2e-3)
    assert np.all((tr["wastegate_position"] >= 0) & (tr["wastegate_position"] <= 1))


def test_simulate_never_overwrites_and_force_replaces_only_its_own_folder(simulated, tmp_path, capsys):
    code, _, out = simulated
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    argv = ["mvem", "simulate", "vep4_bounded", "--scenario", "steps", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jturbo: error: ")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    assert main(["mvem", "simulate", "vep4_bounded", "--scenario", "steps", "--out", str(foreign), "--force"]) == 2
    capsys.readouterr()
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"] and (foreign / "notes.txt").read_text() == "keep me"


def test_simulate_from_a_csv_equals_the_scenario_it_was_written_from(simulated, tmp_path, capsys):
    _, _, out = simulated
    prof = tmp_path / "profile.csv"
    prof.write_text((out / "inputs.csv").read_text())
    new = tmp_path / "from_csv"
    assert main(["mvem", "simulate", "vep4_bounded", "--inputs", str(prof), "--out", str(new)]) == 0
    assert "wrote" in capsys.readouterr().out
    a, b = _read_traces(out / "traces.csv"), _read_traces(new / "traces.csv")
    assert list(a) == list(b)
    for k in a:
        np.testing.assert_allclose(b[k], a[k], rtol=1e-9, atol=1e-12, err_msg=k)


HEAD = "time_s,throttle_deg,wastegate,speed_rpm\n"


@pytest.mark.parametrize("text, message", [
    (HEAD + "0,30,0.3,3000\n1,30,nan,3000\n", "line 3, data row 2, column 'wastegate': not a finite number"),
    (HEAD + "0,30,0.3,3000\n0,30,0.3,3000\n", "column 'time_s': time 0 s does not increase"),
    (HEAD + "0,30,1.5,3000\n1,30,0.3,3000\n", "column 'wastegate': 1.5 is outside [0, 1]"),
    ("time_s,throttle,wastegate,speed_rpm\n0,30,0.3,3000\n", "unknown column 'throttle'"),
    (HEAD + "0,30,0.3\n", "3 fields, the header has 4"),
    (HEAD + "0,30,0.3,3000\n", "1 data row(s)"),
])
def test_simulate_bad_profile_exits_2_with_one_line_and_no_folder(text, message, tmp_path, capsys):
    prof = tmp_path / "p.csv"
    prof.write_text(text)
    out = tmp_path / "out"
    assert main(["mvem", "simulate", "vep4_bounded", "--inputs", str(prof), "--out", str(out), "--json"]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert cap.out == "" and len(err) == 1 and message in err[0], err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["p.csv"]


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "nope", "--out", "X"], "unknown scenario 'nope'"),
    (["--scenario", "steps"], "--out DIR is required"),
    (["--scenario", "steps", "--out", "X", "--rate", "0"], "--rate 0.0"),
    (["--inputs", "missing.csv", "--out", "X"], "missing.csv: cannot read the file"),
])
def test_simulate_bad_options_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["mvem", "simulate", "vep4_bounded"] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert list(tmp_path.iterdir()) == []
