"""``jturbo engine`` (issue 21): the data set's point with the tuned scale factors (--json keys, files,
reported scaling), a grid call, the Cursor 8 CNG SI engine at 1100 N m (acceptance 4 from the command line:
the same engine, cylinder, air path and batch size as engine_setup.si_model, so the compiled solve is shared
and the CLI's answer is checked against the Python API's), and bad input as one line with exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

import engine_setup as es
from jturbo.engine.cylinder import Controls
from jturbo.cli import main
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"
TURBINE = CANONICAL / "turbotools_fixed_turbine.csv"
ENGINE = es.HD / "engine.csv"
#: the IVECO Cursor 8 CNG of thesis Table 3.1 as an engine file (engine_setup.CURSOR8)
CURSOR8 = """quantity,unit,value
bore,m,0.115
stroke,m,0.125
conrod_length,m,0.22
compression_ratio,-,11
n_cylinders,-,6
engine_speed,rpm,1500
ivc,deg,-150
evo,deg,130
fuel_lhv,J/kg,47000000.0
stoichiometric_air_fuel_ratio,-,17.2
"""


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


def test_si_cursor8_reaches_1100_Nm_with_the_wastegate_partly_closed(capsys, tmp_path):
    eng = tmp_path / "cursor8.csv"
    eng.write_text(CURSOR8)
    t = es.TURBINE_SCALING
    code, out, err = run(capsys, "engine", eng, "--cylinder", "si", "--compressor", GT35V, "--turbine", TURBINE,
                         "--scale-c", "1,1", "--scale-t", f"{t.flow},{t.speed}", "--wastegate-area", "6e-4",
                         "--spark", "20", "--torque", "1100", "--out", tmp_path / "si", "--json")
    obj = json.loads(out)
    p = obj["points"][0]
    assert code == 0 and p["converged"], p["reason"]
    assert obj["cylinder"] == "si" and p["load_kind"] == "torque_Nm" and p["load"] == 1100.0
    assert abs(p["torque_Nm"] / 1100.0 - 1) < 0.01 and 0.05 < p["wastegate"] < 0.95  # partly closed
    assert p["tlf"] > 0 and 1800.0 < p["T_burned_max_K"] < 3500.0 and p["max_balance_residual"] < 1e-10
    # the Python API at the wastegate opening the CLI found gives the CLI's numbers
    r = es.si_model().solve(Controls(timing_deg=20.0, wastegate=np.array([p["wastegate"]]), lambda_=1.0), 1500.0,
                            pad_to=es.BATCH)
    for key, name, scale in (("torque_Nm", "torque_Nm", 1.0), ("boost_bar", "boost_Pa", 1e-5), ("tlf", "tlf", 1.0),
                             ("bsfc_g_kWh", "bsfc_g_kWh", 1.0)):
        assert p[key] == pytest.approx(float(r.values[name][0]) * scale, rel=1e-9), key
    # stoichiometric natural gas: fuel = air / 17.2
    assert p["fuel_mg"] == pytest.approx(float(r.values["fuel_flow_kg_s"][0]) / (6 * 1500 / 120) * 1e6, rel=1e-9)
    for f in ("result.json", "points.csv", "compressor_map.png", "turbine_map.png"):
        assert (tmp_path / "si" / f).is_file()


@pytest.mark.parametrize("args, match", [
    (["--cylinder", "si", "--compressor", GT35V, "--turbine", TURBINE, "--fuel", "50"], "--fuel does not apply"),
    (["--compressor", GT35V, "--turbine", TURBINE, "--wastegate", "0.1,0.2"], "a diesel takes one opening"),
    (["--compressor", GT35V, "--turbine", TURBINE, "--wastegate", "1.5"], "--wastegate must lie in"),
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
