"""Hybrid grey box + MLS (thesis Figure 2.22, spec 02 §2.2): C¹ blend across the speed band, GT35V."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jturbo  # noqa: F401  (float64)
from jturbo.compressor.base import FamilyError
from jturbo.compressor.canova import Canova
from jturbo.compressor.hybrid import Hybrid, blend_weight, smoothstep5
from jturbo.compressor.mls import MLS
from jturbo.io import read_map
from jturbo.lab.sanity import checks_for_items, sanity_scores
from testpaths import CANONICAL

REQUIRED = checks_for_items(1, 2, 4, 5, 6)  # spec 02 §2.8 items 1, 2, 4, 5, 6


@pytest.fixture(scope="module")
def gt35v():
    return read_map(CANONICAL / "gt35v_compressor.csv")


@pytest.fixture(scope="module")
def hybrid_fit(gt35v):
    return Hybrid().fit(gt35v)


def test_smoothstep_is_c2_with_exact_ends():
    t = np.array([-1.0, 0.0, 0.5, 1.0, 2.0])
    assert np.allclose(np.asarray(smoothstep5(t)), [0.0, 0.0, 0.5, 1.0, 1.0])
    d1 = jax.grad(smoothstep5)
    d2 = jax.grad(d1)
    for x in (0.0, 1.0):  # first and second derivatives vanish at both ends
        assert abs(float(d1(x))) < 1e-12 and abs(float(d2(x))) < 1e-12
    assert float(d1(0.5)) == pytest.approx(30 * 0.0625, rel=1e-12)  # 30 t²(1-t)² at 1/2


def test_band_and_members(gt35v, hybrid_fit):
    """Below the band the hybrid is Canova, above it MLS (bit-for-bit up to rounding)."""
    a, b = hybrid_fit.params["flow"]["band"]
    speeds = np.sort(gt35v.line_speeds)
    assert b == pytest.approx(speeds[0])
    assert b - a == pytest.approx(np.median(np.diff(speeds)), rel=1e-9)
    from jturbo.compressor.base import CompressorFit

    fp = hybrid_fit.params
    canova = CompressorFit(Canova(), {"flow": fp["flow"]["canova"], "eff": fp["eff"]["canova"]},
                           hybrid_fit.scales, "II")
    mls = CompressorFit(MLS(), {"flow": fp["flow"]["mls"], "eff": fp["eff"]["mls"]}, hybrid_fit.scales, "II")
    q = np.linspace(0.0, 0.1, 7)
    lo = np.full_like(q, 0.9 * a)
    np.testing.assert_allclose(hybrid_fit.predict_pressure_ratio(lo, q), canova.predict_pressure_ratio(lo, q),
                               rtol=1e-14)
    np.testing.assert_allclose(hybrid_fit.predict_efficiency(lo, q), canova.predict_efficiency(lo, q), rtol=1e-14)
    np.testing.assert_allclose(hybrid_fit.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow),
                               mls.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow), rtol=1e-14)


def _pr(fit):
    fam, p, sc = fit.family, fit.params, fit.scales
    return lambda s, q: fam.pressure_ratio(p, sc, s, q)


def test_c1_across_the_band(hybrid_fit):
    """Finite differences: dPi/dflow and dPi/dspeed continuous across the band edges and inside it,
    and equal to the automatic derivatives (no kink anywhere in the band)."""
    a, b = (float(x) for x in hybrid_fit.params["flow"]["band"])
    f = _pr(hybrid_fit)
    grad = jax.jit(jax.grad(f, argnums=(0, 1)))
    h_s, h_q = 1.0, 1e-6
    q = 0.06
    for s0 in (a, 0.5 * (a + b), b):
        ds = [(float(f(s + h_s, q)) - float(f(s - h_s, q))) / (2 * h_s) for s in (s0 - 40.0, s0, s0 + 40.0)]
        dq = [(float(f(s, q + h_q)) - float(f(s, q - h_q))) / (2 * h_q) for s in (s0 - 40.0, s0, s0 + 40.0)]
        # continuity: a jump of the derivative at s0 would show as a difference between both sides
        assert abs(ds[0] - ds[2]) <= 0.02 * max(abs(ds[1]), 1e-9)
        assert abs(dq[0] - dq[2]) <= 0.02 * max(abs(dq[1]), 1e-9)
        g_s, g_q = (float(x) for x in grad(s0, q))
        assert g_s == pytest.approx(ds[1], rel=1e-4)
        assert g_q == pytest.approx(dq[1], rel=1e-4)
    # one-sided slopes at the band edges agree (a hard switch would fail here)
    for s0 in (a, b):
        left = (float(f(s0, q)) - float(f(s0 - 20.0, q))) / 20.0
        right = (float(f(s0 + 20.0, q)) - float(f(s0, q))) / 20.0
        assert left == pytest.approx(right, rel=0.01)


def test_hard_switch_would_be_detected(hybrid_fit):
    """The same one-sided test on a hard switch at the band centre fails (so the C¹ test can fail)."""
    a, b = (float(x) for x in hybrid_fit.params["flow"]["band"])
    fam, p, sc = hybrid_fit.family, hybrid_fit.params, hybrid_fit.scales
    mid, q = 0.5 * (a + b), 0.06
    pc = {"flow": p["flow"]["canova"], "eff": p["eff"]["canova"]}
    pm = {"flow": p["flow"]["mls"], "eff": p["eff"]["mls"]}

    def hard(s):
        return float(fam.canova.pressure_ratio(pc, sc, s, q) if s < mid else fam.mls.pressure_ratio(pm, sc, s, q))

    left = (hard(mid - 1e-3) - hard(mid - 20.0)) / 20.0
    right = (hard(mid + 20.0) - hard(mid + 1e-3)) / 20.0
    jump = abs(hard(mid + 1e-3) - hard(mid - 1e-3))
    assert jump > 1e-4 or abs(left - right) > 0.01 * abs(left)
    assert 0.0 < float(blend_weight(p["flow"]["band"], mid)) < 1.0


def test_gt35v_in_map_and_sanity(gt35v, hybrid_fit):
    err = hybrid_fit.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow) / gt35v.pressure_ratio - 1.0
    # inside the map hybrid is its MLS member: measured 0.555 % and 0.705 points; bounds 1.2 x measured
    assert float(np.sqrt(np.mean(err**2))) <= 0.0067
    eta = hybrid_fit.predict_efficiency(gt35v.speed, gt35v.mass_flow)
    assert float(np.sqrt(np.mean((eta - gt35v.efficiency) ** 2))) <= 0.0085
    rows = {r["check"]: r for r in sanity_scores(hybrid_fit, gt35v, speed_min=20000.0)}
    failed = [c for c in REQUIRED if not rows[c]["passed"]]
    assert not failed, [rows[c]["message"] for c in failed]
    lo, hi = hybrid_fit.flow_limits(np.array([20000.0, 40000.0, 60000.0, 133000.0]))
    assert np.all(lo == 0.0) and np.all(np.diff(hi) > 0) and np.all(np.isfinite(hi))


def test_bad_band_raises():
    with pytest.raises(FamilyError, match="band"):
        Hybrid(band=0.0)


def test_inside_a_comparison_scope_the_members_fits_are_reused(gt35v, hybrid_fit):
    """The lab fits canova and mls on a training set before hybrid does: hybrid takes those fits
    (jturbo.compressor.memo) and its result is the fresh fit's, to the last bit."""
    from jturbo.compressor import memo

    with memo.reuse_fits():
        memo.fit_once(Canova(), gt35v, "II")
        memo.fit_once(MLS(), gt35v, "II")
        before = memo.stats()
        reused = Hybrid().fit(gt35v)
        after = memo.stats()
    assert after["hits"] - before["hits"] == 2 and after["misses"] == before["misses"]
    for a, b in zip(jax.tree_util.tree_leaves(reused.params), jax.tree_util.tree_leaves(hybrid_fit.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
