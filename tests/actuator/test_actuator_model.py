"""The actuator model: orifice adapter, statics, voltage law, pump relay, and diffrax against scipy."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jturbo.actuator import orifice as O
from jturbo.actuator import reference as R
from jturbo.actuator import wastegate as W

P = {k: jnp.asarray(v) for k, v in R.REFERENCE_PARAMS.items()}
C = R.REFERENCE_CONSTANTS
DURATION_S = 3.0
static_state = jax.jit(W.static_state)


def test_orifice_flow_function_and_regularisation():
    g = O.GAMMA_AIR
    assert float(O.pi_crit()) == pytest.approx((2 / (g + 1)) ** (g / (g - 1)))
    choked = np.sqrt(g * (2 / (g + 1)) ** ((g + 1) / (g - 1)))
    assert float(O.psi(0.3)) == pytest.approx(choked, rel=1e-12)
    for pi in (0.6, 0.8, 0.95):  # outside the band it is (4.4) exactly
        exact = np.sqrt(2 * g / (g - 1) * (pi ** (2 / g) - pi ** ((g + 1) / g)))
        assert float(O.psi(pi)) == pytest.approx(exact, rel=1e-12)
    assert float(O.psi(1.0)) == 0.0
    slope = float(jax.grad(O.psi)(1.0))
    assert np.isfinite(slope) and -40 < slope < -5  # finite, unlike d(4.4)/dPi at 1
    # signed flow: antisymmetric, zero with finite slope at equal pressures, (4.3) when choked
    T = 293.15
    m = float(O.mass_flow_bidirectional(100e3, 30e3, T, 1e-6))
    assert m == pytest.approx(100e3 / np.sqrt(O.R_AIR * T) * 1e-6 * choked, rel=1e-12)
    assert float(O.mass_flow_bidirectional(30e3, 100e3, T, 1e-6)) == pytest.approx(-m)
    dm = jax.grad(lambda p: O.mass_flow_bidirectional(p, 50e3, T, 1e-6))(50e3)
    assert np.isfinite(float(dm)) and float(dm) > 0


def test_supply_voltage_enters_as_u_over_12_times_pwm():
    a = static_state(P, C, 40.0, 12.0, 100e3, 32.0)
    b = static_state(P, C, 40.0 * 12.0 / 13.9, 13.9, 100e3, 32.0)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-9)
    c = static_state(P, C, 40.0, 11.1, 100e3, 32.0)
    assert float(c[2]) < float(a[2]) - 0.3  # lower voltage -> weaker plunger -> less vacuum -> less open


def test_statics_are_consistent():
    # chamber pressure balance (zero net chamber flow) and force balance at the static state
    for pwm in (10.0, 35.0, 60.0, 90.0):
        y = static_state(P, C, pwm, 12.0, 100e3, 32.0)
        u = W.effective_duty(pwm, 12.0, C)
        m_act, _ = W.chamber_flows(P, C, y[0], y[1], u, 100e3)
        assert abs(float(m_act)) < 1e-12
        F = ((100e3 - float(y[1]) * 1e3) * C.membrane_area_m2 - float(W.spring_force_N(P, y[2]))
             + float(W.stop_force_N(y[2], C)))
        assert abs(F) < 1e-6
    xs = [float(static_state(P, C, pwm, 12.0, 100e3, 32.0)[2]) for pwm in np.linspace(25, 95, 8)]
    assert np.all(np.diff(xs) > 0)  # more duty, more vacuum, more open


@pytest.fixture(scope="module")
def steps_truth():
    t, pwm, volt = R.input_profile("pwm_steps", DURATION_S)
    p_amb = np.full_like(t, 100e3)
    out = R._simulate_truth_jit(P, jnp.asarray(t), jnp.asarray(pwm), jnp.asarray(volt), jnp.asarray(p_amb),
                                dahl=False, consts=C, p_tank0_kPa=34.6)
    return t, pwm, volt, p_amb, {k: np.asarray(v) for k, v in out.items()}


def test_diffrax_solution_matches_scipy_radau(steps_truth):
    """Independent integrator (scipy Radau, implicit) on the same right-hand side and inputs."""
    t, pwm, volt, p_amb, out = steps_truth
    inputs = W.make_inputs(t, pwm, volt, p_amb)
    rhs = jax.jit(lambda tt, y: W.vector_field(tt, y, (P, C, inputs)))
    jac = jax.jit(jax.jacfwd(lambda tt, y: W.vector_field(tt, y, (P, C, inputs)), argnums=1))
    y0 = np.asarray(static_state(P, C, pwm[0], volt[0], 100e3, 34.6))
    sol = solve_ivp(lambda tt, y: np.asarray(rhs(tt, jnp.asarray(y))), (t[0], t[-1]), y0, method="Radau",
                    t_eval=t, rtol=1e-8, atol=1e-8, max_step=5e-3,
                    jac=lambda tt, y: np.asarray(jac(tt, jnp.asarray(y))))
    assert sol.success
    np.testing.assert_allclose(out["p_actuator_Pa"], sol.y[1] * 1e3, atol=20.0)  # Pa (noise is 100 Pa)
    np.testing.assert_allclose(out["p_tank_Pa"], sol.y[0] * 1e3, atol=20.0)
    np.testing.assert_allclose(out["position_mm"], sol.y[2], atol=2e-3)


@pytest.fixture(scope="module")
def hold_truth():
    """Constant 45 % PWM (the voltage-drop input, same length: same compiled solve), tank at 34.95 kPa."""
    t, pwm, volt = R.input_profile("voltage_drop", DURATION_S)
    p_amb = np.full_like(t, 100e3)
    out = R._simulate_truth_jit(P, jnp.asarray(t), jnp.asarray(pwm), jnp.asarray(volt), jnp.asarray(p_amb),
                                dahl=False, consts=C, p_tank0_kPa=34.95)
    return {k: np.asarray(v) for k, v in out.items()}


def test_pump_relay_switches_at_35_and_30_kPa(hold_truth):
    p = hold_truth["p_tank_Pa"] / 1e3
    # from 34.95 kPa the leaks raise the tank pressure until the pump starts at 35 kPa ...
    i_on = int(np.argmax(p))
    assert i_on > 0 and np.all(np.diff(p[: i_on + 1]) > 0)
    assert 34.97 < p[i_on] < 35.03
    # ... then it drains to 30 kPa and stops there (not at 35 kPa on the way down: hysteresis)
    i_off = i_on + int(np.argmin(p[i_on:]))
    assert np.all(np.diff(p[i_on + 20: i_off]) < 0)
    assert 29.97 < p[i_off] < 30.03
    assert p[-1] > p[i_off] + 0.5 and np.all(np.diff(p[i_off + 20:]) > 0)  # off: leaks refill
    rate_on = (p[i_off - 100] - p[i_on + 100]) / ((i_off - i_on - 200) * 1e-3)  # kPa/s
    assert -4.0 < rate_on < -2.0  # 0.08 g/s from 2 L at 293 K is -3.4 kPa/s, less the leaks


def test_chamber_and_position_follow_steps(steps_truth):
    t, pwm, volt, p_amb, out = steps_truth
    # at the end of each 1 s hold the response is (nearly) static
    for t_end in (0.99, 1.99, 2.99):
        i = int(round(t_end * 1000))
        ys = static_state(P, C, pwm[i], volt[i], 100e3, out["p_tank_Pa"][i] / 1e3)
        assert out["p_actuator_Pa"][i] == pytest.approx(float(ys[1]) * 1e3, abs=300.0)
        assert out["position_mm"][i] == pytest.approx(float(ys[2]), abs=0.05)
