"""Issue 19 acceptance: on GT35V and on every shared compressor map, no protocol result is ``ok`` whose RMS
error exceeds the degeneracy threshold, every family has sanity rows, and canova's ``drop_highest`` on
GT35V (the pole of the rational flow law reached when extrapolating upward: 262 % pressure-ratio RMS, a
2.4e11 % flow RMS) is flagged with its reasons.

Families: canova (Model II with a Model I inverse, a pole), zslm (Model II) and mlp_model1 (Model I, lines
that fold); protocols drop_lowest, drop_highest and physics. One comparison per map, shared by the tests
(about 25 s for GT35V and 3 min for all maps on a cold 2-core machine, seconds per map once compiled).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from testpaths import COMPRESSOR_MAPS

import jturbo.data
from jturbo.io import read_map
from jturbo.lab.calibration import band_outputs
from jturbo.lab.compare import compare
from jturbo.lab.judge import DEGENERATE_RMS_PCT

FAMILIES = "canova,zslm,mlp_model1"
PROTOCOLS = "drop_lowest,drop_highest,physics"


def run(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return compare(read_map(path), families=FAMILIES, protocols=PROTOCOLS, curves=False, bands=False)  # statuses, not bands (tests/lab/test_bands_lab.py)


@pytest.fixture(scope="module")
def gt35v():
    return run(jturbo.data.sample_path())


def check_honest(c):
    mt = c.metrics
    mt = mt[~mt.output.isin(band_outputs())]  # the bands' calibration rows carry a value, no error statistics
    ok = mt[(mt.status == "ok") & (mt.output != "efficiency")]
    assert (ok.rms_pct <= DEGENERATE_RMS_PCT).all(), ok[ok.rms_pct > DEGENERATE_RMS_PCT]
    assert set(mt.status) <= {"ok", "degenerate", "failed", "not_applicable"}
    assert (mt[mt.status == "degenerate"].message.str.startswith("degenerate: ")).all()
    for fam in c.families:  # every family, Model I included, has applicable sanity rows
        s = c.sanity[c.sanity.family == fam]
        assert s.passed.notna().sum() >= 7, (fam, list(s.check))
    rk = c.ranking()
    for r in rk.itertuples(index=False):
        fam_rows = mt[mt.family == r.family]
        if (fam_rows.status == "degenerate").any():
            assert r.status in ("degenerate", "FAILED"), r
    order = {"ok": 0, "degenerate": 1, "FAILED": 2, "not_applicable": 3}
    assert [order[s] for s in rk.status] == sorted(order[s] for s in rk.status)


def test_gt35v_canova_drop_highest_is_degenerate_with_its_reasons(gt35v):
    mt = gt35v.metrics
    r = mt[(mt.family == "canova") & (mt.protocol == "drop_highest")].set_index("output")
    assert r.loc["pressure_ratio", "rms_pct"] == pytest.approx(262.2, rel=2e-3)  # the number
    assert r.loc["mass_flow", "rms_pct"] > 1e10
    for o in ("pressure_ratio", "mass_flow", "orthogonal_distance"):
        assert r.loc[o, "status"] == "degenerate", o
    msg = r.loc["pressure_ratio", "message"]
    assert "RMS 262 % > 100 %" in msg and "out of bounds" in msg
    rk = gt35v.ranking().set_index("family")
    assert rk.loc["canova", "status"] == "degenerate" and "drop_highest" in rk.loc["canova", "reason"]
    assert rk.loc["zslm", "status"] == "ok" and rk.loc["zslm", "rank"] == 1
    # drop_lowest of canova is a sound extrapolation: ok, 2.2 % pressure-ratio RMS
    assert mt[(mt.family == "canova") & (mt.protocol == "drop_lowest") & (mt.output == "pressure_ratio")
              ].status.iloc[0] == "ok"


def test_gt35v_mlp_model1_folds_and_has_model_i_sanity_rows(gt35v):
    s = gt35v.sanity[gt35v.sanity.family == "mlp_model1"].set_index("check")
    assert {"line_fold", "flow_bounded", "speed_line_crossings", "stable_branch_monotone"} <= set(s.index)
    assert s.loc["line_fold", "status"] == "degenerate" and s.loc["line_fold", "value"] > 0
    mt = gt35v.metrics
    dh = mt[(mt.family == "mlp_model1") & (mt.protocol == "drop_highest") & (mt.output == "mass_flow")].iloc[0]
    assert dh.status == "degenerate" and "fold" in dh.message
    check_honest(gt35v)


@pytest.mark.slow
@pytest.mark.parametrize("path", COMPRESSOR_MAPS, ids=[p.stem for p in COMPRESSOR_MAPS])
def test_every_shared_compressor_map_is_reported_honestly(path):
    c = run(path)
    check_honest(c)
    assert np.isfinite(c.metrics[c.metrics.status == "degenerate"].rms_pct).all()
