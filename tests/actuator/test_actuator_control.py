"""Compensator, FOPDT identification, lambda-tuned PID and the closed boost loop (spec 5.5-5.6)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.actuator import boost_plant as B
from jturbo.actuator import closed_loop as CL
from jturbo.actuator import control as C
from jturbo.actuator import reference as R
from jturbo.actuator import wastegate as W

PLANT = {k: jnp.asarray(v) for k, v in R.REFERENCE_PARAMS.items()}
CONSTS = R.REFERENCE_CONSTANTS
#: the controller's model of the actuator is not the plant: errors of the size of an identification
DESIGN = {**PLANT, "spring_k1": PLANT["spring_k1"] * 1.02, "ppwm_0": PLANT["ppwm_0"] - 0.3,
          "cda_1": PLANT["cda_1"] * 0.95, "damping": PLANT["damping"] * 1.1}
#: ... nor is the boost model: the simulated engine has 6 % more boost gain and a 15 % slower turbo
PLANT_BOOST = B.REFERENCE_BOOST._replace(dp_ref_kPa=B.REFERENCE_BOOST.dp_ref_kPa * 1.06,
                                         tau_ref_s=B.REFERENCE_BOOST.tau_ref_s * 1.15)
N_RPM = 1800.0  # between grid speeds: exercises the gain interpolation
LOOP_S = 12.0


def test_lambda_tuning_rules_4_15():
    m = C.FOPDT(K=-3.0, T=0.4, L=0.1)
    g = C.lambda_tuning(m, lam=0.5)
    assert g.K == pytest.approx((1 / -3.0) * (0.05 + 0.4) / (0.05 + 0.5))
    assert g.Ti == pytest.approx(0.45)
    assert g.Td == pytest.approx(0.4 * 0.1 / (0.1 + 0.8))
    s = C.ideal_to_series(*g)
    back = C.series_to_ideal(*s)
    np.testing.assert_allclose(back, g, rtol=1e-12)
    # series form (4.14) and the ideal form are the same transfer function: compare at s = 2j
    sj = 2.0j
    ser = s.K * (1 + 1 / (sj * s.Ti)) * (1 + sj * s.Td)
    ide = g.K * (1 + 1 / (sj * g.Ti) + sj * g.Td)
    assert ser == pytest.approx(ide)


def test_fopdt_identified_from_noisy_step():
    t = np.arange(0, 4.0, 0.005)
    y = np.asarray(C.fopdt_step_response(t, -3.2, 0.45, 0.09, -3.0, 180.0, 0.5))
    y = y + 0.05 * np.random.default_rng(1).standard_normal(t.size)
    two = C.fopdt_two_point(t, y, -3.0, 0.5)
    assert two.K == pytest.approx(-3.2, rel=0.02) and two.T == pytest.approx(0.45, rel=0.15)
    m, res = C.fit_fopdt(t, y, -3.0, 0.5)
    assert res.converged
    assert m.K == pytest.approx(-3.2, rel=0.005)
    assert m.T == pytest.approx(0.45, rel=0.02)
    assert m.L == pytest.approx(0.09, abs=0.005)


def test_pid_derivative_on_filtered_pv_and_tracking_antiwindup():
    g = C.PIDGains(K=2.0, Ti=0.5, Td=0.1)
    st = C.pid_init(y0=1.0, u0=0.0)
    s = C.PIDSettings(u_min=-100.0, u_max=100.0)
    # a reference step gives no derivative kick: the output jumps by exactly K * dr
    u, v, st1 = C.pid_update(st, g, 2.0, 1.0, 0.0, s)
    assert float(u) == pytest.approx(2.0 * 1.0)
    # a measurement step does give a derivative kick, of the filtered (T_f = T_d/N) size
    u2, _, _ = C.pid_update(st, g, 1.0, 2.0, 0.0, s)
    tf = g.Td / s.derivative_filter_N
    expected = -2.0 * 1.0 - 2.0 * g.Td * (s.h / (tf + s.h) * 1.0) / s.h
    assert float(u2) == pytest.approx(expected)
    # saturated for a long time: the tracking integrator stays near the limit instead of winding up
    sat = C.PIDSettings(u_min=0.0, u_max=10.0)
    st = C.pid_init(0.0, 0.0)
    for _ in range(400):  # 5 s of a large error
        u, v, st = C.pid_update(st, g, 100.0, 0.0, 0.0, sat)
    assert float(u) == 10.0
    # the integral settles where K*e + I - u_max balances the tracking term (not at K*e*t/Ti ~ 2000)
    Tt = np.sqrt(g.Ti * g.Td)
    I_eq = (10.0 - 2.0 * 100.0) + 2.0 * 100.0 * Tt / g.Ti  # fixed point of the tracking recursion
    assert float(st.integral) == pytest.approx(I_eq, rel=1e-3)
    # with the error reversed the output leaves the limit at once
    u, _, _ = C.pid_update(st, g, -1.0, 0.0, 0.0, sat)
    assert float(u) < 10.0


def test_inverse_actuator_model_and_compensator_law():
    inv = jax.jit(jax.vmap(lambda x: C.inverse_actuator_pwm12(PLANT, CONSTS, x)))
    xs = jnp.asarray([1.0, 2.0, 4.0, 7.0])
    pwm12 = inv(xs)
    y = jax.vmap(lambda u: W.static_state(PLANT, CONSTS, u, 12.0, 100e3, 32.5))(pwm12)
    np.testing.assert_allclose(np.asarray(y[:, 2]), np.asarray(xs), atol=1e-4)
    # (4.12): the compensated duty at U gives the plunger the duty PWM_12 would give at 12 V
    for U in (11.1, 12.0, 13.9):
        u_eff = W.effective_duty(C.voltage_compensate(40.0, U), U, CONSTS)
        assert float(u_eff) == pytest.approx(0.40)
    assert float(C.voltage_compensate(95.0, 11.1)) == 100.0  # saturates


@pytest.fixture(scope="module")
def compensator():
    return CL.compensator_experiment(DESIGN, PLANT, CONSTS, R.DEMO_POSITION_MM)


def test_uncompensated_voltage_drop_moves_the_wastegate_as_in_the_thesis(compensator):
    c = compensator
    # thesis Fig. 4.1: 13.9 -> 11.1 V moved the chamber pressure by 2500 Pa and the wastegate ~10 %
    assert 2000.0 < c["p_act_shift_uncompensated_Pa"] < 3500.0
    assert 8.0 < c["shift_uncompensated_pct_stroke"] < 14.0


def test_compensator_holds_position_within_one_percent(compensator):
    c = compensator
    # measured 0.528 % of stroke (10.99 % without); bound 1.2 x measured, so a 20 % regression fails
    assert c["shift_compensated_pct_stroke"] < 0.64
    assert c["shift_compensated_mm"] < 0.1 * c["shift_uncompensated_mm"]
    # after the transient (the 80 Hz sampling of a 20 ms voltage ramp) the position is unchanged
    t = c["t"]
    late = t > 3.0
    assert np.max(np.abs(c["x_compensated"][late] - c["x_before_compensated_mm"])) < 0.005  # mm


@pytest.fixture(scope="module")
def design():
    return CL.design_gain_schedule(DESIGN, CONSTS, B.REFERENCE_BOOST)


def test_gain_schedule_is_physical(design):
    fop = design.fopdt
    assert np.all(fop[..., 0] < 0)  # more PWM, more wastegate opening, less boost
    assert np.all((fop[..., 1] > 0.2) & (fop[..., 1] < 1.0))  # turbo lag and actuator: T ~ 0.3-0.6 s
    assert np.all((fop[..., 2] > 0.02) & (fop[..., 2] < 0.3))  # apparent dead time from the actuator
    # faster turbo at higher speed
    assert np.all(np.diff(fop[..., 1], axis=1) < 0)
    assert np.all(np.asarray(design.schedule.K) < 0)


@pytest.fixture(scope="module")
def step_run(design):
    ref, idx = CL.step_reference([150.0, 200.0, 240.0, 180.0], LOOP_S / 4)
    res = CL.simulate_boost_loop(PLANT, CONSTS, PLANT_BOOST, design.schedule, ref, N_RPM)
    return res, CL.step_metrics(res, idx)


def test_boost_steps_track_with_small_over_and_undershoot(step_run):
    res, metrics = step_run
    assert len(metrics) == 3
    # measured (with the reference model): overshoot 0.276 / 0.109 / 0.213 kPa, no undershoot, settle error
    # 0.155 / 0.094 / 0.142 kPa; bounds 1.2 x the largest (the thesis on the engine: undershoot <= 5 kPa,
    # overshoot <= 1 kPa on decreasing steps)
    for m in metrics:
        assert m.undershoot_kPa <= 0.05, m
        assert m.settle_error_kPa < 0.19, m
        assert m.overshoot_kPa <= 0.34, m
    # and it is fast: 90 % of each step within 1.5 s
    for m in metrics:
        k0 = int(round(m.t_step * C.CONTROL_RATE_HZ))
        e = np.sign(m.r1 - m.r0) * (res.p_boost[k0:] - m.r1)
        k90 = int(np.flatnonzero(e >= -0.1 * abs(m.r1 - m.r0))[0])
        assert k90 / C.CONTROL_RATE_HZ < 1.5


def test_without_the_reference_model_the_loop_overshoots_as_documented(design, step_run):
    """docs/identification.md: without the reference model the lambda-tuned loop overshoots reference steps
    by 7-26 kPa in simulation (here, measured: 15.4 / 12.3 / 14.2 kPa), with it by <= 0.3 kPa."""
    ref, idx = CL.step_reference([150.0, 200.0, 240.0, 180.0], LOOP_S / 4)
    res = CL.simulate_boost_loop(PLANT, CONSTS, PLANT_BOOST, design.schedule, ref, N_RPM, reference_model=False)
    off = CL.step_metrics(res, idx)
    on = step_run[1]
    for m_off, m_on in zip(off, on):
        assert 7.0 <= m_off.overshoot_kPa <= 26.0, m_off
        assert m_off.overshoot_kPa > 30.0 * m_on.overshoot_kPa
    assert 0.8 * 15.37 <= max(m.overshoot_kPa for m in off) <= 1.2 * 15.37


def test_step_metrics_on_hand_made_signals():
    """Overshoot, undershoot and settle error of signals whose values are known by construction."""
    ref, idx = CL.step_reference([100.0, 200.0, 150.0], 1.0, h=0.01)
    assert idx == [100, 200] and ref.size == 300
    p = np.full(300, 100.0)
    p[110:120] = 203.0  # up step: reaches 200 at k = 110, overshoots by 3 kPa ...
    p[120:200] = 199.0  # ... then falls back 1 kPa short and settles there
    p[200:300] = 160.0  # down step to 150: never reached, 10 kPa short at the end
    z = np.zeros(300)
    res = CL.LoopResult(np.arange(300) * 0.01, ref, p, p, z, z, z, z, z, z, z, ref)
    up, down = CL.step_metrics(res, idx)
    assert (up.t_step, up.r0, up.r1) == (1.0, 100.0, 200.0)
    assert (up.overshoot_kPa, up.undershoot_kPa, up.settle_error_kPa) == (3.0, 1.0, 1.0)
    assert (down.t_step, down.r0, down.r1) == (2.0, 200.0, 150.0)
    assert (down.overshoot_kPa, down.undershoot_kPa, down.settle_error_kPa) == (0.0, 10.0, 10.0)
    p2 = p.copy()
    p2[200:210], p2[210:300] = 147.5, 150.0  # down step overshoots by 2.5 kPa, then exact
    down2 = CL.step_metrics(res._replace(p_boost=p2), idx)[1]
    assert (down2.overshoot_kPa, down2.undershoot_kPa, down2.settle_error_kPa) == (2.5, 0.0, 0.0)


def test_voltage_disturbance_rejected_with_compensator(design):
    K = int(round(LOOP_S * C.CONTROL_RATE_HZ))
    ref = np.full(K, 200.0)
    tv, v = CL.voltage_series(K * C.PIDSettings().h, t_drop=4.0, t_back=8.0)
    runs = {comp: CL.simulate_boost_loop(PLANT, CONSTS, PLANT_BOOST, design.schedule, ref, N_RPM, volt_t=tv,
                                         volt=v, compensate=comp) for comp in (True, False)}
    w = runs[True].t >= 3.0
    err_c = np.mean(np.abs(runs[True].p_boost[w] - 200.0))
    err_u = np.mean(np.abs(runs[False].p_boost[w] - 200.0))
    # measured: mean error 0.062 kPa with the compensator (thesis on the engine: 1 kPa, 0.8 %), 3.56 kPa
    # without, largest 0.415 kPa; bounds 1.2 x measured (the uncompensated error: at least 0.8 x)
    assert err_c <= 0.075
    assert err_u > 2.85 and err_u > 20.0 * err_c  # the PID alone rejects it much worse
    assert np.max(np.abs(runs[True].p_boost[w] - 200.0)) < 0.5


def test_control_structure_figure_marks_the_reference_model_as_an_addition():
    from matplotlib.patches import FancyBboxPatch

    from jturbo.actuator.plot import plot_control_structure

    def blocks(fig):
        return [p for p in fig.axes[0].patches if isinstance(p, FancyBboxPatch)]

    with_rm, without = plot_control_structure(), plot_control_structure(reference_model=False)
    texts = [t.get_text() for t in with_rm.axes[0].texts]
    assert any("feed-forward" in t for t in texts) and any("compensator" in t for t in texts)
    assert any("PID" in t for t in texts) and any("reference model" in t for t in texts)
    assert not any("reference model" in t.get_text() for t in without.axes[0].texts)
    dashed = [p for p in blocks(with_rm) if p.get_linestyle() not in ("-", "solid")]
    assert len(dashed) == 1  # the one jturbo addition
    assert len(blocks(with_rm)) == len(blocks(without)) + 1
