"""Orifice flow of the Canova turbine (spec (2.48)–(2.52)) and the turbine scales: C1 by finite differences,
zero-flow ratio, nominal-scale rule."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo import thermo
from jturbo.maps import MapMeta, TurbineMap
from jturbo.turbine import canova as cv
from jturbo.turbine import scales as sc


def _one_sided_slopes(f, x0, h):
    """Left and right finite-difference slopes of f at x0 with step h (second-order one-sided formulas)."""
    left = (3 * f(x0) - 4 * f(x0 - h) + f(x0 - 2 * h)) / (2 * h)
    right = (-3 * f(x0) + 4 * f(x0 + h) - f(x0 + 2 * h)) / (2 * h)
    return left, right


@pytest.mark.parametrize("n", [1.15, 1.25, thermo.K_EXHAUST])
def test_flow_function_is_c1_across_the_critical_ratio(n):
    """f(beta; n) of (2.49): value and slope continuous at beta_crit = 1/Pi_crit (finite differences), slope 0."""
    beta_crit = 1.0 / float(thermo.critical_pressure_ratio(n))

    def f(b):
        return float(thermo.polytropic_flow_function(b, n, 0.01))

    choked = (2.0 / (n + 1.0)) ** (1.0 / (n - 1.0)) * np.sqrt(2.0 * n / (n + 1.0))  # (2.49), choked branch
    assert f(beta_crit) == pytest.approx(choked, rel=1e-12)
    assert f(beta_crit * (1 - 1e-9)) == pytest.approx(choked, rel=1e-12)  # continuous from the subsonic side
    for h in (1e-3, 1e-4):
        left, right = _one_sided_slopes(f, beta_crit, h)
        assert abs(right) < 1e-12  # choked: flat
        assert abs(left) < 5 * h  # subsonic branch: slope -> 0 at the critical ratio, O(h) error
    # the subsonic slope is O(1) away from the critical ratio, so the test above is not vacuous
    left_far, _ = _one_sided_slopes(f, 1.2, 1e-4)
    assert left_far > 0.5


def test_flow_function_is_c1_across_the_regularisation_band():
    """The regularised f is C1 at both ends of its band (beta_eff = 1 and 1/(1 - delta)) and 0 at beta_eff = 1."""
    n, delta = 1.25, 0.01

    def f(b):
        return float(thermo.polytropic_flow_function(b, n, delta))

    assert f(1.0) == 0.0
    for x0 in (1.0, 1.0 / (1.0 - delta)):
        for h in (1e-5, 1e-6):
            left, right = _one_sided_slopes(f, x0, h)
            assert abs(left - right) < 1e-3 * abs(right)
    # and the slope is large there (steep rise from zero flow)
    assert _one_sided_slopes(f, 1.0, 1e-6)[1] > 10.0


def test_canova_flow_is_c1_along_expansion_ratio_at_the_critical_ratio():
    """The whole model (2.48)–(2.52) at a speed: slope continuous where beta_eff crosses the critical ratio."""
    scales = sc.TurbineScales(873.15, 101325.0, 0.02, 1.0, 2e5, 1e5, 0.05, 3.5, np.zeros(1))
    n, g, speed = 1.25, 0.6, 1.5e5
    beta_0 = float(sc.zero_flow_ratio(scales, speed, g))
    beta_c = beta_0 - 1.0 + 1.0 / float(thermo.critical_pressure_ratio(n))
    d = jnp.array([0.08, -0.02])

    flow = jax.jit(lambda b: cv.orifice_flow(1.2, d, n, g, scales, speed, b, 0.01, True))
    grad = jax.jit(jax.grad(lambda b: cv.orifice_flow(1.2, d, n, g, scales, speed, b, 0.01, True)))

    def q(b):
        return float(flow(b))
    for h in (1e-4, 1e-5):
        left, right = _one_sided_slopes(q, beta_c, h)
        assert abs(left - right) < 50 * h * abs(right) + 1e-12
    # the automatic-differentiation slope agrees with finite differences on both sides
    assert float(grad(beta_c - 1e-3)) == pytest.approx(_one_sided_slopes(q, beta_c - 1e-3, 1e-6)[0], rel=1e-5)
    assert float(grad(beta_c + 1e-3)) == pytest.approx(_one_sided_slopes(q, beta_c + 1e-3, 1e-6)[1], rel=1e-5)


def test_zero_flow_ratio_is_equation_2_52_and_tends_to_one():
    scales = sc.TurbineScales(873.15, 101325.0, 0.02, 1.0, 2e5, 1e5, 0.05, 3.5, np.zeros(1))
    gas = thermo.EXHAUST
    N, g = 1.8e5, 0.6
    omega = np.pi * N / 30.0
    k = float(gas.k)
    expected = (1.0 + omega**2 * 0.02**2 * g / (2.0 * float(gas.cp) * 873.15)) ** (k / (k - 1.0))
    assert float(sc.zero_flow_ratio(scales, N, g)) == pytest.approx(expected, rel=1e-13)
    assert float(sc.zero_flow_ratio(scales, 0.0, g)) == 1.0
    assert float(sc.zero_flow_ratio(scales, 1e3, g)) - 1.0 < 1e-4
    # flow vanishes exactly at beta_0 (beta_eff = 1), reverse below it
    q = lambda b: float(cv.orifice_flow(1.0, jnp.zeros(2), 1.25, g, scales, N, b, 0.01))  # noqa: E731
    assert q(expected) == 0.0 and q(expected - 0.01) < 0.0 < q(expected + 0.01)


def _map(speed_column, diameter=None):
    speed = np.repeat([5e4, 1e5], 4) if speed_column != "speed_corr_pct" else np.repeat([50.0, 100.0], 4)
    beta = np.tile([1.4, 1.8, 2.2, 2.6], 2) + np.repeat([0.0, 0.4], 4)
    meta = MapMeta(kind="turbine", speed_column=speed_column, flow_column="mass_flow_as_given", diameter_m=diameter)
    return TurbineMap(speed=speed, mass_flow=np.linspace(1, 2, 8), expansion_ratio=beta, meta=meta)


@pytest.mark.parametrize("column, diameter, expect", [
    ("speed_rpm", None, {"T_ref_K", "p_ref_Pa", "radius_m"}),
    ("speed_corr_pct", None, {"T_ref_K", "p_ref_Pa", "speed_rpm", "radius_m"}),
    ("speed_corr_pct", 0.05, {"T_ref_K", "p_ref_Pa", "speed_rpm"}),
    ("speed_rpm", 0.05, {"T_ref_K", "p_ref_Pa"}),
])
def test_nominal_scale_rule(column, diameter, expect):
    """Missing radius/speed unit: the median U/C of the points is NOMINAL_UC; the fit names what is nominal."""
    m = _map(column, diameter)
    scales, nominal = sc.scales_for(m)
    assert set(nominal) == expect
    uc = np.asarray(sc.blade_speed_ratio(scales, m.speed, m.expansion_ratio))
    if "radius_m" in nominal or "speed_rpm" in nominal:
        assert np.median(uc) == pytest.approx(sc.NOMINAL_UC, rel=1e-12)
    else:  # everything known: U from the given diameter and rpm
        u = np.pi * m.speed * 0.025 / 30.0
        c = np.sqrt(2 * float(thermo.EXHAUST.cp) * sc.NOMINAL_T_REF_K
                    * (1 - m.expansion_ratio ** (-(float(thermo.EXHAUST.k) - 1) / float(thermo.EXHAUST.k))))
        np.testing.assert_allclose(uc, u / c, rtol=1e-12)
    if diameter is not None:
        assert scales.radius_m == pytest.approx(diameter / 2)
