"""Mueller (spec 02 §2.4, Moraal M32–M33): parametrisation, Model II only, synthetic truth."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import greybox_cache as cache
import greybox_truth as gt
import jturbo
from jturbo.compressor import CompressorFit, FamilyError, get_family, scales_for
from jturbo.compressor import _greybox as gb
from jturbo.compressor import mueller as mu
from jturbo.compressor import scales as sc


@pytest.fixture(scope="module")
def truth_fit():
    m = gt.cached_map("mueller")
    scales, _ = scales_for(m)
    return CompressorFit(get_family("mueller"), gt.truth("mueller"), scales, "II")


def test_pressure_ratio_is_m32_with_its_vertex_on_w_top(truth_fit):
    """Psi = A + B Phi + C Phi², B = -2 C Phi_top, evaluated by hand from (2.37)–(2.39)."""
    scales = truth_fit.scales
    f = gt.truth("mueller")["flow"]
    s, q = 105600.0, 0.25
    ma = float(sc.mach(scales, s))
    u = float(sc.tip_speed(scales, s))
    w_top = f["w"][0] * ma + f["w"][1] * ma**2
    A = np.exp(f["h"][0] + f["h"][1] * ma + f["h"][2] * ma**2)
    C = -np.exp(f["c"][0] + f["c"][1] * ma + f["c"][2] * ma**2)
    phi, phi_top = (float(sc.flow_coefficient(scales, s, x)) for x in (q, w_top))
    psi = A - 2 * C * phi_top * phi + C * phi**2
    k = float(scales.k)
    pr = (1 + psi * u**2 / (2 * float(scales.cp) * scales.T_ref_K)) ** (k / (k - 1))
    assert float(truth_fit.predict_pressure_ratio(s, q)) == pytest.approx(pr, rel=1e-12)
    # the top of the line (zero slope) is at W_top
    d = jax.grad(mu.pressure_ratio, argnums=3)(truth_fit.params["flow"], scales, s, w_top)
    assert abs(float(d)) < 1e-10


def test_zero_speed_is_a_restriction(truth_fit):
    """At N = 0: Pi = (1 + C(0) G² m²/(2 cp T_ref))^(k/(k-1)) < 1 for m > 0, = 1 at m = 0."""
    scales = truth_fit.scales
    f = gt.truth("mueller")["flow"]
    G = float(scales.R) * scales.T_ref_K / (np.pi * scales.radius_m**2 * scales.p_ref_Pa)
    k = float(scales.k)
    for q in (0.0, 0.05, 0.1):
        pr = (1 - np.exp(f["c"][0]) * G**2 * q**2 / (2 * float(scales.cp) * scales.T_ref_K)) ** (k / (k - 1))
        assert float(truth_fit.predict_pressure_ratio(0.0, q)) == pytest.approx(pr, rel=1e-12)


def test_model1_is_refused_with_the_reason(truth_fit):
    m = gt.cached_map("mueller")
    with pytest.raises(FamilyError, match="sign of the square root"):
        jturbo.fit(m, family="mueller", direction="I")
    with pytest.raises(FamilyError, match="two solutions"):
        truth_fit.predict_mass_flow(100000.0, 2.0)
    assert get_family("mueller").directions == ("II",)


def test_noise_free_recovery():
    fit = jturbo.fit(gt.cached_map("mueller"), family="mueller")
    assert fit.converged
    gt.assert_params_close(fit.params, gt.truth("mueller"), rtol=1e-6)


def test_noisy_recovery_within_three_standard_errors():
    truth = gt.truth("mueller")
    fit = jturbo.fit(gt.cached_map("mueller", noise_pr=0.003, seed=31), family="mueller")
    err = np.abs(gt.flat(fit.params["flow"]) - gt.flat(truth["flow"]))
    std = gt.flat(fit.param_std["flow"])
    assert np.all(std > 0) and np.all(err <= 3 * std), err / std
    fit = jturbo.fit(gt.cached_map("mueller", noise_eff=0.005, seed=32), family="mueller")
    err = np.abs(gt.flat(fit.params["eff"]) - gt.flat(truth["eff"]))
    std = gt.flat(fit.param_std["eff"])
    assert np.all(std > 0) and np.all(err <= 3 * std), err / std


def test_zero_flow_build_up_rises_with_speed_on_the_whole_range():
    """The transform keeps d/dMa [Ma² A(Ma)] > 0 on [0, Ma_ext] (no crossing at zero flow)."""
    m = cache.gt35v()
    fit = cache.gt35v_fit("mueller")
    lines = gb.line_table(m, fit.scales)
    ma = np.linspace(1e-3, gb.mach_extrap(lines.mach, fit.family.mach_extrap), 400)
    h = fit.params["flow"]["h"]
    build_up = ma**2 * np.exp(h[0] + h[1] * ma + h[2] * ma**2)
    assert np.all(np.diff(build_up) > 0)
