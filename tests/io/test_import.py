"""`jturbo import` / `jturbo.io.import_map`: foreign tables into canonical maps (issue 19).

Truth: hand-chosen numbers converted by hand (1 lb = 0.45359237 kg exactly), spec (1.1)/(1.3)
evaluated by hand for uncorrected data.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from jturbo.cli import main
from jturbo.errors import MapValidationError
from jturbo.io import import_map, read_map, units

LBMIN = 0.45359237 / 60.0  # kg/s per lb/min, by definition of the pound

# Garrett-style digitised map: no header, flow in lb/min, speed in rpm with digitising scatter,
# pressure ratio, no efficiency. Lines near 80, 100 and 120 krpm.
GARRETT = [
    (10.0, 80300.0, 1.50), (15.0, 79800.0, 1.45), (20.0, 80100.0, 1.30),
    (14.0, 100200.0, 2.00), (20.0, 99900.0, 1.90), (26.0, 100000.0, 1.60),
    (18.0, 120000.0, 2.60), (26.0, 120500.0, 2.45), (32.0, 119600.0, 2.10),
]


def _info(capsys, path) -> dict:
    capsys.readouterr()
    assert main(["info", str(path), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture
def garrett_csv(tmp_path):
    p = tmp_path / "gt3076r_digitised.csv"
    p.write_text("".join(f"{q},{n},{pr}\n" for q, n, pr in GARRETT))
    return p


def test_unit_factors_match_hand_values():
    assert units.flow_factor("lb/min") == pytest.approx(0.45359237 / 60, rel=1e-15)
    assert units.flow_factor("lbm/s") == 0.45359237
    assert units.flow_factor("g/s") == 1e-3
    assert units.flow_factor("kg/min") == pytest.approx(1 / 60, rel=1e-15)
    assert units.convert_speed(np.array([80.0]), "krpm")[0] == 80000.0
    assert units.convert_speed(np.array([2 * math.pi]), "rad/s")[0] == pytest.approx(60.0, rel=1e-15)
    assert units.speed_target("pct", "compressor") == ("speed_corr_rel", 0.01)
    assert units.speed_target("rel", "turbine") == ("speed_corr_pct", 100.0)
    with pytest.raises(units.UnitError, match="unknown flow unit 'lb/mn'"):
        units.flow_factor("lb/mn")


def test_headerless_garrett_csv_becomes_canonical_map_and_info_shows_si_ranges(garrett_csv, tmp_path,
                                                                                capsys):
    out = tmp_path / "map.csv"
    rc = main(["import", str(garrett_csv), "--columns", "flow,speed,pressure_ratio",
               "--flow-unit", "lb/min", "--speed-unit", "rpm", "--out", str(out)])
    assert rc == 0
    d = _info(capsys, out)
    assert d["format"] == "canonical" and d["kind"] == "compressor"
    assert d["n_speed_lines"] == 3 and d["points_per_line"] == [3, 3, 3]
    assert d["flow_column"] == "mass_flow_corr_kg_s" and d["speed_column"] == "speed_corr_rpm"
    assert d["flow_range"] == pytest.approx([10.0 * LBMIN, 32.0 * LBMIN], rel=1e-14)
    assert d["flow_range"][0] == pytest.approx(0.0755987283, rel=1e-9)  # 10 lb/min, by hand
    assert d["speed_range"] == [79800.0, 120500.0]
    assert d["ratio_range"] == [1.3, 2.6]
    assert d["efficiency_range"] is None
    speeds = [ln["speed"] for ln in d["lines"]]
    assert speeds == pytest.approx([(80300 + 79800 + 80100) / 3, (100200 + 99900 + 100000) / 3,
                                    (120000 + 120500 + 119600) / 3], rel=1e-14)
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "0.0755987 .. 0.241916  [mass_flow_corr_kg_s]" in text
    assert "79800 .. 120500  [speed_corr_rpm]" in text
    m = read_map(out)
    assert not m.has_efficiency
    assert m.meta.note("import_flow_unit").startswith("lb/min")


def test_semicolon_decimal_comma_export_with_header_and_percent_efficiency(tmp_path, capsys):
    p = tmp_path / "supplier_export.csv"
    p.write_text("Drehzahl [1/min];Massenstrom [kg/min];Druckverhaeltnis;Wirkungsgrad [%]\n"
                 "80000;6,0;1,50;70,5\n80000;9,0;1,45;72,0\n80000;12,0;1,30;65,0\n"
                 "100000;8,4;2,00;71,0\n100000;12,0;1,90;74,0\n100000;15,6;1,60;66,0\n",
                 encoding="cp1252")
    out = tmp_path / "map.csv"
    rc = main(["import", str(p), "--columns",
               "speed=Drehzahl,flow=Massenstrom,pressure_ratio=Druckverhaeltnis,efficiency=Wirkungsgrad",
               "--flow-unit", "kg/min", "--speed-unit", "rpm", "--T-ref", "298", "--p-ref", "100000",
               "--out", str(out)])
    assert rc == 0
    d = _info(capsys, out)
    assert d["n_speed_lines"] == 2
    assert d["flow_range"] == pytest.approx([0.1, 0.26], rel=1e-14)  # 6 and 15.6 kg/min
    assert d["efficiency_range"] == pytest.approx([0.65, 0.74], rel=1e-14)
    assert d["ratio_range"] == [1.3, 2.0]
    assert (d["T_ref_K"], d["p_ref_Pa"]) == (298.0, 100000.0)
    m = read_map(out)
    assert m.meta.note("import_delimiter") == "semicolon, decimal comma"
    assert m.meta.note("import_efficiency") == "given in percent, divided by 100"


@pytest.mark.parametrize("sep", ["\t", "   ", " "])
def test_tab_and_blank_separated_with_decimal_comma(tmp_path, sep):
    p = tmp_path / "map.txt"
    p.write_text("".join(sep.join(f"{v}".replace(".", ",") for v in (q, n / 1000, pr)) + "\n"
                         for q, n, pr in GARRETT))
    m = import_map(p, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="krpm")
    assert m.n_lines == 3
    assert np.allclose(m.flow, [g[0] * LBMIN for g in GARRETT], rtol=1e-14, atol=0)
    assert np.allclose(m.speed, [g[1] for g in GARRETT], rtol=1e-14, atol=0)


def test_positional_columns_with_header_skip_and_name_match(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("point,N,W,PR\n" + "".join(f"{i},{n},{q},{pr}\n" for i, (q, n, pr) in enumerate(GARRETT)))
    a = import_map(p, columns="skip,speed,flow,pr", flow_unit="lb/min", speed_unit="rpm")
    b = import_map(p, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="rpm")  # by name: W, N, PR
    assert np.array_equal(a.flow, b.flow) and np.array_equal(a.speed, b.speed)
    assert np.allclose(a.flow, [g[0] * LBMIN for g in GARRETT], rtol=1e-14, atol=0)


def test_xlsx_sheet(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("openpyxl")
    p = tmp_path / "map.xlsx"
    df = pd.DataFrame(GARRETT, columns=["Mass Flow [lb/min]", "Speed [rpm]", "PR"])
    with pd.ExcelWriter(p) as w:
        pd.DataFrame({"x": [1]}).to_excel(w, sheet_name="notes", index=False)
        df.to_excel(w, sheet_name="map", index=False)
    m = import_map(p, columns="flow=Mass Flow,speed=Speed,pressure_ratio=PR", flow_unit="lb/min",
                   speed_unit="rpm", sheet="map")
    assert m.n_lines == 3
    assert np.allclose(m.flow, [g[0] * LBMIN for g in GARRETT], rtol=1e-14, atol=0)
    with pytest.raises(MapValidationError, match="sheet 'map', line 3, column 'PR'"):
        df2 = df.astype(object)
        df2.iloc[1, 2] = "n/a"
        with pd.ExcelWriter(p) as w:
            df2.to_excel(w, sheet_name="map", index=False)
        import_map(p, columns="flow=Mass Flow,speed=Speed,pressure_ratio=PR", flow_unit="lb/min",
                   speed_unit="rpm", sheet="map")


def test_uncorrected_flow_and_speed_corrected_with_spec_1_1_and_1_3(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("".join(f"{q},{n},{pr}\n" for q, n, pr in GARRETT))
    m = import_map(p, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="rpm",
                   flow_basis="uncorrected", speed_basis="uncorrected", T_ref=298.0, p_ref=100000.0,
                   T_in=320.0, p_in=90000.0)
    # by hand: m_corr = m sqrt(320/298) / (90000/100000);  N_corr = N / sqrt(320/298)
    assert m.flow[0] == pytest.approx(10.0 * LBMIN * math.sqrt(320 / 298) / 0.9, rel=1e-14)
    assert m.speed[0] == pytest.approx(80300.0 / math.sqrt(320 / 298), rel=1e-14)
    assert (m.meta.T_ref_K, m.meta.p_ref_Pa) == (298.0, 100000.0)
    with pytest.raises(MapValidationError, match="inlet T"):
        import_map(p, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="rpm",
                   flow_basis="uncorrected", T_ref=298.0, p_ref=100000.0)


def test_speed_grouping_absorbs_digitising_scatter(garrett_csv):
    m = import_map(garrett_csv, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="rpm")
    assert m.n_lines == 3  # up to 0.6 % scatter within a line < the 1 % default tolerance
    assert list(m.line_sizes) == [3, 3, 3]


def test_tight_tolerance_splits_lines_into_single_points(garrett_csv):
    with pytest.raises(MapValidationError, match="has only 1 point"):
        import_map(garrett_csv, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="rpm",
                   speed_rel_tol=0.001)
    s = import_map(garrett_csv, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="rpm",
                   snap_speeds=True)
    assert np.array_equal(s.speed[:3], np.full(3, (80300 + 79800 + 80100) / 3))


def test_imported_map_round_trips_through_the_canonical_writer(garrett_csv, tmp_path):
    from jturbo.io import write_map

    m = import_map(garrett_csv, columns="flow,speed,pr", flow_unit="lb/min", speed_unit="rpm")
    out = write_map(m, tmp_path / "m.csv")
    assert read_map(out) == m


def _run_error(capsys, argv):
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.mark.parametrize("content, columns, expect", [
    ("10,80000,1.5\n15,80000\n", "flow,speed,pressure_ratio", ["line 2", "column '3 (ratio)'", "missing"]),
    ("10,80000,1.5\n15,80000,abc\n", "flow,speed,pressure_ratio", ["line 2", "column '3 (ratio)'",
                                                                   "'abc' is not a number"]),
    ("Flow,Speed,PR\n10,80000,1.5\n15,80000,1.4\n", "flow=Flow,speed=Speed,pressure_ratio=Ratio",
     ["line 1", "no column named 'Ratio'", "'Flow', 'Speed', 'PR'"]),
])
def test_cli_errors_name_file_line_column_and_exit_2(tmp_path, capsys, content, columns, expect):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    rc, err = _run_error(capsys, ["import", str(p), "--columns", columns, "--flow-unit", "lb/min",
                                  "--speed-unit", "rpm", "--out", str(tmp_path / "o.csv")])
    assert rc == 2 and len(err) == 1
    assert err[0].startswith(f"jturbo: error: {p}")
    for e in expect:
        assert e in err[0]
    assert not (tmp_path / "o.csv").exists()


def test_cli_unknown_unit_exits_2_with_one_line(garrett_csv, tmp_path, capsys):
    rc, err = _run_error(capsys, ["import", str(garrett_csv), "--columns", "flow,speed,pressure_ratio",
                                  "--flow-unit", "lb/mn", "--speed-unit", "rpm", "--out",
                                  str(tmp_path / "o.csv")])
    assert rc == 2 and len(err) == 1
    assert f"{garrett_csv}: --flow-unit: unknown flow unit 'lb/mn'" in err[0]
    rc, err = _run_error(capsys, ["import", str(garrett_csv), "--columns", "flow,speed,pressure_ratio",
                                  "--flow-unit", "lb/min", "--speed-unit", "kprm", "--out",
                                  str(tmp_path / "o.csv")])
    assert rc == 2 and len(err) == 1 and "--speed-unit: unknown speed unit 'kprm'" in err[0]


def test_cli_refuses_to_overwrite_without_force(garrett_csv, tmp_path, capsys):
    out = tmp_path / "o.csv"
    out.write_text("keep me")
    argv = ["import", str(garrett_csv), "--columns", "flow,speed,pressure_ratio", "--flow-unit", "lb/min",
            "--speed-unit", "rpm", "--out", str(out)]
    rc, err = _run_error(capsys, argv)
    assert rc == 2 and "--force" in err[0] and out.read_text() == "keep me"
    assert main(argv + ["--force"]) == 0 and read_map(out).n_lines == 3
