"""Canova grey box (spec 02 §2.2, thesis (2.37)–(2.44)): equations, pole guard, joint and staged fits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

import greybox_cache as cache
import greybox_truth as gt
import jturbo
from jturbo.compressor import CompressorFit, FamilyError, get_family, scales_for
from jturbo.compressor import canova_staged as cs
from jturbo.compressor import rational_fit as rfit
from jturbo.compressor import rational_flow as rf
from jturbo.compressor import scales as sc


@pytest.fixture(scope="module")
def synth():
    return gt.cached_map("canova")


@pytest.fixture(scope="module")
def truth_fit(synth):
    scales, _ = scales_for(synth)
    return CompressorFit(get_family("canova"), gt.truth("canova"), scales, "II")


# ---- equations ----------------------------------------------------------------------------------------
def test_head_flow_and_inverse_by_hand():
    k1, k2, k3 = 0.4, -2.0, 0.3
    phi = 0.1
    assert float(rf.head(k1, k2, k3, phi)) == pytest.approx((0.4 - 0.2) / (0.3 - 0.1), rel=1e-15)
    psi = 0.7
    assert float(rf.flow_coefficient_of_head(k1, k2, k3, psi)) == pytest.approx((0.3 * 0.7 - 0.4) / (-2.0 + 0.7))
    # k_i = k_i1 + k_i2 Ma (2.41)
    flow = {"k1": jnp.array([1.0, 2.0]), "k2": jnp.array([3.0, 4.0]), "k3": jnp.array([5.0, 6.0])}
    assert [float(v) for v in rf.coefficients(flow, 0.5)] == [2.0, 5.0, 8.0]


def test_model2_is_spec_240_on_the_map(truth_fit):
    """Inside the valid range the guarded Model II is exactly (2.40) with (2.37)–(2.39) by hand."""
    s, q = 91800.0, 0.22
    scales = truth_fit.scales
    u = np.pi * s * scales.radius_m / 30.0
    ma = u / np.sqrt(scales.k * scales.R * scales.T_ref_K)
    phi = q * scales.R * scales.T_ref_K / ((np.pi**2 / 30.0) * scales.radius_m**3 * scales.p_ref_Pa * s)
    f = gt.truth("canova")["flow"]
    k1, k2, k3 = (f[k][0] + f[k][1] * ma for k in ("k1", "k2", "k3"))
    psi = (k1 + k2 * phi) / (k3 - phi)
    pr = (1.0 + psi * u**2 / (2.0 * scales.cp * scales.T_ref_K)) ** (scales.k / (scales.k - 1.0))
    assert truth_fit.predict_pressure_ratio(s, q) == pytest.approx(float(pr), rel=1e-13)


def test_numpy_groups_of_the_set_up_code_match_the_jax_scales(synth):
    from jturbo.compressor import _greybox as gb

    scales, _ = scales_for(synth)
    g = gb.np_groups(scales, synth.speed, synth.mass_flow, synth.pressure_ratio)
    np.testing.assert_allclose(g["mach"], np.asarray(sc.mach(scales, synth.speed)), rtol=1e-14)
    np.testing.assert_allclose(g["phi"], np.asarray(sc.flow_coefficient(scales, synth.speed, synth.mass_flow)),
                               rtol=1e-14)
    np.testing.assert_allclose(g["psi"], np.asarray(sc.head_parameter(scales, synth.speed, synth.pressure_ratio)),
                               rtol=1e-12)
    np.testing.assert_allclose(gb.np_mass_flow_from_phi(scales, synth.speed, g["phi"]), synth.mass_flow, rtol=1e-14)


def test_model1_is_the_exact_inverse_of_model2(truth_fit, synth):
    pr = truth_fit.predict_pressure_ratio(synth.speed, synth.mass_flow)
    np.testing.assert_allclose(truth_fit.predict_mass_flow(synth.speed, pr), synth.mass_flow, rtol=1e-11)


def test_efficiency_is_spec_243_244_by_hand(truth_fit):
    s, q = 78000.0, 0.15
    scales = truth_fit.scales
    ma = float(sc.mach(scales, s))
    e = gt.truth("canova")["eff"]
    b = {k: sum(c * ma**j for j, c in enumerate(e[k])) for k in ("b1", "b2", "b3", "P0")}
    power = b["b1"] * q**3 + b["b2"] * q**2 + b["b3"] * q + b["P0"]  # (2.43)
    pr = float(truth_fit.predict_pressure_ratio(s, q))
    k = float(scales.k)
    eta = float(q * scales.T_ref_K * float(scales.cp) * (pr ** ((k - 1) / k) - 1.0) / power)  # (2.44)
    assert 0.3 < eta < 0.9
    assert float(truth_fit.predict_efficiency(s, q)) == pytest.approx(eta, rel=1e-9)


def test_pole_is_never_crossed_and_predictions_stay_bounded(truth_fit):
    """Far beyond the pole (10x its flow) and at any speed: finite, positive, non-increasing, Phi < k3."""
    flow = truth_fit.params["flow"]
    scales = truth_fit.scales
    guarded = jax.jit(jax.vmap(lambda s, q: rf.guarded_phi(flow, scales, s, q)[0]))
    for s in (0.0, 5e3, 20e3, 50e3, 133e3, 160e3):
        ma = float(sc.mach(scales, max(s, rf.SPEED_FLOOR)))
        k3 = float(rf.coefficients(flow, ma)[2])
        m_pole = float(sc.mass_flow_from_phi(scales, max(s, rf.SPEED_FLOOR), k3))
        q = np.linspace(0.0, 10.0 * max(m_pole, 1e-3), 2001)
        pr = truth_fit.predict_pressure_ratio(np.full_like(q, s), q)
        assert np.all(np.isfinite(pr)) and np.all(pr >= rf.PR_FLOOR * 0.999) and np.all(pr < 10)
        assert np.all(np.diff(pr) <= 1e-12)
        phi_e = np.asarray(guarded(jnp.full(q.size, max(s, rf.SPEED_FLOOR)), jnp.asarray(q)))
        assert np.all(phi_e < k3)
        eta = truth_fit.predict_efficiency(np.full_like(q, s), q)
        assert np.all(np.isfinite(eta)) and np.all((eta > 0) & (eta < 1))


def test_flow_limits_end_at_zero_head_or_pole(truth_fit):
    for s in (20e3, 50400.0, 133100.0):
        hi = float(truth_fit.flow_limits(s)[1][0])
        pr_end = float(truth_fit.predict_pressure_ratio(s, hi))
        pole_end = bool(rf.pole_limited(truth_fit.params["flow"], truth_fit.scales, s))
        if not pole_end:
            assert pr_end == pytest.approx(1.0, abs=1e-10)
        else:
            assert pr_end >= 1.0


# ---- joint fit --------------------------------------------------------------------------------------------
def test_joint_fit_recovers_truth_noise_free(synth):
    fit = jturbo.fit(synth, family="canova")
    assert fit.converged
    gt.assert_params_close(fit.params, gt.truth("canova"), rtol=1e-6)


def test_joint_flow_fit_from_a_perturbed_start(synth):
    """The solver, not only the linear initial guess, finds the truth."""
    scales, _ = scales_for(synth)
    rng = np.random.default_rng(3)
    flow0 = {k: v * (1 + 0.2 * rng.standard_normal(2)) for k, v in gt.truth("canova")["flow"].items()}
    solved, _, _ = rfit.fit_flow(synth, scales, "II", fit_margin=0.015, mach_extrap=1.25, max_steps=300,
                                 flow0=flow0)
    assert solved.result.converged and solved.result.n_steps > 3
    gt.assert_params_close(solved.params, gt.truth("canova")["flow"], rtol=1e-6)


def test_joint_model1_fit_recovers_truth(synth):
    fit = jturbo.fit(synth, family="canova", direction="I")
    assert fit.direction == "I" and fit.converged
    gt.assert_params_close(fit.params["flow"], gt.truth("canova")["flow"], rtol=1e-6)


def test_joint_fit_with_noise_is_within_three_standard_errors():
    truth = gt.truth("canova")
    noisy_pr = gt.cached_map("canova", noise_pr=0.003, seed=11)
    fit = jturbo.fit(noisy_pr, family="canova")
    err = np.abs(gt.flat(fit.params["flow"]) - gt.flat(truth["flow"]))
    std = gt.flat(fit.param_std["flow"])
    assert np.all(std > 0) and np.all(err <= 3 * std), (err / std)
    noisy_eff = gt.cached_map("canova", noise_eff=0.005, seed=12)
    fit = jturbo.fit(noisy_eff, family="canova")
    free = np.concatenate([np.asarray(v)[1:] for v in truth["eff"].values()])  # c0 held at 0
    got = np.concatenate([np.asarray(fit.params["eff"][k])[1:] for k in truth["eff"]])
    std = np.concatenate([np.asarray(fit.param_std["eff"][k])[1:] for k in truth["eff"]])
    assert np.all(std > 0) and np.all(np.abs(got - free) <= 3 * std), np.abs(got - free) / std


# ---- staged fit ---------------------------------------------------------------------------------------------
def test_staged_fit_is_exact_without_the_source_approximations(synth):
    """smooth="none", p0="fit": every stage is exact on data generated by the model."""
    fit = jturbo.fit(synth, family="canova_staged", smooth="none", p0="fit")
    assert fit.converged and fit.family.name == "canova_staged"
    gt.assert_params_close(fit.params, gt.truth("canova"), rtol=1e-6)


def test_staged_source_procedure_on_synthetic_data(synth, truth_fit):
    """The source's procedure (cubic smoothing, linear P0) is an approximation: close, not exact."""
    fit = jturbo.fit(synth, family="canova_staged")
    pr = fit.predict_pressure_ratio(synth.speed, synth.mass_flow)
    rms = 100 * np.sqrt(np.mean((pr / synth.pressure_ratio - 1) ** 2))
    assert 1e-4 < rms < 1.0
    assert any("extra point" in n for n in fit.notes)


def test_line_power_coefficients_by_hand():
    q = np.array([0.1, 0.2, 0.3, 0.4])
    P = 5.0 + 40.0 * q - 30.0 * q**2 + 10.0 * q**3
    # linear extrapolation through the two lowest points: slope (P1 - P0)/0.1
    p0 = P[0] - 0.1 * (P[1] - P[0]) / 0.1
    coef = cs.line_power_coefficients(q, P, "linear", q_ref=0.4)
    assert coef[3] == pytest.approx(p0, rel=1e-12)
    A = np.column_stack([q**3, q**2, q])
    np.testing.assert_allclose(coef[:3], np.linalg.lstsq(A, P - p0, rcond=None)[0], rtol=1e-10)
    np.testing.assert_allclose(cs.line_power_coefficients(q, P, "fit", q_ref=0.4), [10, -30, 40, 5], rtol=1e-10)


def test_cubic_with_extra_points_is_ols_on_the_augmented_data():
    ma = np.array([0.6, 0.8, 1.0, 1.2, 1.4])
    vals = 3.0 * ma - 1.0 * ma**2 + 0.5 * ma**3 + 0.01 * np.sin(7 * ma)
    c, std = cs.cubic_with_extra_points(ma, vals, 5, ma_ref=1.4)
    ref = np.polynomial.polynomial.polyfit(np.concatenate([ma, np.zeros(5)]), np.concatenate([vals, np.zeros(5)]), 3)
    np.testing.assert_allclose(c, ref, rtol=1e-9, atol=1e-12)
    assert np.all(np.isfinite(std))
    many, _ = cs.cubic_with_extra_points(ma, vals, 10000, ma_ref=1.4)
    assert abs(many[0]) < 1e-3 * abs(c[0]) + 1e-9  # more extra points force the curve to 0 at Ma = 0


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_constrained_line_matches_a_general_solver(seed):
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(0.5, 1.5, 6))
    y = 0.3 - 0.1 * x + 0.02 * rng.standard_normal(6)
    ax = np.concatenate([x, [0.0, 1.9]])
    ay = np.concatenate([y + rng.uniform(-0.01, 0.04, 6), [0.005, 0.005]])
    c, _ = cs.constrained_line(x, y, ax, ay)
    ref = minimize(lambda p: np.sum((y - p[0] - p[1] * x) ** 2), np.array([1.0, 0.0]), method="SLSQP",
                   constraints=[{"type": "ineq", "fun": lambda p: p[0] + p[1] * ax - ay}],
                   options={"ftol": 1e-15, "maxiter": 500})
    np.testing.assert_allclose(c, ref.x, rtol=1e-5, atol=1e-7)
    assert np.all(c[0] + c[1] * ax >= ay - 1e-12)


# ---- reports and errors ----------------------------------------------------------------------------------
def test_notes_say_where_the_pole_limits_the_range():
    fit = cache.gt35v_fit("canova_staged")
    assert any("pole guard" in n and "133136" in n for n in fit.notes), fit.notes
    ok = cache.gt35v_fit("canova")
    assert not any("NOT converge" in n for n in ok.notes)


def test_bad_options_and_directions_are_clear_errors(synth):
    with pytest.raises(FamilyError, match="smooth='spline'"):
        get_family("canova_staged", smooth="spline")
    with pytest.raises(FamilyError, match="unknown direction"):
        jturbo.fit(synth, family="canova", direction="III")


def test_map_without_efficiency_fits_flow_and_says_so():
    path = str(cache.CANONICAL / "eckardt_impeller_O_pressure_ratio.csv")
    fit = cache.real_fit(path, "canova")
    assert not fit.has_efficiency
    assert any("no efficiency data" in n for n in fit.notes)
    with pytest.raises(FamilyError, match="no efficiency"):
        fit.predict_efficiency(1000.0, 0.1)
