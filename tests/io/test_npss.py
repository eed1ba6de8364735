"""NPSS map-table reader (issue 19): a hand-written table checked by hand, and the pyCycle/NPSS maps of
data/maps/pycycle_npss_maps written in NPSS table syntax and compared with the independent
canonical conversion in data/maps/canonical."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd
import pytest

from jturbo.cli import main
from jturbo.errors import MapValidationError
from jturbo.io import read_map
from jturbo.io.npss import parse_npss, read_npss
from testpaths import CANONICAL, DATA

PYCYCLE = DATA / "maps" / "pycycle_npss_maps"

SMALL = """// a small NPSS compressor map
Subelement CompressorRlineMap S_map {
   NcMapDes = 1.0;  RlineMapDes = 2.0;
   Table TB_Wc(real alphaMap, real NcMap, real RlineMap) {
      alphaMap = 0.0 {
         NcMap = 0.8 { RlineMap = { 1.0, 2.0, 3.0 }
                       WcMap = { 10.0, 11.0,
                                 12.0 } }
         NcMap = 1.0 { RlineMap = { 1.0, 2.0, 3.0 }  WcMap = { 14.0, 15.0, 16.0 } }
      }
      alphaMap = 5.0 {
         NcMap = 0.8 { RlineMap = { 1.0, 2.0, 3.0 }  WcMap = { 20.0, 21.0, 22.0 } }
         NcMap = 1.0 { RlineMap = { 1.0, 2.0, 3.0 }  WcMap = { 24.0, 25.0, 26.0 } }
      }
      NcMap.interp = "lagrange3";  RlineMap.extrap = "linear";
   }
   Table TB_PR(real alphaMap, real NcMap, real RlineMap) {
      alphaMap = 0.0 {
         NcMap = 0.8 { RlineMap = { 1.0, 2.0, 3.0 }  PRmap = { 1.6, 1.5, 1.3 } }
         NcMap = 1.0 { RlineMap = { 1.0, 2.0, 3.0 }  PRmap = { 2.2, 2.0, 1.7 } }
      }
      alphaMap = 5.0 {
         NcMap = 0.8 { RlineMap = { 1.0, 2.0, 3.0 }  PRmap = { 1.7, 1.6, 1.4 } }
         NcMap = 1.0 { RlineMap = { 1.0, 2.0, 3.0 }  PRmap = { 2.3, 2.1, 1.8 } }
      }
   }
   /* no efficiency table: a valid map without efficiency */
}
"""


def test_small_map_by_hand():
    m = parse_npss(SMALL)
    assert m.kind == "compressor" and m.n_lines == 2 and not m.has_efficiency
    assert m.speed.tolist() == [0.8] * 3 + [1.0] * 3 and m.beta.tolist() == [1.0, 2.0, 3.0] * 2
    assert m.flow[0] == pytest.approx(10.0 * 0.45359237, rel=1e-15)  # lbm/s -> kg/s
    assert m.ratio.tolist() == [1.6, 1.5, 1.3, 2.2, 2.0, 1.7]
    assert m.meta.note("npss_RlineMapDes") == "2.0"
    m5 = parse_npss(SMALL, alpha=5.0, flow_unit="kg/s")
    assert m5.flow.tolist() == [20.0, 21.0, 22.0, 24.0, 25.0, 26.0] and m5.ratio[0] == 1.7


@pytest.mark.parametrize("text, match", [
    (SMALL.replace("12.0 } }", "12.0, 13.0 } }", 1), r"line 7.*'WcMap' has 4 values but 'RlineMap' has 3"),
    (SMALL.rsplit("}", 1)[0], "missing '}'"),
    (SMALL.replace("NcMap = 1.0 { RlineMap = { 1.0, 2.0, 3.0 }  PRmap = { 2.2", "NcMap = 0.9 { RlineMap = "
                   "{ 1.0, 2.0, 3.0 }  PRmap = { 2.2"), "table 'TB_PR' has another grid"),
])
def test_malformed_tables(text, match):
    with pytest.raises(MapValidationError, match=match):
        parse_npss(text)
    with pytest.raises(MapValidationError, match="alpha 2.0 is not in the map"):
        parse_npss(SMALL, alpha=2.0)


def npss_text(csv_path, compressor: bool) -> str:
    """The tidy pyCycle grid (one row per node) written in NPSS table syntax, values as in the file."""
    t = pd.read_csv(csv_path, dtype=str)
    if compressor:
        a_, n_, r_ = "alpha_map_deg", "Nc_map_frac", "Rline"
        tabs = [("TB_Wc", "WcMap", "Wc_map_lbm_s"), ("TB_PR", "PRmap", "PR_map"),
                ("TB_eff", "effMap", "eff_map_isentropic")]
        an, nn, rn = "alphaMap", "NcMap", "RlineMap"
    else:
        a_, n_, r_ = "alpha_map", "Np_map_pct", "PR_map_expansion"
        tabs = [("TB_Wp", "WpMap", "Wp_map_lbm_s"), ("TB_eff", "effMap", "eff_map_isentropic")]
        an, nn, rn = "alphaMap", "NpMap", "PRmap"
    grid = defaultdict(lambda: defaultdict(list))
    for _, r in t.iterrows():
        grid[r[a_]][r[n_]].append(r)
    out = ["Subelement CompressorRlineMap S_map {"]
    for tname, vname, col in tabs:
        out.append(f"  Table {tname}(real {an}, real {nn}, real {rn}) {{")
        for a, speeds in grid.items():
            out.append(f"    {an} = {a} {{")
            for n, pts in speeds.items():
                vals = [p[col] for p in pts]
                out += [f"      {nn} = {n} {{", f"        {rn} = {{ " + ", ".join(p[r_] for p in pts) + " }",
                        f"        {vname} = {{ " + ", ".join(vals[:5]) + ",\n          "
                        + ", ".join(vals[5:]) + " }", "      }"]
            out.append("    }")
        out += [f'    {nn}.interp = "lagrange3";', "  }"]
    return "\n".join(out + ["}"]) + "\n"


@pytest.mark.parametrize("name, n_lines", [("hbtf_hpc", 14), ("n3ref_fan", 9), ("axi5", 10)])
def test_shared_npss_compressor_maps(tmp_path, name, n_lines):
    src = PYCYCLE / f"{name}_compressor.csv"
    path = tmp_path / f"{name}.map"
    path.write_text(npss_text(src, True))
    m = read_npss(path)
    ref = read_map(CANONICAL / f"npss_{name}_compressor.csv")
    assert m.n_lines == n_lines == ref.n_lines and m.n_points == ref.n_points
    assert np.array_equal(m.speed, ref.speed) and np.array_equal(m.ratio, ref.ratio)
    assert np.array_equal(m.beta, ref.beta) and np.array_equal(m.efficiency, ref.efficiency)
    assert np.allclose(m.flow, ref.flow, rtol=1e-15, atol=0)
    first = pd.read_csv(src).iloc[0]
    assert m.flow[0] == pytest.approx(first["Wc_map_lbm_s"] * 0.45359237, rel=1e-15)


def test_shared_npss_turbine_map_and_cli(tmp_path, capsys):
    path = tmp_path / "hpt.map"
    path.write_text(npss_text(PYCYCLE / "hbtf_hpt_turbine.csv", False))
    m = read_npss(path)
    ref = read_map(CANONICAL / "npss_hbtf_hpt_turbine.csv")
    assert m.kind == "turbine" and m.n_lines == 6 and m.n_points == 120
    for f in ("speed", "mass_flow", "expansion_ratio", "efficiency"):
        assert np.array_equal(getattr(m, f), getattr(ref, f)), f
    out = tmp_path / "hpt.csv"
    assert main(["import", str(path), "--out", str(out)]) == 0
    assert read_map(out).meta.speed_column == "speed_corr_pct"
