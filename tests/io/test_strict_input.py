"""Issue 18 items 5-7 and the SAE comma error of issue 19: separators and decimal commas are read or
named, implausible units and degenerate map lines are rejected at the boundary with file and line.

Each test reproduces a silent wrong result (or an unhelpful error) of the code before the fix."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from jturbo.cli import main
from jturbo.errors import MapValidationError, TimeSeriesValidationError, TraceValidationError
from jturbo.io import parse_canonical, parse_sae, read_map
from jturbo.io.timeseries import read_timeseries
from jturbo.io.traces import parse_engine, parse_trace
from jturbo.traces import EngineGeometry, validate_geometry

META = "# kind: compressor\n# T_ref_K: 298.15\n"
HEAD = ["speed_corr_rpm", "mass_flow_corr_kg_s", "pressure_ratio", "efficiency"]
#: (speed, flow, pressure ratio, efficiency): hand values of a small two-line map
POINTS = np.array([[50000.0, 0.05, 1.30, 0.60], [50000.0, 0.08, 1.28, 0.70], [50000.0, 0.11, 1.20, 0.65],
                   [80000.0, 0.09, 1.90, 0.70], [80000.0, 0.14, 1.70, 0.72]])


def table_text(points=POINTS, sep=",", decimal=".", head=HEAD, meta=META):
    def num(x):
        return repr(float(x)).replace(".", decimal)
    rows = [sep.join(num(x) for x in p) for p in points]
    return meta + sep.join(head) + "\n" + "\n".join(rows) + "\n"


def as_array(m):
    return np.column_stack([m.speed, m.mass_flow, m.pressure_ratio, m.efficiency])


def run_info(path):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["info", str(path)])
    return code, out.getvalue(), err.getvalue()


# ---- item 5: separators and decimal commas, maps -----------------------------------------------------
def test_semicolon_map_with_decimal_commas_reads_the_same_numbers():
    eu = table_text(sep=";", decimal=",", meta=META.replace("298.15", "298,15"))
    m = parse_canonical(eu)
    np.testing.assert_array_equal(as_array(m), POINTS)
    assert m.meta.T_ref_K == 298.15
    # ';' with decimal points is read as well
    np.testing.assert_array_equal(as_array(parse_canonical(table_text(sep=";"))), POINTS)


def test_decimal_commas_in_a_comma_separated_map_are_an_error_naming_the_counts():
    text = table_text(sep=",", decimal=",")
    with pytest.raises(MapValidationError, match=r"x.csv, line 4, data row 1: row has 8 fields but the header "
                                                 r"has 4 columns \(decimal comma\?") as exc:
        parse_canonical(text, path="x.csv")
    assert exc.value.line == 4


def test_a_map_mixing_decimal_commas_and_points_is_an_error():
    text = table_text(sep=";", decimal=",").replace("1,28", "1.28")
    with pytest.raises(MapValidationError, match=r"line 5, column 'pressure_ratio': '1.28' has a decimal point, "
                                                 r"but the file writes decimal commas \('50000,0' on line 4\)"):
        parse_canonical(text, path="x.csv")


def test_sae_decimal_commas_read_and_comma_separated_sae_names_the_delimiter():
    rows = ["  ".join(repr(float(x)).replace(".", ",") for x in p) for p in POINTS]
    m = parse_sae("# kind: compressor\n" + "\n".join(rows) + "\n")
    np.testing.assert_array_equal(as_array(m), POINTS)
    # issue 19: a header-less comma-separated file used to fail with "unknown column '24.95,55864,1.2065'"
    text = "# kind: compressor\n24.95,55864,1.2065\n25.95,55864,1.3\n"
    with pytest.raises(MapValidationError) as exc:
        parse_sae(text, path="garrett.txt")
    msg = str(exc.value)
    assert msg.startswith("garrett.txt, line 2: fields separated by commas ('24.95,55864,1.2065')")
    assert "unknown column" not in msg and "format='canonical'" in msg
    with pytest.raises(MapValidationError, match=r"line 2: fields separated by ';'"):
        parse_sae(text.replace(",", ";"), path="garrett.txt")


# ---- item 5: traces, engine files, time series --------------------------------------------------------
def trace_rows(n=40):
    th = -20.0 + 0.5 * np.arange(n)
    p_bar = 1.0 + 40.0 * np.exp(-(th / 8.0) ** 2) + 0.0123
    return th, p_bar


def test_semicolon_trace_with_decimal_commas_reads_the_same_pressures():
    th, p = trace_rows()
    eu = "crank_angle_deg;p_cyl_bar\n" + "\n".join(
        f"{float(a)!r};{float(b)!r}".replace(".", ",") for a, b in zip(th, p)) + "\n"
    t = parse_trace(eu, path="eu.csv")
    np.testing.assert_array_equal(t.crank_angle_deg, th)
    np.testing.assert_allclose(t.pressure_Pa, p * 1e5, rtol=1e-15)  # not the integer bar values


def test_trace_rows_with_more_fields_than_the_header_are_an_error():
    th, p = trace_rows()
    text = "crank_angle_deg,p_cyl_bar\n" + "\n".join(
        f"{float(a)!r},{float(b)!r}".replace(".", ",", 1) if i == 3 else f"{float(a)!r},{float(b)!r}"
        for i, (a, b) in enumerate(zip(th, p)))
    with pytest.raises(TraceValidationError, match=r"x.csv, line 5, data row 4: row has 3 fields but the header "
                                                   r"has 2 \(decimal comma\?"):
        parse_trace(text, path="x.csv")


GOOD_ENGINE = ("quantity,unit,value\nbore,mm,85.5\nstroke,mm,70\nconrod_length,mm,117.5\n"
               "compression_ratio,-,17\nengine_speed,rpm,3000\n")


def test_engine_file_decimal_commas():
    g, _ = parse_engine(GOOD_ENGINE.replace(",", ";").replace(".", ","), path="e.csv")
    assert g.bore_m == pytest.approx(0.0855) and g.conrod_m == pytest.approx(0.1175)
    with pytest.raises(TraceValidationError, match=r"e.csv, line 2: row has 4 fields but the header has 3 "
                                                   r"\(decimal comma\?"):
        parse_engine(GOOD_ENGINE.replace("85.5", "85,5"), path="e.csv")  # was read as 85 mm


def test_timeseries_decimal_commas_and_extra_fields(tmp_path):
    p = tmp_path / "steps.csv"
    p.write_text("time_s;pwm_pct\n0,000;20,5\n0,010;20,5\n0,020;30,25\n")
    ts = read_timeseries(p)
    np.testing.assert_array_equal(ts["pwm_pct"], [20.5, 20.5, 30.25])
    np.testing.assert_array_equal(ts.time_s, [0.0, 0.01, 0.02])
    p.write_text("time_s,pwm_pct\n0.000,20.5\n0.010,20,5\n0.020,30.25\n")
    with pytest.raises(TimeSeriesValidationError, match=r"line 3, data row 2: row has 3 field\(s\) but the "
                                                        r"header has 2 \(decimal comma\?"):
        read_timeseries(p)


# ---- item 6: plausibility of units ------------------------------------------------------------------
def test_engine_lengths_in_mm_in_a_metre_column_are_named():
    text = GOOD_ENGINE.replace("bore,mm,85.5", "bore,m,86")
    with pytest.raises(TraceValidationError, match=r"e.csv, line 2, column 'value': 'bore' is 86 m, outside the "
                                                   r"plausible range 0.01...1 m; looks like mm"):
        parse_engine(text, path="e.csv")
    with pytest.raises(TraceValidationError, match=r"bore 86 m is outside 0.01...1 m; looks like mm"):
        validate_geometry(EngineGeometry(86.0, 70.0, 117.5, 17.0))
    with pytest.raises(TraceValidationError, match=r"compression_ratio 1.2 - is outside 3...40"):
        validate_geometry(EngineGeometry(0.086, 0.07, 0.1175, 1.2))
    with pytest.raises(TraceValidationError, match=r"at most 10 crank radii"):
        validate_geometry(EngineGeometry(0.086, 0.07, 0.5, 17.0))


@pytest.mark.parametrize("row, says", [
    ("engine_speed,rpm,1.5", "looks like krpm"),
    ("fuel_lhv,J/kg,43.3", "looks like MJ/kg"),
    ("intake_pressure,Pa,1.7", "looks like bar"),
    ("intake_temperature,K,31", "looks like degC"),
])
def test_engine_quantities_in_the_wrong_unit_are_named(row, says):
    text = GOOD_ENGINE.replace("engine_speed,rpm,3000\n", "") + (row if "engine_speed" in row else
                                                                  "engine_speed,rpm,3000\n" + row) + "\n"
    with pytest.raises(TraceValidationError, match=says) as exc:
        parse_engine(text, path="e.csv")
    assert exc.value.line is not None and exc.value.column == "value"


def test_krpm_in_an_rpm_column_and_rpm_in_a_relative_column_are_errors():
    krpm = POINTS.copy()
    krpm[:, 0] /= 1000.0
    with pytest.raises(MapValidationError, match=r"x.csv, line 7, data row 4, column 'speed_corr_rpm': the top "
                                                 r"speed is 80.0 rpm, which looks like krpm"):
        parse_canonical(table_text(krpm), path="x.csv")
    rel = [h.replace("speed_corr_rpm", "speed_corr_rel") for h in HEAD]
    with pytest.raises(MapValidationError, match=r"column 'speed_corr_rel': the top relative speed is 80000.0, "
                                                 r"which looks like rpm"):
        parse_canonical(table_text(head=rel), path="x.csv")


def test_compressor_pressure_ratio_checks_and_turbine_expansion_ratio_one_is_an_error():
    low = POINTS.copy()
    low[2, 2] = 0.98  # physical (a throttling stage, gas-turbine maps' windmilling region): a warning
    m = parse_canonical(table_text(low), path="x.csv")
    assert any("1 point(s) with pressure ratio < 1 (first at data row 3)" in w for w in m.warnings)
    neg = POINTS.copy()
    neg[2, 2] = -1.2
    with pytest.raises(MapValidationError, match=r"x.csv, line 6, data row 3, column 'pressure_ratio': value "
                                                 r"-1.2 is out of range \(expected a pressure ratio p_out/p_in > 0"):
        parse_canonical(table_text(neg), path="x.csv")
    none_above = POINTS.copy()
    none_above[:, 2] = np.linspace(0.5, 0.95, len(none_above))
    with pytest.raises(MapValidationError, match=r"no point has a pressure ratio above 1: this is not a "
                                                 r"compressor map"):
        parse_canonical(table_text(none_above), path="x.csv")
    turbine = ("# kind: turbine\nspeed_corr_rpm,expansion_ratio,mass_flow_corr_kg_s\n"
               "50000,1.5,0.05\n50000,1.0,0.04\n80000,1.5,0.06\n80000,2.0,0.07\n")
    with pytest.raises(MapValidationError, match=r"line 4, data row 2, column 'expansion_ratio'.*> 1"):
        parse_canonical(turbine, path="t.csv")


# ---- item 7: degenerate lines rejected before any fit -------------------------------------------------
@pytest.mark.parametrize("edit, line, column, says", [
    (lambda a: a.__setitem__((slice(0, 3), 0), 0.0), 4, "speed_corr_rpm", "a speed > 0"),
    (lambda a: a.__setitem__((slice(0, 3), 0), -50000.0), 4, "speed_corr_rpm", "a speed > 0"),
    (lambda a: a.__setitem__((1, 1), 1e-301), 5, "mass_flow_corr_kg_s", "implausibly small"),
    (lambda a: a.__setitem__((1, 1), 0.0), 5, "mass_flow_corr_kg_s", "a flow > 0"),
    (lambda a: a.__setitem__((slice(0, 3), 0), 5.0), 4, "speed_corr_rpm", "below 0.001 x the top speed"),
])
def test_degenerate_speed_lines_and_flows_name_file_and_line(tmp_path, edit, line, column, says):
    pts = POINTS.copy()
    edit(pts)
    path = tmp_path / "bad.csv"
    path.write_text(table_text(pts))
    with pytest.raises(MapValidationError, match=says) as exc:
        read_map(path)
    assert exc.value.line == line and exc.value.column == column and exc.value.path == str(path)
    code, out, err = run_info(path)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"jturbo: error: {path}, line {line}")
