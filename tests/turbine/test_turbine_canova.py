"""Canova turbine (spec 03 §3.1–3.2): truth recovery on SYNTHETIC VGT maps, the smooth vane model, the
source's staged procedure, the low-expansion-ratio efficiency option."""

from __future__ import annotations

import numpy as np
import pytest

from jturbo.maps import TurbineMap
from jturbo.turbine import FamilyError, get_family, scales_for
from jturbo.turbine import canova_stages as cs  # the staged procedure's stages
from jturbo.turbine import vane as vb
from jturbo.turbine.synthetic import SyntheticVGT, synthetic_vgt_map


def _true_eff_rows(truth):
    return truth.turbine.eff_coefficients(truth.vanes)


def test_noise_free_truth_recovered(synthetic_exact, canova_synthetic_exact):
    m, truth = synthetic_exact
    fit = canova_synthetic_exact
    assert fit.converged and fit.nominal == ()
    tp = truth.canova_flow_params(fit.scales.ratio_ref, fit.scales.flow_ref)
    for key in ("area", "cd", "n"):
        np.testing.assert_allclose(fit.params["flow"][key], tp[key], rtol=1e-6, atol=1e-9)
    assert float(fit.params["flow"]["g"]) == pytest.approx(tp["g"], rel=1e-6)
    np.testing.assert_allclose(fit.params["eff"]["a"], _true_eff_rows(truth), rtol=1e-6, atol=1e-9)
    # the effective inlet area in m^2 (Omega Cd(beta_ref), corrected kg/s map with a stated reference)
    t = truth.turbine
    omega_cd = [t.area_m2(xi) * t.discharge_coefficient(fit.scales.ratio_ref, xi) for xi in truth.vanes]
    np.testing.assert_allclose(fit.family.inlet_area_m2(fit, m), omega_cd, rtol=1e-6)
    # predictions at the points and in between vane positions (linear interpolation of the coefficients)
    np.testing.assert_allclose(fit.predict_mass_flow(m.speed, m.expansion_ratio, m.vane_position), truth.mass_flow,
                               rtol=1e-6)
    np.testing.assert_allclose(fit.predict_efficiency(m.speed, m.expansion_ratio, m.vane_position), truth.efficiency,
                               atol=1e-8)


def test_noisy_truth_within_three_standard_errors(synthetic_noisy, canova_synthetic_noisy):
    m, truth = synthetic_noisy
    fit = canova_synthetic_noisy
    assert fit.converged
    tp = truth.canova_flow_params(fit.scales.ratio_ref, fit.scales.flow_ref)
    z = []
    for key in ("area", "cd", "g"):
        est, std = np.asarray(fit.params["flow"][key]), np.asarray(fit.param_std["flow"][key])
        assert np.all(std > 0)
        z.append(np.ravel((est - tp[key]) / std))
    a, sa = fit.params["eff"]["a"], fit.param_std["eff"]["a"]
    z.append(np.ravel((a - _true_eff_rows(truth)) / sa))
    z = np.concatenate(z)
    assert z.size == 4 + 8 + 1 + 24
    assert np.max(np.abs(z)) < 3.0
    # the standard errors are not inflated: the z-scores scatter like N(0, 1)
    assert 0.3 < np.sqrt(np.mean(z**2)) < 1.7
    err = fit.errors(m)
    assert err["flow"]["rms_pct"] == pytest.approx(0.5, abs=0.1)  # the generator's 0.5 % noise
    assert err["efficiency"]["rms_pct"] == pytest.approx(0.5, abs=0.1)


def test_smooth_vane_model_recovers_polynomial_coefficients():
    """vane_model="poly": coefficients quadratic in the vane position, fitted jointly; local exponent."""
    m0, truth = synthetic_vgt_map(SyntheticVGT(exponent="local"), flow_noise=0.0, efficiency_noise=0.0, seed=2)
    fam = get_family("canova_turbine", vane_model="poly", exponent="local")
    scales, _ = scales_for(m0)
    vanes = np.asarray(scales.vanes)
    W = vb.basis_rows("poly", 2, vanes, vanes)  # (4, 3)
    a_rows = np.linalg.lstsq(W, _true_eff_rows(truth), rcond=None)[0]  # exact: the truth is quadratic in xi
    per_vane = truth.canova_flow_params(scales.ratio_ref, scales.flow_ref)
    true = {"flow": {"area": np.linalg.lstsq(W, per_vane["area"], rcond=None)[0],
                     "cd": np.linalg.lstsq(W, per_vane["cd"], rcond=None)[0],
                     "n": np.zeros(3), "g": np.asarray(0.6)},
            "eff": {"a": a_rows}}
    from jturbo.turbine.base import TurbineFit

    gen = TurbineFit(fam, true, scales)
    q = gen.predict_mass_flow(m0.speed, m0.expansion_ratio, m0.vane_position)
    m = TurbineMap(speed=m0.speed, mass_flow=q, expansion_ratio=m0.expansion_ratio, efficiency=m0.efficiency,
                   vane_position=m0.vane_position, meta=m0.meta)
    fit = fam.fit(m)
    assert fit.converged
    np.testing.assert_allclose(fit.params["eff"]["a"], a_rows, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(fit.params["flow"]["cd"], true["flow"]["cd"], rtol=1e-6, atol=1e-9)
    # area is in units of the map's largest flow, which is that of the regenerated map here
    np.testing.assert_allclose(fit.params["flow"]["area"] * fit.scales.flow_ref,
                               true["flow"]["area"] * scales.flow_ref, rtol=1e-6)
    assert float(fit.params["flow"]["g"]) == pytest.approx(0.6, rel=1e-6)
    # between the measured vane positions the smooth model reproduces the polynomial truth
    b = np.linspace(1.2, 3.4, 12)
    for xi in (0.25, 0.55, 0.85):
        s = np.full_like(b, 1.5e5)
        np.testing.assert_allclose(fit.predict_mass_flow(s, b, xi), gen.predict_mass_flow(s, b, xi), rtol=1e-6)
        np.testing.assert_allclose(fit.predict_efficiency(s, b, xi),
                                   truth.turbine.efficiency(s, b, np.full_like(b, xi)), atol=1e-8)


def test_staged_procedure(synthetic_exact, turbotools, staged_turbotools, canova_turbotools):
    m, truth = synthetic_exact
    fit = get_family("canova_turbine_staged").fit(m)
    st = fit.extra["staged"]
    # the closed-form stages and the family's prediction are the same model
    np.testing.assert_allclose(fit.predict_mass_flow(m.speed, m.expansion_ratio, m.vane_position), st["pred"],
                               rtol=1e-10)
    # Omega from the extra point: m_max = Omega f*(n) at beta = 20, Cd = 1
    f_far = np.asarray(cs._f_far(20.0, np.asarray(st["n"]), 0.01))
    np.testing.assert_allclose(st["omega"] * f_far, st["m_max"], rtol=1e-12)
    # errors well within the source's "up to 15 %", on the synthetic and on the real map; joint fit better
    for f, mm in ((fit, m), (staged_turbotools, turbotools)):
        e = f.errors(mm)["flow"]
        assert e["max_pct"] < cs.SOURCE_MAX_ERROR_PCT
        assert any("up to 15 %" in n for n in f.notes)
    assert canova_turbotools.errors(turbotools)["flow"]["rms_pct"] < staged_turbotools.errors(turbotools)["flow"]["rms_pct"]
    # beta_0 from a given exducer ratio (the source's geometry route)
    g_fit = get_family("canova_turbine_staged", exducer_ratio=0.6).fit(m)
    assert g_fit.extra["staged"]["g"] == pytest.approx(1 - 0.36)
    with pytest.raises(FamilyError, match="source's procedure"):
        get_family("canova_turbine_staged", vane_model="poly")


def test_low_ratio_efficiency_option_removes_the_artefact_bias():
    """A heat-transfer-like drop at low expansion ratio biases the fit; excluding those points removes it."""
    m, truth = synthetic_vgt_map(flow_noise=0.0, efficiency_noise=0.0, low_ratio_artefact=0.06, seed=0)
    true_eta = truth.efficiency
    v = np.asarray(m.vane_position)
    plain = get_family("canova_turbine_staged").fit(m)
    excl = get_family("canova_turbine_staged", low_ratio_cutoff=1.6, low_ratio_weight=0.0).fit(m)
    down = get_family("canova_turbine_staged", low_ratio_cutoff=1.6, low_ratio_weight=0.1).fit(m)

    def rms(f):
        return float(np.sqrt(np.mean((f.predict_efficiency(m.speed, m.expansion_ratio, v) - true_eta) ** 2)))

    assert rms(excl) < 0.25 * rms(plain)
    assert rms(excl) < rms(down) < rms(plain)
    with pytest.raises(FamilyError, match="low_ratio_weight"):
        get_family("canova_turbine", low_ratio_cutoff=1.3, low_ratio_weight=2.0)
