"""Issue 19 / 18 item 6: what ``jturbo wiebe`` tells the user.

* both pegging numbers are named for what they are (the single-zone fit's offset vs the pegging check's
  estimate, with its threshold and whether it was applied) - the old report printed "pegging offset
  +0.033 bar" and then "no significant pegging offset (-0.001 bar)";
* every Wiebe parameter is printed with its unit;
* an apparent heat release above 100 % of the fuel energy is a warning (stderr, ``warnings`` in the JSON
  and result.json), above 1.5x an error-level warning naming wrong geometry units as the likely cause;
* progress lines (reading, pegging, heat release, fit stage k/n with its cost) go to stderr only.

The CLI runs end-to-end once (module fixture, ~20-60 s); the report is rebuilt from its result.json.
"""

from __future__ import annotations

import contextlib
import io
import json
import re

import numpy as np
import pytest
from testpaths import ENGINE

from jturbo.cli import main
from jturbo.cli.wiebe import JSON_KEYS, _report
from jturbo.combustion import geometry as geo
from jturbo.combustion import heat_release as hr
from jturbo.combustion.fit import fit_burned_fraction, wiebe_to_dict
from jturbo.combustion.pegging import detect_pegging
from jturbo.combustion.wiebe import PARAM_UNITS, DoubleWiebe, SingleWiebe, burned_fraction
from jturbo.io.traces import read_engine, read_trace
from jturbo.traces import EngineGeometry

SMALL = ENGINE / "small_diesel_3396rpm_wiebepy"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("wiebe") / "small"
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["wiebe", str(SMALL / "pressure_trace.csv"), "--engine", str(SMALL / "engine.csv"),
                   "--out", str(out), "--json"])
    full = json.loads((out / "result.json").read_text())
    return {"rc": rc, "stdout": so.getvalue(), "stderr": se.getvalue(), "out": out, "full": full}


def _report_of(run):
    full = run["full"]
    obj = {k: full[k] for k in JSON_KEYS}
    return _report(obj, full, bool(full["fit"]["converged"]), run["out"])


def test_json_stdout_is_one_object_with_warnings(run):
    assert run["rc"] == 0, run["stderr"]
    obj = json.loads(run["stdout"])  # progress must not leak into stdout
    assert tuple(obj) == JSON_KEYS and isinstance(obj["warnings"], list)
    assert obj["warnings"] == run["full"]["warnings"]


def test_progress_lines_on_stderr(run):
    err = run["stderr"]
    for stage in ("reading", "pegging check", "apparent heat release", "fit stage 1/2", "fit stage 2/2",
                  "writing"):
        assert stage in err, stage
    # each fit stage reports its best cost and the RMSE it means; the final RMSE matches the fit's
    done = re.findall(r"fit stage 2/2 done .* best cost ([0-9.eE+-]+) bar\^2 \(pressure RMSE ([0-9.]+) kPa\)", err)
    assert done, err
    assert float(done[0][1]) == pytest.approx(run["full"]["rmse_kPa"], rel=0.01)
    assert "wiebe [" not in run["stdout"]


def test_apparent_heat_release_above_fuel_energy_warns(run):
    e = run["full"]["energy_balance"]
    ratio = e["q_apparent_J"] / e["fuel_energy_J"]
    assert 1.0 < ratio < 1.5  # 386.7 J of 369.5 J on this trace: the case
    (w,) = [w for w in run["full"]["warnings"] if w["code"] == "apparent_heat_release_above_fuel_energy"]
    assert w["level"] == "warning" and w["ratio"] == pytest.approx(ratio)
    assert "net of the wall heat" in w["message"] and "physically impossible" in w["message"]
    assert "warning: apparent heat release" in run["stderr"]
    # the pressure fit's TDC/pegging offsets bring it below 100 %: the warning says so
    assert 0.8 < w["ratio_with_fitted_offsets"] < 1.0 and "TDC offset" in w["message"]


def test_report_prints_every_wiebe_parameter_with_its_unit(run):
    text = _report_of(run)
    params = run["full"]["params"]
    for name in params:
        (line,) = [ln for ln in text.splitlines() if ln.strip().startswith(name + " ")]
        assert f" {PARAM_UNITS[name][0]} " in line, line
    assert run["full"]["param_units"] == {k: PARAM_UNITS[k][0] for k in params}
    assert run["full"]["param_units"]["theta_s"] == "deg ATDC" and run["full"]["param_units"]["beta"] == "-"


def test_report_names_both_pegging_numbers(run):
    text = _report_of(run)
    full = run["full"]
    peg = full["pegging"]
    assert peg["offset_used_bar"] == full["pegging_offset_bar"] == full["fit"]["pegging_offset_bar"]
    assert peg["check_significant"] is False and peg["applied_to_heat_release_bar"] == 0.0
    fitted = [ln for ln in text.splitlines() if "fitted by the single-zone model" in ln]
    check = [ln for ln in text.splitlines() if ln.strip().startswith("pegging check")]
    assert len(fitted) == 1 and f"{full['pegging_offset_bar']:+.3f} bar" in fitted[0]
    assert len(check) == 1 and f"{peg['check_offset_bar']:+.3f} bar" in check[0]
    assert f"threshold {peg['check_threshold_bar']:.3f} bar" in check[0] and "analysed as measured" in check[0]
    assert "two estimates of one offset" in text and "use the trace as measured" in text
    # no unnamed "pegging offset X bar" line any more
    assert not re.search(r"pegging offset [+-][0-9]", text)
    assert "[> 100 % of the fuel energy" in text


def test_energy_balance_warning_levels_from_hand_values():
    assert hr.energy_balance_warnings({"fuel_energy_J": 400.0, "q_apparent_J": 360.0}) == []
    assert hr.energy_balance_warnings({"fuel_energy_J": None, "q_apparent_J": 360.0}) == []
    (w,) = hr.energy_balance_warnings({"fuel_energy_J": 400.0, "q_apparent_J": 418.8})
    assert w["level"] == "warning" and w["ratio"] == pytest.approx(1.047) and "104.7 %" in w["message"]
    (e,) = hr.energy_balance_warnings({"fuel_energy_J": 400.0, "q_apparent_J": 601.0})
    assert e["level"] == "error" and "wrong units" in e["message"]
    assert hr.energy_balance_warnings({"fuel_energy_J": 400.0, "q_apparent_J": 600.0})[0]["level"] == "warning"


def test_geometry_in_m_holding_mm_values_is_an_error_level_warning():
    """Issue 18 item 6: bore 86 'm' (mm values in an m column) gave 3.9e11 J from 369 J without a word."""
    engine = read_engine(SMALL / "engine.csv")
    trace = read_trace(SMALL / "pressure_trace.csv", engine=engine)
    g = trace.geometry
    wrong = EngineGeometry(g.bore_m * 1e3, g.stroke_m * 1e3, g.conrod_m * 1e3, g.compression_ratio)
    a = hr.analyze_trace(trace.replace(geometry=wrong))
    bal = hr.energy_balance(a)
    # the volume scales by 1e9 and the heat release with it (hand truth: dQ is linear in V at fixed p)
    good = hr.analyze_trace(trace)
    assert bal["q_apparent_J"] / good.q_apparent_J == pytest.approx(1e9, rel=0.05)
    (w,) = hr.energy_balance_warnings(bal)
    assert w["level"] == "error" and w["ratio"] > 1e8
    assert "engine geometry is probably in wrong units" in w["message"]


def test_pegging_check_message_says_what_was_applied():
    G = EngineGeometry(0.108, 0.13, 0.2097, 16.0)
    th = np.arange(-150.0, 150.0 + 1e-9, 0.5)
    V = np.asarray(geo.volume(th, G))
    p = 2e5 * (V[0] / V) ** 1.35
    small = detect_pegging(th, p - 0.001e5, G, None)
    assert not small.detected and small.applied.offset_Pa == pytest.approx(0.001e5, abs=1e-3)
    assert small.threshold_Pa == pytest.approx(max(0.1e5, 0.1 * float(np.mean(p[(th >= -100) & (th <= -95)]))),
                                               rel=1e-9)
    assert "below the significance threshold" in small.message and "analysed as measured" in small.message
    assert "+0.001 bar" in small.message and "n = 1.35 on -100...-60 deg" in small.message
    big = detect_pegging(th, p - 0.5e5, G, None)
    assert big.detected and "+0.500 bar added to the measured pressure" in big.message


def test_wiebe_units_cover_every_parameter_name():
    for w in (SingleWiebe(-5.0, 40.0, 2.0), DoubleWiebe(-5.0, 3.0, 10.0, 40.0, 2.0, 1.2, 0.3)):
        assert set(wiebe_to_dict(w)) <= set(PARAM_UNITS)


def test_burned_fraction_fit_reports_its_stage_and_cost():
    th = np.arange(-20.0, 80.0, 0.5)
    truth = SingleWiebe(-2.0, 45.0, 2.2)
    x = np.asarray(burned_fraction(truth, th))
    msgs = []
    fit = fit_burned_fraction(th, x, model="single", progress=msgs.append)
    assert msgs[0].startswith("fit stage 1/1") and "cost" in msgs[-1]
    assert fit.wiebe.theta_s == pytest.approx(-2.0, abs=0.05) and fit.wiebe.duration == pytest.approx(45.0, rel=0.01)
