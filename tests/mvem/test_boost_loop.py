"""Acceptance 4 of issue 23: the thesis' boost controller closing the loop on the MVEM (VEP4 + vacuum actuator).

One design (static boost map by root solves, two PWM step responses of the coupled plant, FOPDT fits) and
one compiled 80 Hz loop of one length (30 s), run three times: reference steps, and a 13.9 -> 11.1 V supply
drop with and without the compensator.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.actuator.closed_loop import step_reference, voltage_series
from jturbo.actuator.reference import REFERENCE_PARAMS
from jturbo.mvem import boost_control as BC
from jturbo.mvem import vep4

SPEED = 4000.0
P_GRID = (130.0, 150.0)
HOLD_S = 10.0  # the identified turbo time constant at 4000 rpm is ~3 s: a hold is ~3 T
LEVELS = (130.0, 150.0, 138.0)
DURATION = HOLD_S * len(LEVELS)


@pytest.fixture(scope="module")
def setup():
    model, params, lim = vep4.config("vep4_bounded")
    plant = BC.CoupledPlant(model)
    act = {k: jnp.asarray(v) for k, v in REFERENCE_PARAMS.items()}
    bd = BC.design(plant, params, act, lim["y_init"], p_grid=P_GRID, n_grid=(SPEED,))
    return plant, params, act, bd


def test_fopdt_from_mvem_steps_matches_the_static_gain_and_is_reported(setup):
    plant, params, act, bd = setup
    for i in range(len(P_GRID)):
        K, T, L = bd.fopdt[i, 0]
        print(f"FOPDT at {bd.p_op[i, 0]:.0f} kPa, {SPEED:.0f} rpm: K = {K:.3f} kPa/%, T = {T:.3f} s, L = {L:.3f} s")
        assert K < 0  # more PWM: more vacuum, wastegate opens, boost falls
        assert 0.3 < T < 20.0 and 0.0 <= L < T
        # independent truth: the steady boost at the stepped PWM (actuator statics + MVEM root solve)
        y_a = BC.plant_steady_state(plant, params, act, bd.y_rest[SPEED], bd.pwm_op[i, 0], 12.0, 90.0, SPEED)
        y_b = BC.plant_steady_state(plant, params, act, bd.y_rest[SPEED], bd.pwm_op[i, 0] + bd.dpwm, 12.0, 90.0,
                                    SPEED)
        dp = float(plant.boost_kPa(y_b) - plant.boost_kPa(y_a))
        assert K * bd.dpwm == pytest.approx(dp, rel=0.05)  # FOPDT: a first-order fit of the response
        # the operating point is where the feed-forward puts it
        assert float(plant.boost_kPa(y_a)) == pytest.approx(bd.p_op[i, 0], abs=1.0)


@pytest.fixture(scope="module")
def steps(setup):
    plant, params, act, bd = setup
    ref, idx = step_reference(LEVELS, HOLD_S)
    return BC.simulate_loop(plant, params, act, bd, ref, SPEED), idx


def test_reference_steps_tracked_within_the_thesis_tolerances(steps):
    res, idx = steps
    assert np.all(np.isfinite(res.states))
    assert np.all((res.wastegate >= 0.0) & (res.wastegate <= 1.0))
    assert np.all((res.pwm >= 0.0) & (res.pwm <= 100.0))
    m_up, m_down = BC.step_metrics(res, idx)
    print(m_up, m_down)
    assert m_up.r1 > m_up.r0 and m_down.r1 < m_down.r0
    assert m_up.undershoot_kPa <= 5.0
    assert m_down.overshoot_kPa <= 1.0
    for m in (m_up, m_down):
        assert m.settle_error_kPa <= 1.0
    # the loop moved the wastegate: more closed at 150 kPa than at 130 kPa
    n = int(HOLD_S * 80)
    assert res.wastegate[2 * n - 1] < res.wastegate[n - 1] - 0.03


@pytest.fixture(scope="module")
def voltage_drop(setup):
    plant, params, act, bd = setup
    ref = np.full(int(DURATION * 80), 140.0)
    t_v, volt = voltage_series(DURATION + 0.1, t_drop=10.0)
    out = {}
    for comp in (True, False):
        out[comp] = BC.simulate_loop(plant, params, act, bd, ref, SPEED, volt_t=t_v, volt=volt, compensate=comp)
    return out


def test_voltage_drop_compensated_mean_error_within_1_kPa(voltage_drop):
    after = lambda r: r.t >= 10.0  # noqa: E731
    err = {c: np.abs(r.p_boost - r.p_ref)[after(r)] for c, r in voltage_drop.items()}
    print({c: (float(e.mean()), float(e.max())) for c, e in err.items()})
    for r in voltage_drop.values():
        assert np.all(np.isfinite(r.states)) and np.all((r.wastegate >= 0) & (r.wastegate <= 1))
        assert r.volt[-1] == pytest.approx(11.1)
    assert err[True].mean() <= 1.0
    # without the compensator the wastegate jumps when the plunger sees less voltage: a larger excursion
    assert err[False].max() > 2.0 * err[True].max()
