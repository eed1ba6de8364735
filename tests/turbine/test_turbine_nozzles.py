"""Jensen & Kristensen effective area (spec 03 §3.3) and Moraal's VGT nozzle (§3.4): known parameters recovered."""

from __future__ import annotations

import numpy as np
import pytest

from jturbo import thermo
from jturbo.maps import TurbineMap
from jturbo.turbine import FamilyError, TurbineFit, get_family, scales_for


def _regenerate(m, fam, params):
    """The map's points with flows from ``fam`` at known ``params`` (noise-free)."""
    scales, _ = scales_for(m)
    gen = TurbineFit(fam, params, scales)
    v = np.zeros(m.n_points) if m.vane_position is None else m.vane_position
    q = gen.predict_mass_flow(m.speed, m.expansion_ratio, v)
    return TurbineMap(speed=m.speed, mass_flow=q, expansion_ratio=m.expansion_ratio, efficiency=m.efficiency,
                      vane_position=m.vane_position, meta=m.meta), gen


def test_jk_effective_area_recovers_known_coefficients(turbotools):
    fam = get_family("jk_effective_area")
    k_true = np.array([[0.95, 0.25], [0.70, -0.60]])
    m, gen = _regenerate(turbotools, fam, {"flow": {"k": k_true}, "eff": {"a": np.zeros((1, 6))}})
    fit = fam.fit(m)
    assert fit.converged
    # k is in units of the map's largest flow; compare the flows and the scaled coefficients
    np.testing.assert_allclose(fit.params["flow"]["k"] * fit.scales.flow_ref, k_true * gen.scales.flow_ref, rtol=1e-6)
    # nozzle: zero flow at beta = 1 at every speed; Psi of spec (4.4) with the exhaust k
    assert np.all(fit.zero_flow_ratio(m.line_speeds) == 1.0)
    assert fit.predict_mass_flow(5e4, 1.0) == 0.0
    k = float(thermo.EXHAUST.k)
    beta = 1.7
    s = 5e4 / gen.scales.speed_ref
    a_t = (k_true[0, 0] + k_true[0, 1] * s) + (k_true[1, 0] + k_true[1, 1] * s) * (beta - 1.0)
    psi = np.sqrt(2 * k / (k - 1) * (beta ** (-2 / k) - beta ** (-(k + 1) / k)))
    assert float(gen.predict_mass_flow(5e4, beta)) == pytest.approx(gen.scales.flow_ref * a_t * psi, rel=1e-12)


def test_jk_is_fixed_geometry_only(synthetic_noisy):
    with pytest.raises(FamilyError, match="fixed geometry"):
        get_family("jk_effective_area").fit(synthetic_noisy[0])


def test_vgt_nozzle_recovers_g_quadratic_in_vane_position(nozzle_vgt):
    """Moraal's modified nozzle on the SYNTHETIC VGT layout: A(xi) and g(xi) quadratic, zero flow at Pi = 1 - g."""
    m, true, gen, fit = nozzle_vgt
    assert fit.converged
    np.testing.assert_allclose(fit.params["flow"]["g"], true["flow"]["g"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(fit.params["flow"]["A"] * fit.scales.flow_ref, true["flow"]["A"] * gen.scales.flow_ref,
                               rtol=1e-6)
    for xi in (0.1, 0.55, 1.0):
        g = true["flow"]["g"] @ np.array([1.0, xi, xi * xi])
        beta_0 = 1.0 / (1.0 - g)  # the curve meets the abscissa at Pi = p_out/p_in = 1 - g
        assert float(fit.zero_flow_ratio(1e5, xi)[0]) == pytest.approx(beta_0, rel=1e-6)
        assert abs(float(fit.predict_mass_flow(1e5, beta_0, xi))) < 1e-9
        assert float(fit.predict_mass_flow(1e5, beta_0 + 0.05, xi)) > 0 > float(fit.predict_mass_flow(1e5, beta_0 - 0.05, xi))


def test_vgt_nozzle_centrifugal_default_adds_the_speed_shift(turbotools):
    """Default (centrifugal=True): the zero-flow ratio becomes beta_0(N) / (1 - g), rising with speed as
    (2.52); flow RMS <= 2 % on turbotools, where Moraal's speed-independent form cannot follow the speed
    lines (measured 3.8 %: reported, not asserted as a pass)."""
    fit = get_family("vgt_nozzle").fit(turbotools)
    assert fit.family.centrifugal
    assert fit.converged and fit.errors(turbotools)["flow"]["rms_pct"] <= 2.0
    b0 = fit.zero_flow_ratio(np.array([0.0, 3e4, 6e4]))
    c, g = float(fit.params["flow"]["c"]), float(fit.params["flow"]["g"][0])
    from jturbo.turbine import scales as sc

    expected = np.asarray(sc.zero_flow_ratio(fit.scales, np.array([0.0, 3e4, 6e4]), c)) / (1.0 - g)
    np.testing.assert_allclose(b0, expected, rtol=1e-12)
    assert b0[0] == pytest.approx(1.0 / (1.0 - g)) and b0[0] < b0[1] < b0[2]
