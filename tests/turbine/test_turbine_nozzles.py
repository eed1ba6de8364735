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


def test_vgt_nozzle_recovers_g_quadratic_in_vane_position(synthetic_exact):
    """Moraal's modified nozzle on the SYNTHETIC VGT layout: A(xi) and g(xi) quadratic, zero flow at Pi = 1 - g."""
    m0 = synthetic_exact[0]
    fam = get_family("vgt_nozzle")
    true = {"flow": {"A": np.array([0.35, 0.9, -0.2]), "g": np.array([0.12, -0.06, -0.03])},
            "eff": {"a": np.zeros((4, 6))}}
    m, gen = _regenerate(m0, fam, true)
    fit = fam.fit(m)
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
