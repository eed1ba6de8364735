"""Dimensionless groups Ma, Phi, Psi, U/C and their inverses (spec (2.37)-(2.39), (2.45))."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo import thermo

AIR14 = thermo.Gas.from_k(287.05, 1.4)  # cp = 1004.675 J/(kg K)
EXH43 = thermo.Gas.from_k(288.0, 4.0 / 3.0)  # cp = 1152 J/(kg K), (k-1)/k = 0.25
T_REF, P_REF, R_C = 298.15, 101325.0, 0.025

tip = jax.jit(thermo.blade_tip_speed)
mach = jax.jit(thermo.inlet_mach_number)
phi = jax.jit(thermo.flow_coefficient)
psi = jax.jit(thermo.head_coefficient)
pi_from_psi = jax.jit(thermo.pressure_ratio_from_head_coefficient)
m_from_phi = jax.jit(thermo.mass_flow_from_flow_coefficient)
uc = jax.jit(thermo.blade_speed_ratio)
pi_from_uc = jax.jit(thermo.expansion_ratio_from_blade_speed_ratio)


def test_hand_values():
    # U = pi * 1e5 rpm * 0.025 m / 30 = 261.79939 m/s
    assert float(tip(1e5, R_C)) == pytest.approx(261.79939, rel=1e-7)
    # sqrt(1.4 * 287.05 * 298.15) = 346.14670 m/s -> Ma = 0.7563249
    assert float(mach(1e5, R_C, T_REF, AIR14)) == pytest.approx(0.7563249, rel=1e-6)
    # Psi = 2 * 1004.675 * 298.15 * (2**(0.4/1.4) - 1 = 0.2190137) / 261.79939**2 = 1.914363
    assert float(psi(2.0, 1e5, R_C, T_REF, AIR14)) == pytest.approx(1.914363, rel=1e-6)
    # Phi = 0.1 * 287.05 * 298.15 / ((pi^2/30) * 0.025^3 * 101325 * 1e5) = 0.1643150
    assert float(phi(0.1, 1e5, R_C, T_REF, P_REF, AIR14)) == pytest.approx(0.1643150, rel=1e-6)
    # U/C: U = pi*120000*0.02/30 = 251.32741; C = sqrt(2*1152*873.15*(1 - 0.5**0.25)) = 565.75142
    assert float(uc(120000.0, 0.02, 2.0, 873.15, EXH43)) == pytest.approx(251.32741 / 565.75142, rel=1e-6)


def test_flow_coefficient_equals_moraal_form():
    # Moraal (M25): Phi = m / (rho01 (pi/4) D^2 U_c), rho01 = p_ref / (R T_ref)
    m = jnp.linspace(0.02, 0.3, 6)
    N = jnp.linspace(3e4, 2e5, 6)
    rho = P_REF / (287.05 * T_REF)
    moraal = m / (rho * np.pi / 4 * (2 * R_C) ** 2 * tip(N, R_C))
    np.testing.assert_allclose(phi(m, N, R_C, T_REF, P_REF, AIR14), moraal, rtol=1e-13)


def test_round_trips():
    N = jnp.linspace(1e4, 2.2e5, 12)
    Pi = jnp.linspace(0.9, 4.5, 12)  # includes Pi < 1 (negative head)
    Psi = psi(Pi, N, R_C, T_REF, thermo.AIR)
    np.testing.assert_allclose(pi_from_psi(Psi, N, R_C, T_REF, thermo.AIR), Pi, rtol=1e-12)
    m = jnp.linspace(0.01, 0.5, 12)
    Phi = phi(m, N, R_C, T_REF, P_REF, thermo.AIR)
    np.testing.assert_allclose(m_from_phi(Phi, N, R_C, T_REF, P_REF, thermo.AIR), m, rtol=1e-13)
    Ma = mach(N, R_C, T_REF, thermo.AIR)
    np.testing.assert_allclose(thermo.speed_from_mach_number(Ma, R_C, T_REF, thermo.AIR), N, rtol=1e-13)
    np.testing.assert_allclose(thermo.speed_from_tip_speed(tip(N, R_C), R_C), N, rtol=1e-14)
    Pit = jnp.linspace(1.05, 4.0, 12)
    UC = uc(N, 0.02, Pit, 873.15, thermo.EXHAUST)
    np.testing.assert_allclose(pi_from_uc(UC, N, 0.02, 873.15, thermo.EXHAUST), Pit, rtol=1e-11)


def test_limits_and_safe_values():
    # Psi = 0 at Pi = 1; a head below the physical minimum gives Pi = 0, not NaN
    assert float(psi(1.0, 1e5, R_C, T_REF, AIR14)) == 0.0
    out = pi_from_psi(jnp.array([-1e6, 0.0]), 1e5, R_C, T_REF, AIR14)
    np.testing.assert_array_equal(out, [0.0, 1.0])
    # spouting velocity: 0 at Pi_t = 1 with a finite gradient; U/C -> +inf there
    C, dC = jax.jit(jax.value_and_grad(thermo.spouting_velocity))(1.0, 873.15, thermo.EXHAUST)
    assert float(C) == 0.0 and np.isfinite(float(dC))
    assert float(uc(1e5, 0.02, 1.0, 873.15, thermo.EXHAUST)) == np.inf
    # grads of the groups wrt the radius (a fitted scale when the diameter is unknown) are finite
    def groups(r):
        return thermo.head_coefficient(2.0, 1e5, r, T_REF) + thermo.flow_coefficient(0.1, 1e5, r, T_REF, P_REF)

    g = jax.jit(jax.grad(groups))(R_C)
    assert np.isfinite(float(g))
