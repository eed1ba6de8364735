"""GasTurb beta-line map files: reader against the file text and against an independent extraction of
the same files (data/maps/gspy_gasturb_format_maps), writer round trips (issue 19)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from jturbo.cli import main
from jturbo.data import sample_path
from jturbo.errors import MapValidationError
from jturbo.io import read_map, surge_line
from jturbo.io.gasturb import beta_grid, format_gasturb, parse_gasturb, read_gasturb
from testpaths import DATA as REPO_DATA

DATA = Path(__file__).parent / "data" / "gasturb"
GSPY = REPO_DATA / "maps" / "gspy_gasturb_format_maps"


@pytest.fixture(scope="module")
def compmap():
    return read_gasturb(DATA / "compmap.map")


def test_compressor_map_matches_the_file_text(compmap):
    m = compmap
    assert m.kind == "compressor" and m.meta.name == "Sample Axial compressor map"
    assert m.n_lines == 14 and list(m.line_sizes) == [9] * 14
    assert m.meta.speed_column == "speed_corr_rel"
    assert [m.speed[m.line_points(i)[0]] for i in (0, 13)] == [0.45, 1.08]
    # file text: speed 0.45 row of Mass Flow starts 8.20000 (beta 0) and ends 4.40000 (beta 1);
    # Pressure Ratio row 1.08 ends 8.24100; Efficiency row 0.90 holds 0.87500 at beta 0.625
    i0 = m.line_points(0)  # sorted by flow: beta 1 first
    assert m.flow[i0[-1]] == 8.2 and m.beta[i0[-1]] == 0.0 and m.flow[i0[0]] == 4.4
    last = np.flatnonzero((m.speed == 1.08) & (m.beta == 1.0))[0]
    assert m.ratio[last] == 8.241
    k = np.flatnonzero((m.speed == 0.9) & (m.beta == 0.625))[0]
    assert m.efficiency[k] == 0.875
    s = surge_line(m)
    assert s.shape == (14, 2) and s[0].tolist() == [5.37436, 1.60026] and s[-1].tolist() == [20.4, 8.241]
    assert m.meta.note("gasturb_reynolds") == "Reynolds: RNI=0.1 f=1 RNI=1 f=1"


def test_compressor_map_equals_the_independent_extraction_in_shared(compmap):
    t = pd.read_csv(GSPY / "sample_axial_compmap_compressor.csv")
    assert np.array_equal(compmap.speed, t["Nc_map_rel"].to_numpy())
    assert np.array_equal(compmap.beta, t["beta"].to_numpy())
    assert np.array_equal(compmap.flow, t["Wc_map"].to_numpy())
    assert np.array_equal(compmap.ratio, t["pressure_ratio"].to_numpy())
    assert np.array_equal(compmap.efficiency, t["efficiency_isentropic"].to_numpy())
    s = pd.read_csv(GSPY / "sample_axial_compmap_surge_line.csv").to_numpy()
    assert np.array_equal(surge_line(compmap), s)


def test_turbine_map_and_the_linear_beta_pressure_ratio():
    m = read_gasturb(DATA / "turbimap.map")
    t = pd.read_csv(GSPY / "sample_turbimap_turbine.csv")
    assert m.kind == "turbine" and m.n_lines == 9 and m.n_points == 81
    assert np.array_equal(m.speed, t["Nc_map_rel"].to_numpy())
    assert np.array_equal(m.flow, t["Wc_map"].to_numpy())
    assert np.array_equal(m.efficiency, t["efficiency_isentropic"].to_numpy())
    # PR = PR_min + beta (PR_max - PR_min): 1.15 + 0.125 * (3.8 - 1.15) = 1.48125 by hand
    assert m.ratio[1] == pytest.approx(1.48125, rel=1e-15)
    assert np.allclose(m.ratio, t["pressure_ratio_derived_linear_beta"].to_numpy(), rtol=1e-15, atol=0)


def test_write_read_round_trip_is_exact(compmap):
    text = format_gasturb(compmap)
    assert text.startswith("99 Sample Axial compressor map\nReynolds: RNI=0.1 f=1 RNI=1 f=1\nMass Flow\n")
    assert parse_gasturb(text) == compmap


def test_map_without_beta_gets_arc_length_beta_lines_and_round_trips(tmp_path):
    m = read_map(sample_path())  # measured GT35V map, rpm, ragged lines, no beta
    g = beta_grid(m, n_beta=7)
    assert g.n_lines == m.n_lines and list(g.line_sizes) == [7] * m.n_lines
    for i in range(m.n_lines):
        src, dst = m.line_points(i), g.line_points(i)
        b = g.beta[dst]
        # beta 0 = the line's highest-flow (choke) point, beta 1 = its lowest-flow (surge) point
        assert g.flow[dst][b == 0.0][0] == m.flow[src][-1] and g.flow[dst][b == 1.0][0] == m.flow[src][0]
        assert g.ratio[dst][b == 1.0][0] == m.ratio[src][0]
    ref = 100000.0
    text = format_gasturb(m, n_beta=7, speed_ref_rpm=ref)
    back = parse_gasturb(text, speed_ref_rpm=ref)
    for f in ("mass_flow", "pressure_ratio", "efficiency", "beta"):
        assert np.array_equal(getattr(back, f), getattr(g, f)), f
    assert np.allclose(back.speed, g.speed, rtol=1e-15, atol=0)
    with pytest.raises(MapValidationError, match="speed_ref_rpm"):
        format_gasturb(m)


def test_wrapped_rows_and_malformed_blocks():
    text = ("99 small\nMass Flow\n 3.003 0.0\n 1.0\n 0.8 2.0 1.5\n 1.0 3.0\n 2.5\n"
            "Pressure Ratio\n 3.003 0.0 1.0\n 0.8 1.2 1.4 1.0 1.5 1.8\n")
    m = parse_gasturb(text)
    assert m.n_lines == 2 and m.flow.tolist() == [2.0, 1.5, 3.0, 2.5] and m.efficiency is None
    with pytest.raises(MapValidationError, match=r"line 4.*has 8 numbers \(expected 3 x 3 = 9"):
        parse_gasturb("99 x\nMass Flow\n 3.003 0.0 1.0\n 0.8 2.0 1.5 1.0 3.0\nPressure Ratio\n 1\n")
    with pytest.raises(MapValidationError, match="line 4.*other speeds or betas"):
        parse_gasturb("99 x\nMass Flow\n 3.003 0.0 1.0 0.8 2.0 1.5 1.0 3.0 2.5\n"
                      "Pressure Ratio\n 3.003 0.0 1.0 0.7 1.2 1.4 1.0 1.5 1.8\n")
    with pytest.raises(MapValidationError, match="line 2.*unknown block 'Torque'"):
        parse_gasturb("99 x\nTorque\n 2.002 0 1 1 1\n")


def test_cli_import_gasturb_then_info(tmp_path, capsys):
    out = tmp_path / "c.csv"
    assert main(["import", str(DATA / "compmap.map"), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["info", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_speed_lines"] == 14 and d["speed_range"] == [0.45, 1.08]
    assert d["flow_range"] == [4.4, 20.4] and d["surge_line_points"] == 14
    gt = tmp_path / "c.map"
    assert main(["import", str(DATA / "compmap.map"), "--to", "gasturb", "--out", str(gt)]) == 0
    assert read_gasturb(gt) == read_gasturb(DATA / "compmap.map")
