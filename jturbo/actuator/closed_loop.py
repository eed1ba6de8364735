"""Simulations around the controller: compensator test, gain-schedule design, 80 Hz boost loop.

- :func:`compensator_experiment` — thesis Figure 4.13: hold a desired wastegate position through a
  13.9 V -> 11.1 V supply drop with and without the compensator (4.12).
- :func:`design_gain_schedule` — spec 5.6: over a grid of (desired boost, engine speed) compute the
  static feed-forward (inverse boost statics, then inverse actuator model), identify a FOPDT model
  (4.13) from a PWM step of the *design model* (actuator + boost plant), lambda-tune (4.15).
- :func:`simulate_boost_loop` — the discrete 80 Hz controller (feed-forward + gain-scheduled PID +
  compensator) against the continuous plant (actuator ODE + boost model), one diffrax solve per
  controller period inside ``lax.scan``; the PWM is held between samples (the 300 Hz PWM carrier is
  averaged by the plunger, as in the model).
- :func:`step_metrics` — overshoot/undershoot of reference steps (definitions in its docstring).

The controller is designed on a model that differs from the simulated plant where the caller says so
(e.g. identified actuator parameters and a boost model with other gain/time constant), as the thesis
tuned on the MVEM and tested on the engine.
"""

from __future__ import annotations

from typing import NamedTuple

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from jturbo.actuator.boost_plant import (
    BoostPlantParams,
    HeldInputs,
    boost_rise_kPa,
    boost_steady_kPa,
    plant_vector_field,
    wastegate_for_boost_mm,
)
from jturbo.actuator.control import (
    CONTROL_RATE_HZ,
    GainSchedule,
    PIDSettings,
    controller_sample,
    fit_fopdt,
    inverse_actuator_pwm12,
    lambda_tuning,
    pid_init,
    schedule_lookup,
    voltage_compensate,
)
from jturbo.actuator.wastegate import (
    ActuatorConstants,
    SolverOptions,
    make_inputs,
    simulate,
    stable_dtmax,
    static_state,
)

NOMINAL_V = 13.9
DROPPED_V = 11.1


def voltage_drop_profile(t, t_drop, t_back=None, *, v0=NOMINAL_V, v1=DROPPED_V, ramp_s=0.02):
    """Supply voltage [V]: ``v0``, falling to ``v1`` at ``t_drop`` (over ``ramp_s``), back at ``t_back``."""
    knots_t = [t[0], t_drop, t_drop + ramp_s]
    knots_v = [v0, v0, v1]
    if t_back is not None:
        knots_t += [t_back, t_back + ramp_s]
        knots_v += [v1, v0]
    knots_t.append(max(t[-1], knots_t[-1] + 1e-3))
    knots_v.append(knots_v[-1])
    return np.interp(t, knots_t, knots_v)


def voltage_series(duration_s, t_drop=None, t_back=None, fs_hz=1000.0):
    """``(t, U)`` on a 1 kHz grid over ``[0, duration_s]``: 13.9 V, optionally dropping to 11.1 V at
    ``t_drop`` and back at ``t_back`` (the grid only depends on the duration, so loops of equal length
    share one compiled simulation)."""
    t = np.arange(int(round(duration_s * fs_hz)) + 1) / fs_hz
    if t_drop is None:
        return t, np.full(t.size, NOMINAL_V)
    return t, voltage_drop_profile(t, t_drop, t_back)


# --- compensator -------------------------------------------------------------------------------

def compensator_experiment(model_params, plant_params, consts: ActuatorConstants, x_des_mm: float, *,
                           duration_s: float = 6.0, t_drop: float = 2.0, t_back: float | None = None,
                           p_tank_kPa: float = 32.5, fs_hz: float = 1000.0,
                           options: SolverOptions = SolverOptions(rtol=1e-7, atol=1e-7)):
    """Hold ``x_des_mm`` through a 13.9 -> 11.1 V drop: uncompensated (PWM fixed at the value right for
    13.9 V) and compensated (``PWM = 12/U * PWM_12`` recomputed at 80 Hz, held in between).

    ``model_params`` give the inverse model (PWM_12 for the position), ``plant_params`` the simulated
    actuator. Returns a dict of arrays (``t``, ``volt``, ``pwm_*``, ``x_*``, ``p_act_*``) and the shifts
    ``shift_*_mm`` (max |x - x(before the drop)| after the drop) and ``shift_*_pct_stroke``.
    """
    pwm12 = float(inverse_actuator_pwm12(model_params, consts, x_des_mm, p_tank_kPa=p_tank_kPa))
    n = int(round(duration_s * fs_hz)) + 1
    t = np.arange(n) / fs_hz
    volt = voltage_drop_profile(t, t_drop, t_back)
    h = 1.0 / CONTROL_RATE_HZ
    k = np.floor(t / h + 1e-9).astype(int)
    v_sampled = volt[np.searchsorted(t, k * h - 1e-12)]  # voltage read at each controller sample
    pwm_comp = np.asarray(voltage_compensate(pwm12, v_sampled))
    pwm_unc = np.full(n, float(voltage_compensate(pwm12, NOMINAL_V)))
    p_amb = np.full(n, 100e3)
    out = {"t": t, "volt": volt, "pwm12": pwm12, "pwm_uncompensated": pwm_unc, "pwm_compensated": pwm_comp}
    for name, pwm in (("uncompensated", pwm_unc), ("compensated", pwm_comp)):
        y0 = static_state(plant_params, consts, pwm[0], volt[0], 100e3, p_tank_kPa)
        ys, _ = _simulate_jit(plant_params, consts, t, pwm, volt, p_amb, y0, t, options)
        ys = np.asarray(ys)
        out[f"x_{name}"] = ys[:, 2]
        out[f"p_act_{name}"] = ys[:, 1] * 1e3
        out[f"p_tank_{name}"] = ys[:, 0] * 1e3
        before = ys[(t > t_drop - 0.5) & (t < t_drop), 2].mean()
        after = t >= t_drop
        shift = float(np.max(np.abs(ys[after, 2] - before)))
        out[f"shift_{name}_mm"] = shift
        out[f"shift_{name}_pct_stroke"] = 100.0 * shift / consts.stroke_mm
        out[f"shift_{name}_pct_position"] = 100.0 * shift / max(abs(before), 1e-9)
        p_before = ys[(t > t_drop - 0.5) & (t < t_drop), 1].mean()
        out[f"p_act_shift_{name}_Pa"] = float(np.max(np.abs(ys[after, 1] - p_before))) * 1e3
        out[f"x_before_{name}_mm"] = float(before)
    return out


def _simulate(params, consts, t, pwm, volt, p_amb, y0, t_out, options):
    return simulate(params, consts, t, pwm, volt, p_amb, y0, t_out, options=options)


_simulate_jit = jax.jit(_simulate, static_argnames=("consts", "options"))


# --- plant simulation (open loop) ---------------------------------------------------------------------

def _plant_solve(act_params, consts, bp, inputs, n_rpm, y0, t0, t1, saveat, options, max_steps):
    return diffrax.diffeqsolve(
        diffrax.ODETerm(plant_vector_field), diffrax.Tsit5(), t0=t0, t1=t1, dt0=jnp.minimum(1e-3, 0.5 * (t1 - t0)),
        y0=y0, args=(act_params, consts, bp, inputs, n_rpm), saveat=saveat,
        stepsize_controller=diffrax.PIDController(rtol=options.rtol, atol=options.atol,
                                                  dtmax=stable_dtmax(act_params, consts, options, False)),
        adjoint=diffrax.RecursiveCheckpointAdjoint(), max_steps=max_steps, throw=False,
    )


def plant_steady_state(act_params, consts, bp: BoostPlantParams, pwm_pct, supply_V, n_rpm, p_tank_kPa=32.5):
    """Steady ``[actuator (6), p_b]`` for constant PWM and supply voltage."""
    y = static_state(act_params, consts, pwm_pct, supply_V, 100e3, p_tank_kPa)
    return jnp.concatenate([y, boost_steady_kPa(bp, y[2], n_rpm)[None]])


def plant_step_response(act_params, consts, bp, pwm0, dpwm, n_rpm, *, t_step=0.5, duration_s=4.0,
                        fs_hz=200.0, options=SolverOptions()):
    """Open-loop boost response [kPa] to a PWM step ``pwm0 -> pwm0 + dpwm`` at ``t_step`` (12 V supply)."""
    t = jnp.arange(int(round(duration_s * fs_hz)) + 1) / fs_hz
    pwm = jnp.where(t < t_step, pwm0, pwm0 + dpwm)
    inputs = make_inputs(t, pwm, jnp.full_like(t, 12.0), jnp.full_like(t, 100e3))
    y0 = plant_steady_state(act_params, consts, bp, pwm0, 12.0, n_rpm)
    sol = _plant_solve(act_params, consts, bp, inputs, n_rpm, y0, t[0], t[-1], diffrax.SaveAt(ts=t), options,
                       100_000)
    return t, sol.ys[:, 6]


# --- gain schedule design -------------------------------------------------------------------------

def feedforward_pwm12(act_params, consts, bp, p_ref_kPa, n_rpm, p_tank_kPa=32.5):
    """Static feed-forward PWM at 12 V [%]: boost -> wastegate position (inverse boost statics) -> PWM
    (inverse actuator model)."""
    x = wastegate_for_boost_mm(bp, p_ref_kPa, n_rpm)
    return inverse_actuator_pwm12(act_params, consts, x, p_tank_kPa=p_tank_kPa)


class ScheduleDesign(NamedTuple):
    schedule: GainSchedule
    fopdt: np.ndarray  # (P, Q, 3): K_p [kPa/%], T [s], L [s]
    p_op: np.ndarray  # (P, Q) operating boost used at each grid point [kPa]
    pwm_op: np.ndarray  # (P, Q) operating PWM_12 [%]
    step_t: np.ndarray  # (T,)
    step_y: np.ndarray  # (P, Q, T) boost step responses [kPa]
    dpwm: float
    lam: np.ndarray  # (P, Q) closed-loop time constants used


def design_gain_schedule(act_params, consts: ActuatorConstants, bp: BoostPlantParams, *,
                         p_grid=(140.0, 170.0, 200.0, 230.0), n_grid=(1500.0, 1750.0, 2000.0),
                         lam_factor: float = 1.0, dpwm: float = -3.0, margin_kPa: float = 12.0,
                         ff_p_grid=None, ff_n_grid=None, t_step: float = 0.5,
                         duration_s: float = 4.0) -> ScheduleDesign:
    """Gain schedule over (desired boost, engine speed) from the design model (spec 5.6).

    At each grid point the operating boost is ``min(p, dp_max(N) + p_amb - margin)`` (unreachable
    points use the highest reachable boost), the operating PWM the static feed-forward, and a PWM step
    ``dpwm`` [%] of the design plant is fitted by the FOPDT model (4.13); lambda tuning (4.15) with
    ``lambda = lam_factor * T``. The feed-forward map is tabulated on a finer grid (default every
    10 kPa from 100 to 300 kPa and every 125 rpm over ``n_grid``).
    """
    pg = np.asarray(p_grid, float)
    ng = np.asarray(n_grid, float)
    P, Q = pg.size, ng.size
    p_op = np.empty((P, Q))
    for j, n in enumerate(ng):
        p_max = bp.p_ambient_kPa + float(boost_rise_kPa(bp, n)) - margin_kPa
        p_op[:, j] = np.minimum(pg, p_max)
    ff = jax.jit(jax.vmap(lambda p, n: feedforward_pwm12(act_params, consts, bp, p, n)))
    pwm_op = np.asarray(ff(jnp.asarray(p_op.ravel()), jnp.asarray(np.repeat(ng[None, :], P, 0).ravel()))).reshape(P, Q)

    step = jax.jit(jax.vmap(lambda u0, n: plant_step_response(act_params, consts, bp, u0, dpwm, n,
                                                              t_step=t_step, duration_s=duration_s)[1]))
    ys = np.asarray(step(jnp.asarray(pwm_op.ravel()), jnp.asarray(np.repeat(ng[None, :], P, 0).ravel())))
    t = np.asarray(jnp.arange(ys.shape[1]) / 200.0)
    ys = ys.reshape(P, Q, -1)
    fop = np.empty((P, Q, 3))
    K = np.empty((P, Q))
    Ti = np.empty((P, Q))
    Td = np.empty((P, Q))
    lam = np.empty((P, Q))
    for i in range(P):
        for j in range(Q):
            m, _ = fit_fopdt(t, ys[i, j], dpwm, t_step)
            fop[i, j] = m
            lam[i, j] = lam_factor * m.T
            g = lambda_tuning(m, lam[i, j])
            K[i, j], Ti[i, j], Td[i, j] = g
    if ff_p_grid is None:
        ff_p_grid = np.arange(100.0, 300.0 + 1e-9, 10.0)
    if ff_n_grid is None:
        ff_n_grid = np.arange(ng.min(), ng.max() + 1e-9, 125.0)
    fpg, fng = np.asarray(ff_p_grid, float), np.asarray(ff_n_grid, float)
    PP, NN = np.meshgrid(fpg, fng, indexing="ij")
    ff_table = np.asarray(ff(jnp.asarray(PP.ravel()), jnp.asarray(NN.ravel()))).reshape(PP.shape)
    sched = GainSchedule(jnp.asarray(pg), jnp.asarray(ng), jnp.asarray(K), jnp.asarray(Ti), jnp.asarray(Td),
                         jnp.asarray(fpg), jnp.asarray(fng), jnp.asarray(ff_table), jnp.asarray(fop[:, :, 1]),
                         jnp.asarray(fop[:, :, 2]))
    return ScheduleDesign(sched, fop, p_op, pwm_op, t, ys, dpwm, lam)


# --- closed loop ---------------------------------------------------------------------------------------

class LoopResult(NamedTuple):
    t: np.ndarray  # controller sample times [s]
    p_ref: np.ndarray  # [kPa]
    p_boost: np.ndarray  # true boost at the samples [kPa]
    p_meas: np.ndarray  # measured boost (with noise) [kPa]
    pwm12: np.ndarray  # controller output (PWM at 12 V) [%]
    pwm: np.ndarray  # applied (compensated) PWM [%]
    x: np.ndarray  # wastegate rod position [mm]
    p_act: np.ndarray  # chamber pressure [kPa]
    p_tank: np.ndarray  # [kPa]
    volt: np.ndarray  # supply voltage at the samples [V]
    n_rpm: np.ndarray
    r_model: np.ndarray  # reference seen by the PID (reference model output, or p_ref) [kPa]


def _loop(act_params, consts, bp, sched, p_ref, n_rpm, noise, t_v, volt_v, y0, pid0, compensate, settings,
          options, reference_model):
    h = settings.h
    ks = jnp.arange(p_ref.shape[0])

    def body(carry, inp):
        y, pid, rm = carry
        k, r, n, w = inp
        t0 = k * h
        u_volt = jnp.interp(t0, t_v, volt_v)
        y_meas = y[6] + w
        u, pwm, r_pid, pid, rm = controller_sample(sched, settings, pid, rm, r, n, y_meas, u_volt,
                                                   consts.voltage_ref_V, compensate, reference_model)
        inputs = HeldInputs(pwm, jnp.asarray(100e3), t_v, volt_v)
        sol = _plant_solve(act_params, consts, bp, inputs, n, y, t0, t0 + h, diffrax.SaveAt(t1=True), options,
                           4096)
        y_new = sol.ys[-1]
        return (y_new, pid, rm), jnp.concatenate([y, jnp.stack([y_meas, u, pwm, u_volt, r_pid])])

    rm0 = jnp.stack([p_ref[0], p_ref[0]])
    _, rec = jax.lax.scan(body, (y0, pid0, rm0), (ks, p_ref, n_rpm, noise))
    return rec


_loop_jit = jax.jit(_loop, static_argnames=("consts", "settings", "options", "reference_model"))


def simulate_boost_loop(plant_act_params, consts: ActuatorConstants, plant_boost: BoostPlantParams,
                        schedule: GainSchedule, p_ref, n_rpm, *, volt_t=None, volt=None, noise_kPa: float = 0.3,
                        seed: int = 0, compensate: bool = True, settings: PIDSettings = PIDSettings(),
                        reference_model: bool = True, p_tank0_kPa: float = 32.5,
                        options: SolverOptions = SolverOptions()) -> LoopResult:
    """Closed loop at 80 Hz over the samples of ``p_ref`` [kPa] and ``n_rpm`` (arrays, one per period).

    The supply voltage is the time series (``volt_t``, ``volt``) (default 13.9 V); the boost sensor
    adds white noise of std ``noise_kPa``. The loop starts in steady state at the feed-forward PWM of
    ``p_ref[0]`` (bumpless: the integrator holds the steady offset). With ``reference_model`` the PID
    compares the measurement with the reference filtered by the scheduled FOPDT dynamics
    (:func:`jturbo.actuator.control.reference_model_update`) while the feed-forward uses the raw
    reference.
    """
    p_ref = jnp.asarray(p_ref, float)
    n_rpm = jnp.broadcast_to(jnp.asarray(n_rpm, float), p_ref.shape)
    K = p_ref.shape[0]
    if volt_t is None:
        volt_t, volt = voltage_series(K * settings.h)
    noise = noise_kPa * np.random.default_rng(seed).standard_normal(K)
    _, u_ff0 = schedule_lookup(schedule, p_ref[0], n_rpm[0])
    u_volt0 = float(np.interp(0.0, volt_t, volt))
    pwm0 = float(voltage_compensate(u_ff0, u_volt0)) if compensate else float(u_ff0)
    y0 = plant_steady_state(plant_act_params, consts, plant_boost, pwm0, u_volt0, n_rpm[0], p_tank0_kPa)
    pid0 = pid_init(y0[6], 0.0)
    rec = np.asarray(_loop_jit(plant_act_params, consts, plant_boost, schedule, p_ref, n_rpm, jnp.asarray(noise),
                               jnp.asarray(volt_t, float), jnp.asarray(volt, float), y0, pid0,
                               jnp.asarray(bool(compensate)), settings, options, reference_model))
    t = np.arange(K) * settings.h
    return LoopResult(t=t, p_ref=np.asarray(p_ref), p_boost=rec[:, 6], p_meas=rec[:, 7], pwm12=rec[:, 8],
                      pwm=rec[:, 9], x=rec[:, 2], p_act=rec[:, 1], p_tank=rec[:, 0], volt=rec[:, 10],
                      n_rpm=np.asarray(n_rpm), r_model=rec[:, 11])


def step_reference(levels, hold_s, h=1.0 / CONTROL_RATE_HZ):
    """Piecewise-constant reference [kPa] (one value per controller period) and the step indices."""
    n = int(round(hold_s / h))
    ref = np.repeat(np.asarray(levels, float), n)
    return ref, [i * n for i in range(1, len(levels))]


class StepMetric(NamedTuple):
    t_step: float
    r0: float
    r1: float
    overshoot_kPa: float  # max excursion beyond the new reference, in the step direction
    undershoot_kPa: float  # max fall-back below the new reference after first reaching it (or the
    #                       remaining shortfall if it never gets there)
    settle_error_kPa: float  # mean |error| over the last 20 % of the hold


def step_metrics(res: LoopResult, step_idx) -> list[StepMetric]:
    """Overshoot/undershoot of each reference step (true boost pressure, no sensor noise).

    For a step ``r0 -> r1`` with direction ``s = sign(r1 - r0)`` and ``e = s (p - r1)`` over the hold:
    overshoot = ``max(0, max e)``; undershoot = ``max(0, max(-e))`` after the first time ``e >= 0``
    (the pressure falling back short of the new reference after reaching it), or ``-e`` at the end of
    the hold if it never reaches it.
    """
    out = []
    bounds = list(step_idx) + [res.p_ref.size]
    for a, b in zip(bounds[:-1], bounds[1:]):
        r0, r1 = float(res.p_ref[a - 1]), float(res.p_ref[a])
        s = np.sign(r1 - r0)
        e = s * (res.p_boost[a:b] - r1)
        over = max(0.0, float(e.max()))
        reached = np.flatnonzero(e >= 0)
        under = max(0.0, float((-e[reached[0]:]).max())) if reached.size else max(0.0, float(-e[-1]))
        tail = e[int(0.8 * (b - a)):]
        out.append(StepMetric(float(res.t[a]), r0, r1, over, under, float(np.mean(np.abs(tail)))))
    return out
