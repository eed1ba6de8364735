"""MLS with the MLP trend (``trend="mlp"``, spec 02 §2.1 trend + (2.34) correction) on GT35V.

Independent truths: the MLP family's own fit on the same points (the trend must be exactly that network,
no leakage of left-out points), leave-one-speed-line-out errors against the measured map, and the
spec 02 §2.8 checks of :mod:`jturbo.lab.sanity` for the physics path.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jturbo  # noqa: F401  (float64)
from jturbo.compressor import mls as M
from jturbo.compressor.base import FamilyError
from jturbo.guards import soft_unit
from jturbo.compressor.mlp import CompressorMLP
from jturbo.compressor.mls import MLS, extrapolating
from jturbo.io import read_map
from jturbo.lab.sanity import checks_for_items, sanity_scores
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"
REQUIRED = checks_for_items(1, 2, 4, 5, 6)  # spec 02 §2.8 items 1, 2, 4, 5, 6
FAMILY = MLS(trend="mlp", eff_trend="mlp")


def rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.fixture(scope="module")
def gt35v():
    return read_map(GT35V)


@pytest.fixture(scope="module")
def loso_fits(gt35v):
    """{line index: MLS fit on the map without that line} (the lab's loso protocol)."""
    return {i: FAMILY.fit(gt35v.select(gt35v.line != i)) for i in range(gt35v.n_lines)}


@pytest.fixture(scope="module")
def fit_all(gt35v):
    return FAMILY.fit(gt35v)


def _top_line(m) -> int:
    return int(np.argmax(m.line_speeds))


def test_trend_is_the_mlp_fitted_on_the_same_points(gt35v, loso_fits):
    """The fold without the top line: its trend is CompressorMLP(64 starts) fitted on that fold (not on the
    whole map), and far outside the data the model is that network exactly (pressure ratio and efficiency)."""
    i = _top_line(gt35v)
    sub = gt35v.select(gt35v.line != i)
    fit = loso_fits[i]
    ref = CompressorMLP(n_starts=M.MLP_STARTS).fit(sub)
    s = np.array([20000.0, 15000.0, 1.25 * float(np.max(gt35v.speed))])
    q = np.array([0.02, 0.05, 0.3])
    assert np.all(extrapolating(fit, s, q))
    np.testing.assert_allclose(fit.predict_pressure_ratio(s, q), ref.predict_pressure_ratio(s, q), rtol=1e-10)
    # eta = soft_unit(eta_T + 0) (mls.efficiency)
    want = np.asarray(soft_unit(jnp.asarray(ref.predict_efficiency(s, q))))
    np.testing.assert_allclose(fit.predict_efficiency(s, q), want, rtol=1e-10)
    # the network saw only the fold's points: on the left-out top line it differs from the whole-map network
    full = CompressorMLP(n_starts=M.MLP_STARTS).fit(gt35v)
    ix = gt35v.line == i
    d = ref.predict_pressure_ratio(gt35v.speed[ix], gt35v.mass_flow[ix]) / full.predict_pressure_ratio(
        gt35v.speed[ix], gt35v.mass_flow[ix]) - 1.0
    assert np.max(np.abs(d)) > 1e-3
    # the MLS flow limit is the network's affine line end (capped)
    lo, hi = fit.family.flow_limits(fit.params, fit.scales, jnp.asarray(s))
    _, hi_ref = ref.family.flow_limits(ref.params, ref.scales, jnp.asarray(s))
    cap = M.FLOW_CAP * float(fit.params["flow"]["ref"][1])
    np.testing.assert_allclose(np.asarray(hi), np.minimum(np.asarray(hi_ref), cap), rtol=1e-12)
    assert any(k.startswith("trend_") for k in fit.results)


def test_gt35v_leave_one_speed_line_out_and_in_map(gt35v, loso_fits, fit_all):
    """Issue 5: the thesis' ±1 % (pressure ratio, RMS over all points, LOSO) — 0.97 % measured (default
    trend 2.40 %); top line 2.1 % measured; efficiency 1.6 points LOSO measured (default 2.7)."""
    errs, eta_errs = {}, []
    for i, fit in loso_fits.items():
        ix = gt35v.line == i
        errs[i] = fit.predict_pressure_ratio(gt35v.speed[ix], gt35v.mass_flow[ix]) / gt35v.pressure_ratio[ix] - 1.0
        eta_errs.append(fit.predict_efficiency(gt35v.speed[ix], gt35v.mass_flow[ix]) - gt35v.efficiency[ix])
        assert fit.converged, fit.notes
    order = np.argsort(gt35v.line_speeds)
    interior = np.concatenate([errs[int(i)] for i in order[1:-1]])
    assert rms(np.concatenate(list(errs.values()))) <= 0.0105
    assert rms(interior) <= 0.008
    assert rms(errs[int(order[-1])]) <= 0.03
    assert rms(np.concatenate(eta_errs)) <= 0.02
    e = fit_all.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow) / gt35v.pressure_ratio - 1.0
    assert rms(e) <= 0.006
    assert rms(fit_all.predict_efficiency(gt35v.speed, gt35v.mass_flow) - gt35v.efficiency) <= 0.006
    assert not np.any(extrapolating(fit_all, gt35v.speed, gt35v.mass_flow))


def test_mlp_physics_path_passes_spec_items(gt35v, fit_all):
    """physics_weight 3: the network's weights refitted with the whole model's penalties on the dense grid;
    spec 02 §2.8 items 1, 2, 4, 5, 6 on the 20 krpm–zero-flow grid; the network's constants held; the
    efficiency network is the plain one; in-map pressure-ratio RMS stays <= 1 %."""
    fit = FAMILY.fit(gt35v, physics_weight=3.0)
    rows = {r["check"]: r for r in sanity_scores(fit, gt35v, speed_min=20000.0)}
    failed = [c for c in REQUIRED if not rows[c]["passed"]]
    assert not failed, [rows[c]["message"] for c in failed]
    assert "physics" in fit.results and fit.converged, fit.notes
    t0, t1 = fit_all.params["flow"]["trend"], fit.params["flow"]["trend"]
    for k in ("ref", "line_end"):
        np.testing.assert_array_equal(t0[k], t1[k])
    assert np.max(np.abs(np.asarray(t1["W1"]) - np.asarray(t0["W1"]))) > 0.0
    for a, b in zip(jax.tree_util.tree_leaves(fit.params["eff"]["trend"]),
                    jax.tree_util.tree_leaves(fit_all.params["eff"]["trend"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    e = fit.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow) / gt35v.pressure_ratio - 1.0
    assert rms(e) <= 0.01
    # finite with finite gradients down to standstill
    grad = jax.grad(lambda s, q: fit.family.pressure_ratio(fit.params, fit.scales, s, q), argnums=(0, 1))
    for s, q in [(0.0, 0.0), (20000.0, 0.0), (1.2 * float(np.max(gt35v.speed)), 0.4)]:
        assert all(np.isfinite(float(g)) for g in grad(s, q))


def test_mlp_trend_options():
    with pytest.raises(FamilyError, match="eff_trend='mlp'"):
        MLS(eff_trend="mlp")
    with pytest.raises(FamilyError, match="mlp_starts"):
        MLS(trend="mlp", mlp_starts=0)
    assert MLS(trend="mlp").opts[2:] == ("mlp", "none")
