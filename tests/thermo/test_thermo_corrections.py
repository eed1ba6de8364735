"""Corrected variables (1.1)-(1.3), (1.5)-(1.9) and efficiencies/powers (1.4), (1.10)-(1.12)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo import thermo

J = {name: jax.jit(getattr(thermo, name)) for name in [
    "corrected_mass_flow", "mass_flow_from_corrected", "corrected_speed", "speed_from_corrected",
    "turbine_flow_parameter", "mass_flow_from_flow_parameter", "turbine_speed_parameter",
    "speed_from_speed_parameter", "flow_parameter_from_corrected", "corrected_from_flow_parameter",
    "rereference_mass_flow", "compressor_isentropic_efficiency", "compressor_outlet_temperature",
    "turbine_isentropic_efficiency", "turbine_outlet_temperature",
]}  # fmt: skip

AIR14 = thermo.Gas.from_k(287.05, 1.4)  # cp = 1004.675, k = 1.4 exactly: round hand arithmetic
EXH43 = thermo.Gas.from_k(288.0, 4.0 / 3.0)  # cp = 1152, (k-1)/k = 0.25
T_REF, P_REF = 298.15, 101325.0


def test_corrected_flow_and_speed_hand_values():
    # sqrt(318.15 / 298.15) = 1.0329958; 0.9e5 / 1.01325e5 = 0.8882309
    # m_corr = 0.2 * 1.0329958 / 0.8882309 = 0.2325962 kg/s; N_corr = 150000 / 1.0329958 = 145208.72 rpm
    assert float(J["corrected_mass_flow"](0.2, 318.15, 0.9e5, T_REF, P_REF)) == pytest.approx(0.2325962, rel=1e-6)
    assert float(J["corrected_speed"](150000.0, 318.15, T_REF)) == pytest.approx(145208.72, rel=1e-7)
    # at the reference state the correction is the identity
    assert float(J["corrected_mass_flow"](0.2, T_REF, P_REF, T_REF, P_REF)) == pytest.approx(0.2, rel=1e-15)


def test_flow_and_speed_parameters_hand_values():
    # sqrt(873.15) = 29.549112; TFP = 0.3 * 29.549112 / 2e5 = 4.432367e-5; TSP = 120000 / 29.549112 = 4061.036
    assert float(J["turbine_flow_parameter"](0.3, 873.15, 2.0e5)) == pytest.approx(4.432367e-5, rel=1e-6)
    assert float(J["turbine_speed_parameter"](120000.0, 873.15)) == pytest.approx(4061.036, rel=1e-6)


def test_round_trips_on_arrays():
    rng = np.random.default_rng(0)
    m = jnp.asarray(rng.uniform(0.01, 1.0, 50))
    N = jnp.asarray(rng.uniform(1e4, 2e5, 50))
    T0 = jnp.asarray(rng.uniform(250.0, 1100.0, 50))
    p0 = jnp.asarray(rng.uniform(0.5e5, 4e5, 50))
    mc = J["corrected_mass_flow"](m, T0, p0, T_REF, P_REF)
    np.testing.assert_allclose(J["mass_flow_from_corrected"](mc, T0, p0, T_REF, P_REF), m, rtol=1e-14)
    np.testing.assert_allclose(J["speed_from_corrected"](J["corrected_speed"](N, T0, T_REF), T0, T_REF), N, rtol=1e-14)
    tfp = J["turbine_flow_parameter"](m, T0, p0)
    np.testing.assert_allclose(J["mass_flow_from_flow_parameter"](tfp, T0, p0), m, rtol=1e-14)
    np.testing.assert_allclose(J["speed_from_speed_parameter"](J["turbine_speed_parameter"](N, T0), T0), N, rtol=1e-14)
    # TFP from corrected flow agrees with TFP from physical flow (1.5) + (1.6)
    np.testing.assert_allclose(J["flow_parameter_from_corrected"](mc, T_REF, P_REF), tfp, rtol=1e-14)
    np.testing.assert_allclose(J["corrected_from_flow_parameter"](tfp, T_REF, P_REF), mc, rtol=1e-14)
    # re-referencing equals correcting the physical flow with the new reference
    mc2 = J["rereference_mass_flow"](mc, T_REF, P_REF, 288.15, 1.0e5)
    np.testing.assert_allclose(mc2, J["corrected_mass_flow"](m, T0, p0, 288.15, 1.0e5), rtol=1e-14)
    # vmap agrees with broadcasting
    vm = jax.jit(jax.vmap(thermo.corrected_mass_flow, in_axes=(0, 0, 0, None, None)))(m, T0, p0, T_REF, P_REF)
    np.testing.assert_allclose(vm, mc, rtol=1e-15)
    s = thermo.rereference_speed(145208.72, T_REF, 288.15)
    assert float(s) == pytest.approx(145208.72 * np.sqrt(T_REF / 288.15), rel=1e-14)


def test_ratios():
    assert float(thermo.compressor_pressure_ratio(1.0e5, 2.5e5)) == pytest.approx(2.5)
    assert float(thermo.turbine_expansion_ratio(2.0e5, 1.0e5)) == pytest.approx(2.0)
    assert float(thermo.invert_ratio(0.5)) == pytest.approx(2.0)


def test_compressor_efficiency_hand_value_and_inverse():
    # 2.5**(0.4/1.4) = 1.2992632; eta = 0.2992632 / (400/300 - 1) = 0.8977897
    eta = J["compressor_isentropic_efficiency"](300.0, 400.0, 2.5, AIR14)
    assert float(eta) == pytest.approx(0.8977897, rel=1e-7)
    assert float(J["compressor_outlet_temperature"](300.0, 2.5, eta, AIR14)) == pytest.approx(400.0, rel=1e-14)
    # eta = 1: T02 is the isentropic temperature T01 * Pi**((k-1)/k)
    assert float(J["compressor_outlet_temperature"](300.0, 2.5, 1.0, AIR14)) == pytest.approx(300 * 1.2992632, rel=1e-7)


def test_turbine_efficiency_hand_value_and_inverse():
    # (1/2)**0.25 = 0.8408964; T04 = 900 * (1 - 0.7 * 0.1591036) = 799.76474 K
    T04 = J["turbine_outlet_temperature"](900.0, 2.0, 0.7, EXH43)
    assert float(T04) == pytest.approx(799.76474, rel=1e-7)
    assert float(J["turbine_isentropic_efficiency"](900.0, T04, 2.0, EXH43)) == pytest.approx(0.7, rel=1e-13)


def test_round_trip_efficiency_arrays():
    Pi = jnp.linspace(1.1, 4.0, 9)
    eta = jnp.linspace(0.5, 0.95, 9)
    T02 = J["compressor_outlet_temperature"](293.0, Pi, eta, thermo.AIR)
    np.testing.assert_allclose(J["compressor_isentropic_efficiency"](293.0, T02, Pi, thermo.AIR), eta, rtol=1e-12)
    T04 = J["turbine_outlet_temperature"](950.0, Pi, eta, thermo.EXHAUST)
    np.testing.assert_allclose(J["turbine_isentropic_efficiency"](950.0, T04, Pi, thermo.EXHAUST), eta, rtol=1e-12)
    assert np.all(np.asarray(T02) > 293.0) and np.all(np.asarray(T04) < 950.0)


def test_powers_and_thermomechanical_efficiency():
    # P_c = 0.1 kg/s * 1005 J/(kg K) * 100 K = 10050 W
    assert float(thermo.compressor_power(0.1, 300.0, 400.0)) == pytest.approx(10050.0)
    P = thermo.compressor_power_from_efficiency(0.1, 300.0, 2.5, 0.8977897, AIR14)
    assert float(P) == pytest.approx(0.1 * 1004.675 * 100.0, rel=1e-6)
    eta = thermo.compressor_efficiency_from_power(P, 0.1, 300.0, 2.5, AIR14)
    assert float(eta) == pytest.approx(0.8977897, rel=1e-12)
    # turbine: 0.11 kg/s * 1152 * 900 K * 0.7 * 0.1591036 = 12701.3 W, equal to m cp (T03 - T04)
    Pt = thermo.turbine_power_from_efficiency(0.11, 900.0, 2.0, 0.7, EXH43)
    assert float(Pt) == pytest.approx(0.11 * 1152 * 900 * 0.7 * 0.1591036, rel=1e-6)
    assert float(thermo.turbine_power(0.11, 900.0, 799.76474, EXH43)) == pytest.approx(float(Pt), rel=1e-7)
    # shaft balance P_c = eta_m P_t with eta_m = 0.95: eta_tm = eta_m * eta_t = 0.665 (1.12)
    T02 = 300.0 + 0.95 * float(Pt) / (0.1 * 1004.675)
    eta_tm = thermo.thermomechanical_efficiency(0.1, 300.0, T02, 0.11, 900.0, 2.0, AIR14, EXH43)
    assert float(eta_tm) == pytest.approx(0.665, rel=1e-12)


def test_gradients_match_analytic():
    # dT02/deta = -T01 (Pi**((k-1)/k) - 1) / eta**2
    g = jax.jit(jax.grad(thermo.compressor_outlet_temperature, argnums=2))(300.0, 2.5, 0.8, AIR14)
    assert float(g) == pytest.approx(-300.0 * 0.2992632 / 0.64, rel=1e-6)
    # dT04/deta = -T03 (1 - (1/Pi)**((k-1)/k))
    g = jax.jit(jax.grad(thermo.turbine_outlet_temperature, argnums=2))(900.0, 2.0, 0.7, EXH43)
    assert float(g) == pytest.approx(-900.0 * 0.1591036, rel=1e-6)
