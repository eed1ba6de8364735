"""Jensen & Kristensen (spec 02 §2.3, Moraal M23–M31): efficiency form, constraints, synthetic truth."""

from __future__ import annotations

import numpy as np
import pytest

import greybox_cache as cache
import greybox_truth as gt
import jturbo
from jturbo.compressor import CompressorFit, get_family, scales_for
from jturbo.compressor import _greybox as gb
from jturbo.compressor import jensen_kristensen as jk
from jturbo.compressor import scales as sc


@pytest.fixture(scope="module")
def synth():
    return gt.cached_map("jensen_kristensen")


def test_efficiency_is_moraal_m28_by_hand(synth):
    """eta = a1 Phi² + a2 Phi + a3, a_i = (a_i1 + a_i2 M)/(a_i3 - M) with (a_i1, a_i2, a_i3) from the stored form."""
    scales, _ = scales_for(synth)
    params = gt.truth("jensen_kristensen")
    fit = CompressorFit(get_family("jensen_kristensen"), params, scales, "II")
    moraal = jk.moraal_coefficients(params["eff"])
    s, q = 91800.0, 0.2
    M = float(sc.mach(scales, s))
    phi = float(sc.flow_coefficient(scales, s, q))
    a = [(moraal[k][0] + moraal[k][1] * M) / (moraal[k][2] - M) for k in ("a1", "a2", "a3")]
    eta = a[0] * phi**2 + a[1] * phi + a[2]
    assert 0.3 < eta < 0.9
    assert float(fit.predict_efficiency(s, q)) == pytest.approx(eta, rel=1e-9)


def test_moraal_coefficients_of_the_linear_limit():
    out = jk.moraal_coefficients({"a1": [1.0, 2.0, 0.5], "a2": [1.0, 1.0, 0.0], "a3": [0.0, 0.0, -0.25]})
    np.testing.assert_allclose(out["a1"], [2.0, 4.0, 2.0])
    assert np.all(np.isinf(out["a2"]))  # gamma = 0: a_i linear in M, a_i3 at infinity
    np.testing.assert_allclose(out["a3"], [0.0, 0.0, -4.0])


def test_noise_free_recovery_model2_and_model1(synth):
    fit = jturbo.fit(synth, family="jensen_kristensen")
    assert fit.converged
    gt.assert_params_close(fit.params, gt.truth("jensen_kristensen"), rtol=1e-6)
    fit1 = jturbo.fit(synth, family="jensen_kristensen", direction="I")
    assert fit1.converged
    gt.assert_params_close(fit1.params["flow"], gt.truth("jensen_kristensen")["flow"], rtol=1e-6)


def test_noisy_recovery_within_three_standard_errors():
    truth = gt.truth("jensen_kristensen")
    fit = jturbo.fit(gt.cached_map("jensen_kristensen", noise_pr=0.003, seed=21), family="jensen_kristensen")
    err = np.abs(gt.flat(fit.params["flow"]) - gt.flat(truth["flow"]))
    std = gt.flat(fit.param_std["flow"])
    assert np.all(std > 0) and np.all(err <= 3 * std), err / std
    fit = jturbo.fit(gt.cached_map("jensen_kristensen", noise_eff=0.005, seed=22), family="jensen_kristensen")
    err = np.abs(gt.flat(fit.params["eff"]) - gt.flat(truth["eff"]))
    std = gt.flat(fit.param_std["eff"])
    assert np.all(std > 0) and np.all(err <= 3 * std), err / std


def test_efficiency_poles_stay_outside_the_mach_range_and_k3_positive():
    m = cache.gt35v()
    fit = cache.gt35v_fit("jensen_kristensen")
    lines = gb.line_table(m, fit.scales)
    ma_ext = gb.mach_extrap(lines.mach, fit.family.mach_extrap)
    for k, a in jk.moraal_coefficients(fit.params["eff"]).items():
        assert not (0.0 <= a[2] <= ma_ext), (k, a[2], ma_ext)  # the pole M = a_i3 is outside [0, Ma_ext]
    grid = np.linspace(0.0, ma_ext, 101)
    k3 = fit.params["flow"]["k3"][0] + fit.params["flow"]["k3"][1] * grid
    assert np.all(k3 > 0)  # Moraal's constraint, for every speed of the range
    phi_max = lines.phi_max
    k3_lines = fit.params["flow"]["k3"][0] + fit.params["flow"]["k3"][1] * lines.mach
    assert np.all(k3_lines > (1 + fit.family.fit_margin) * phi_max)  # and right of every mapped point
