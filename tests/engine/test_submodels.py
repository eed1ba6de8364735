"""Sub-models (spec 06 §6.3) against hand values and closed forms (issue 20 acceptance 3: penetration, Watson)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.engine import submodels as sm


def test_tip_penetration_is_hiroyasu_arai():
    rho_f, d0, rho_a, dp = 830.0, 0.16e-3, 30.0, 1.4e8 - 6e6
    t_b = 28.65 * rho_f * d0 / np.sqrt(rho_a * dp)
    t1, t2 = 0.5 * t_b, 3.0 * t_b
    assert float(sm.tip_penetration(t1, rho_f, d0, rho_a, dp)) == pytest.approx(0.39 * np.sqrt(2 * dp / rho_f) * t1, rel=1e-12)
    assert float(sm.tip_penetration(t2, rho_f, d0, rho_a, dp)) == pytest.approx(
        2.95 * (dp / rho_a) ** 0.25 * np.sqrt(d0 * t2), rel=1e-12)
    # the two branches meet at t_b (continuity of the correlation), within 0.1 %
    s_lo = float(sm.tip_penetration(t_b * (1 - 1e-9), rho_f, d0, rho_a, dp))
    s_hi = float(sm.tip_penetration(t_b * (1 + 1e-9), rho_f, d0, rho_a, dp))
    assert s_lo == pytest.approx(s_hi, rel=1e-3)
    # (2.9) with C_d^2 = 4.351 / 28.65 is the same break-up time
    assert float(sm.breakup_time(rho_f, d0, np.sqrt(4.351 / 28.65), rho_a, dp)) == pytest.approx(t_b, rel=1e-12)


def test_spray_velocity_is_penetration_slope_away_from_breakup():
    rho_f, d0, rho_a, dp = 830.0, 0.16e-3, 30.0, 1.3e8
    t = 2e-3
    dS = jax.grad(lambda t_: sm.tip_penetration(t_, rho_f, d0, rho_a, dp))(t)
    assert float(sm.spray_velocity(t, rho_f, d0, rho_a, dp)) == pytest.approx(float(dS), rel=1e-3)
    assert float(sm.entrained_mass(1.0, 200.0, 50.0, 1.0)) == pytest.approx(3.0)


@pytest.mark.parametrize("p_atm,T", [(40.0, 850.0), (60.0, 950.0), (80.0, 1000.0)])
def test_ignition_integral_matches_watson_at_constant_state(p_atm, T):
    """(2.16) at constant p, T reaches 1 at tau_Watson = 3.45 p^-1.02 exp(2100/T) ms."""
    tau_watson = 3.45e-3 * p_atm**-1.02 * np.exp(2100.0 / T)
    p = p_atm * sm.ATM
    dt = tau_watson / 2000.0
    integral = jnp.cumsum(jnp.full(4000, dt) / sm.ignition_delay_s(p, T))
    t_soc = (int(jnp.argmax(integral >= 1.0)) + 1) * dt
    assert t_soc == pytest.approx(tau_watson, rel=1e-3)


def test_k_epsilon_decay_at_constant_density():
    """(2.11)-(2.12) at constant rho: k(t) = k0 (1 + (C2-1) eps0 t / k0)^(-1/(C2-1)) (closed form)."""
    k0, e0 = 60.0, 5e4
    k, e, dt = k0, e0, 1e-7
    for _ in range(10000):
        dk, de = sm.k_epsilon_rhs(k, e, 1.0, 0.0)
        k, e = k + dt * dk, e + dt * de
    c = sm.C_EPS2 - 1.0
    assert float(k) == pytest.approx(k0 * (1 + c * e0 * 1e-3 / k0) ** (-1 / c), rel=2e-3)
    kI, eI = sm.k_epsilon_ivc(10.0, 1.0, 0.01)
    assert float(kI) == pytest.approx(150.0) and float(eI) == pytest.approx(150.0**1.5 / 0.01)


def test_characteristic_time_and_soot_hand_values():
    assert float(sm.delay_coefficient(0.0)) == 0.0
    assert float(sm.delay_coefficient(1.0)) == pytest.approx((1 - np.exp(-1)) / 0.632)
    tl = float(sm.laminar_time(10.0, 20.0, 2500.0))  # mol/m^3
    hand = (10e-6) ** 0.75 * (20e-6) ** -1.5 * np.exp(77.3e3 / (8.314462618 * 2500.0)) / 7.68e8
    assert tl == pytest.approx(hand, rel=1e-12)
    form, ox = sm.soot_rates(1e-5, 1e-7, 0.1, 80e5, 2200.0, 150.0, 100.0)
    assert float(form) == pytest.approx(150.0 * 1e-5 * 80**0.5 * np.exp(-12500 * 4.184 / (8.314462618 * 2200)), rel=1e-12)
    assert float(ox) == pytest.approx(100.0 * 1e-7 * 0.1 * 80**1.8 * np.exp(-14000 * 4.184 / (8.314462618 * 2200)), rel=1e-12)


def test_evaporation_and_woschni_hand_values():
    assert float(sm.fuel_vapour_pressure(sm.FUEL_T_BOIL)) == pytest.approx(sm.ATM)
    D = float(sm.fuel_vapour_diffusivity(300.0, sm.ATM))
    assert 4e-6 < D < 7e-6  # n-dodecane in air at 300 K, 1 atm: ~5e-6 m^2/s
    r = float(sm.evaporation_rate(10e-6, 1e6, 50e5, 900.0, 550.0, 0.0, 20.0))
    T_film = 725.0
    Dv = float(sm.fuel_vapour_diffusivity(T_film, 50e5))
    pvs = float(sm.fuel_vapour_pressure(550.0))
    hand = np.pi * 10e-6 * 1e6 * Dv * 2.0 * 50e5 / (8.314462618 / sm.FUEL_M * T_film) * np.log(50e5 / (50e5 - pvs))
    assert r == pytest.approx(hand, rel=1e-6)  # Sh carries a 1e-12 regulariser under the square root
    h = float(sm.woschni_coefficient(0.1, 50e5, 1000.0, 20.0))
    assert h == pytest.approx(3.26 * 0.1**-0.2 * 5000**0.8 * 1000**-0.55 * 20**0.8, rel=1e-12)
    q = float(sm.wall_heat_flux(500.0, 1500.0, 450.0, 0.1))
    assert q == pytest.approx(500 * 1050 + 0.1 * 5.670374419e-8 * (1500**4 - 450**4), rel=1e-12)
