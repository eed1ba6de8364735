"""Trace and engine-file readers: real files read, malformed files rejected with file/line/column."""

from __future__ import annotations

import numpy as np
import pytest
from testpaths import ENGINE

from jturbo.errors import TraceValidationError
from jturbo.io.traces import parse_engine, parse_trace, read_engine, read_trace
from jturbo.traces import PressureTrace

HD, SMALL = ENGINE / "hd_diesel_6cyl_1500rpm", ENGINE / "small_diesel_3396rpm_wiebepy"
GOOD_ENGINE = ("quantity,unit,value\nbore,mm,86\nstroke,mm,70\nconrod_length,mm,117.5\ncompression_ratio,-,17\n"
               "engine_speed,rpm,3000\n")


def _trace_text(n=20, step=1.0, start=-10.0):
    rows = [f"{start + i * step:g},{1.0 + 0.1 * i:g}" for i in range(n)]
    return "crank_angle_deg,p_cyl_bar\n" + "\n".join(rows) + "\n"


def test_real_traces_and_engines_read_in_si():
    t = read_trace(HD / "pressure_trace.csv", engine=HD / "engine.csv")
    assert t.n_samples == 1440 and t.step_deg == 0.5
    assert t.crank_angle_deg[0] == -360.0 and t.crank_angle_deg[-1] == 359.5
    assert t.pressure_Pa[0] == pytest.approx(1.2078e5)
    g, op = t.geometry, t.operating
    assert (g.bore_m, g.stroke_m, g.conrod_m, g.compression_ratio) == (0.108, 0.13, 0.2097, 16.0)
    assert op.speed_rpm == 1500 and op.n_cylinders == 6
    assert op.intake_temperature_K == pytest.approx(31.17413059 + 273.15)
    assert op.fuel_mass_kg == pytest.approx(100.6340741e-6)
    assert op.fuel_energy_J == pytest.approx(100.6340741e-6 * 43.3e6)
    assert op.extra("bsfc") == pytest.approx(224 / 3.6e9)  # g/kWh -> kg/J
    g2, op2 = read_engine(SMALL / "engine.csv")
    assert g2.bore_m == pytest.approx(0.086) and op2.fuel_lhv_J_kg == pytest.approx(39191.3e3)
    assert op2.extra("initial_pressure_at_minus_120_deg") == pytest.approx(127.6e3)


def test_headerless_text_with_units_and_radians():
    th = np.radians(np.arange(-20.0, 20.0, 0.5))
    text = "\n".join(f"{a:.10f}\t{30 + 10 * np.cos(a):.6f}" for a in th)
    t = parse_trace(text, angle_unit="rad", pressure_unit="bar")
    assert np.allclose(t.crank_angle_deg, np.arange(-20.0, 20.0, 0.5), atol=1e-7)
    with pytest.raises(TraceValidationError, match=r"line 1: the file has no header.*angle_unit"):
        parse_trace(text, path="p.txt")
    with pytest.raises(TraceValidationError, match="look like radians"):
        parse_trace(text, angle_unit="deg", pressure_unit="bar")


@pytest.mark.parametrize("text, match", [
    ("angle,p_cyl_bar\n1,2\n", r"x.csv, line 1, column 'crank_angle': no crank-angle column"),
    ("crank_angle_deg,pressure\n1,2\n", r"line 1, column 'p_cyl': no pressure column"),
    (_trace_text().replace("-5,1.5", "-5,nan"), r"line 7, data row 6, column 'p_cyl_bar': value 'nan' is not finite"),
    (_trace_text().replace("-5,1.5", "-5,abc"), r"line 7, data row 6, column 'p_cyl_bar': 'abc' is not a number"),
    (_trace_text().replace("-5,1.5", "-5"), r"line 7, data row 6, column 'p_cyl_bar': row has 1 field"),
    (_trace_text().replace("-5,1.5", "-7.5,1.5"), r"line 7, data row 6, column 'crank_angle': crank angle -7.5 does not increase"),
    (_trace_text().replace("-5,1.5\n", ""), r"line 7, data row 6, column 'crank_angle': gap in crank angle: -6.0 -> -4.0"),
    (_trace_text().replace("crank_angle_deg,p_cyl_bar", "crank_angle_deg,p_cyl_Pa"), r"peak pressure 2.9 Pa.*pressure unit"),
    ("crank_angle_deg,p_cyl_bar\n1,2\n2,3\n", r"only 2 samples"),
])
def test_malformed_traces_name_line_and_column(text, match):
    with pytest.raises(TraceValidationError, match=match):
        parse_trace(text, path="x.csv")


def test_multi_cycle_trace_needs_cycle_column_and_averages():
    th = np.arange(-360.0, 360.0, 1.0)
    p = 1e5 * (2 + np.cos(np.radians(th)))
    two = np.concatenate([th, th])
    text = "crank_angle_deg,p_cyl_kPa,cycle\n" + "\n".join(
        f"{a:g},{v / 1e3:.6f},{c}" for a, v, c in zip(two, np.concatenate([p, p + 2e3]), [0] * 720 + [1] * 720))
    t = parse_trace(text)
    assert t.n_cycles == 2
    m = t.mean_cycle()
    assert m.cycle is None and np.allclose(m.pressure_Pa, p + 1e3)
    with pytest.raises(TraceValidationError, match=r"line 722, data row 721.*needs a 'cycle' column"):
        parse_trace("\n".join(line.rsplit(",", 1)[0] for line in text.splitlines()).replace(",p_cyl_kPa", ",p_cyl_kPa"))


@pytest.mark.parametrize("edit, match", [
    (lambda s: s.replace("bore,mm,86\n", ""), r"missing quantity bore"),
    (lambda s: s.replace("bore,mm,86", "bore,bar,86"), r"line 2, column 'unit': unit 'bar' is a pressure unit, but 'bore' is a length"),
    (lambda s: s.replace("bore,mm,86", "bore,inch,86"), r"line 2, column 'unit': unknown unit 'inch' for 'bore'"),
    (lambda s: s.replace("stroke,mm,70", "stroke,mm,seventy"), r"line 3, column 'value': 'seventy' is not a number"),
    (lambda s: s.replace("conrod_length,mm,117.5", "conrod_length,mm,30"), r"column 'conrod_length'.*longer than the crank radius"),
    (lambda s: s + "bore,mm,87\n", r"line 7, column 'quantity': quantity 'bore' given twice \(first on line 2\)"),
    (lambda s: s.replace("quantity,unit,value", "name,value"), r"line 1: header is 'name,value'"),
    (lambda s: s.replace("engine_speed,rpm,3000", "engine_speed,rpm"), r"line 6, column 'value': row has 2 field"),
])
def test_malformed_engine_files(edit, match):
    with pytest.raises(TraceValidationError, match=match):
        parse_engine(edit(GOOD_ENGINE), path="e.csv")


def test_engine_unknown_quantities_are_kept():
    g, op = parse_engine(GOOD_ENGINE + "swirl_ratio,-,2.1\nmystery,furlong,3\nintake_temperature,degC,40\n")
    assert op.extra("swirl_ratio") == 2.1 and op.extra("mystery") == 3.0
    assert op.intake_temperature_K == pytest.approx(313.15)
    assert np.allclose([g.bore_m, g.stroke_m, g.conrod_m, g.compression_ratio], [0.086, 0.07, 0.1175, 17.0])


def test_trace_is_a_pytree_and_windows():
    import jax

    t = read_trace(SMALL / "pressure_trace.csv", engine=SMALL / "engine.csv")
    leaves = jax.tree_util.tree_leaves(t)
    assert len(leaves) == 2 + 4  # angle, pressure, 4 geometry numbers (cycle None)
    w = t.window(-10, 10)
    assert w.n_samples == 41 and w.geometry == t.geometry
    with pytest.raises(TraceValidationError, match="holds 0 samples"):
        t.window(200, 300)
    with pytest.raises(TraceValidationError, match="no engine geometry"):
        PressureTrace.from_arrays(np.arange(10.0) * 10, np.full(10, 2e5)).require_geometry()
