"""``jturbo engine`` (issue 21): the data set's point with the tuned scale factors (--json keys, files,
reported scaling), a grid call, and bad input as one line with exit 2."""

from __future__ import annotations

import json

import pytest

import engine_setup as es
from jturbo.cli import main
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"
TURBINE = CANONICAL / "turbotools_fixed_turbine.csv"
ENGINE = es.HD / "engine.csv"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_engine_point_json_files_and_scaling(capsys, tmp_path):
    out_dir = tmp_path / "run"
    t = es.TURBINE_SCALING
    code, out, err = run(capsys, "engine", ENGINE, "--compressor", GT35V, "--turbine", TURBINE,
                         "--scale-c", "1,1", "--scale-t", f"{t.flow},{t.speed}", "--speed", "1500,1700",
                         "--fuel", "100.6340741,60", "--out", out_dir, "--json")
    obj = json.loads(out)
    assert len(obj["points"]) == 4
    for p in obj["points"]:
        for k in ("speed_rpm", "load", "converged", "reason", "boost_bar", "p_exhaust_bar", "turbo_rpm",
                  "air_flow_kg_s", "torque_Nm", "bsfc_g_kWh", "T_turbine_in_K", "T_turbine_out_K",
                  "compressor_extrapolated", "turbine_extrapolated", "max_balance_residual"):
            assert k in p
    assert code == (0 if all(p["converged"] for p in obj["points"]) else 1)
    p0 = obj["points"][0]
    assert p0["converged"] and p0["speed_rpm"] == 1500 and p0["load"] == pytest.approx(100.6340741)
    assert p0["max_balance_residual"] < 1e-10 and 1.2 < p0["boost_bar"] < 2.5
    assert obj["scaling"]["turbine"] == {"flow": t.flow, "speed": t.speed, "source": "given"}
    for f in ("result.json", "points.csv", "compressor_map.png", "turbine_map.png"):
        assert (out_dir / f).is_file()


@pytest.mark.parametrize("args, match", [
    (["--compressor", TURBINE, "--turbine", TURBINE], "a turbine map given as compressor"),
    (["--compressor", GT35V, "--turbine", GT35V], "a compressor map given as turbine"),
    (["--compressor", GT35V, "--turbine", TURBINE, "--speed", "-1500"], "--speed: every value must be positive"),
    (["--compressor", GT35V, "--turbine", TURBINE, "--egr", "2"], "--egr must lie in"),
])
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, args, match):
    code, out, err = run(capsys, "engine", ENGINE, *args, "--out", tmp_path / "o")
    assert code == 2 and match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("drop, match", [("n_cylinders", "n_cylinders"), ("engine_speed", "missing quantity engine_speed"),
                                         ("fuel_mass_per_cycle", "no fuel_mass_per_cycle_per_cylinder")])
def test_engine_file_missing_quantities_exit_2(capsys, tmp_path, drop, match):
    p = tmp_path / "engine.csv"
    p.write_text("\n".join(l for l in ENGINE.read_text().splitlines() if not l.startswith(drop)) + "\n")
    code, out, err = run(capsys, "engine", p, "--compressor", GT35V, "--turbine", TURBINE, "--out", tmp_path / "o")
    assert code == 2 and match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
