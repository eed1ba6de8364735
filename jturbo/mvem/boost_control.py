"""Closed boost loop on the MVEM: the thesis' controller on the VEP4 engine with the vacuum wastegate actuator.

Issue 23 "closed loop" / acceptance 4 (spec 05 §5.6-5.7, thesis §4.4-4.5). The plant is the coupled ODE

    dy_m/dt = f_mvem(y_m, u_mvem),   wastegate opening  x_wg = x_rod / stroke   (0 closed ... 1 open)
    dy_a/dt = f_act(y_a, PWM, U)     (:func:`jturbo.actuator.wastegate.vector_field`, rod x_rod [mm])

where ``y_m`` is the MVEM state of :mod:`jturbo.mvem.model` (the VEP4 wastegate-lag state is *replaced*
by the rod position: it is held equal to ``x_rod / stroke`` and its derivative is ``v_rod / stroke``, so
the VEP4 first-order lag ``tau_wg`` is not in the loop — the actuator's own dynamics are), ``u_mvem`` the
throttle angle [deg], engine speed [rpm] and lambda, and ``y_a`` the six actuator states (tank and
chamber pressure [kPa], rod position [mm] and velocity [mm/s], pump relay, Dahl state). The actuator's
ambient pressure is the MVEM's ambient boundary. Boost pressure = intercooler-volume pressure ``p_ic``
(upstream of the throttle) [kPa].

Controller (all from :mod:`jturbo.actuator.control`, unchanged): 80 Hz feed-forward (inverse static boost
map of the MVEM, then the inverse actuator model: PWM at 12 V) + gain-scheduled lambda-tuned PID (4.14)-
(4.15) with anti-windup by tracking + the voltage compensator (4.12) + the 2-DOF reference model. The PID
gains come from FOPDT models (4.13) identified on PWM step responses *of this plant* (:func:`design`);
the PWM is held between samples.

Integration: explicit Tsit5 (one diffrax solve per controller period inside ``lax.scan``) with the step
capped by the actuator's :func:`~jturbo.actuator.wastegate.stable_dtmax`; the MVEM's fastest mode (the
intake manifold at wide-open throttle, ~1.6e4 1/s) makes the steps ~0.2 ms, which the PI step controller
finds by itself. Failed integrations give NaN states (never a silent partial result).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jturbo.actuator.closed_loop import step_metrics, voltage_series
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
from jturbo.actuator.wastegate import ActuatorConstants, static_state, stable_dtmax
from jturbo.actuator.wastegate import SolverOptions as ActuatorSolverOptions
from jturbo.actuator.wastegate import vector_field as actuator_vector_field
from jturbo.mvem.model import Model, ModelError, P_SCALE, rhs, named_outputs
from jturbo.mvem.steady import compiled_steady_point

__all__ = ["LoopOptions", "CoupledPlant", "plant_steady_state", "step_response", "static_boost_map", "design",
           "simulate_loop", "MvemLoopResult", "step_metrics", "BoostDesign"]

ACT_STATES = 6


class LoopOptions(NamedTuple):
    """Integration settings of the coupled plant (Tsit5; scaled MVEM states, actuator states in kPa/mm)."""

    rtol: float = 1e-6
    atol: float = 1e-6
    max_steps_period: int = 4096  # per controller period (~65 steps needed at wide-open throttle)
    max_steps_step: int = 200_000  # per open-loop step response


class CoupledPlant(NamedTuple):
    """Static description of the coupled plant: the MVEM (its boost volume and wastegate lag by name) and
    the actuator installation constants."""

    model: Model
    consts: ActuatorConstants = ActuatorConstants()
    boost_volume: str = "intercooler"
    wastegate_lag: str = "wastegate"

    def check(self):
        self.model.volume_index(self.boost_volume)
        self.model.lag_index(self.wastegate_lag)
        for name in ("throttle_deg", "speed_rpm", "lambda"):
            self.model.input_index(name)
        return self

    @property
    def n_mvem(self) -> int:
        return self.model.n_states

    def lag_slot(self) -> int:
        m = self.model
        return 2 * m.n_volumes + len(m.shafts) + m.lag_index(self.wastegate_lag)

    def boost_kPa(self, y):
        return y[self.model.volume_index(self.boost_volume)] * P_SCALE * 1e-3

    def opening(self, y):
        """Wastegate opening (0 closed ... 1 fully open) from the rod position of the actuator states."""
        return jnp.clip(y[self.n_mvem + 2] / self.consts.stroke_mm, 0.0, 1.0)


class ActuatorInputs(eqx.Module):
    """Actuator inputs ``[PWM %, supply V, ambient Pa]``: PWM ``pwm0`` before ``t_step`` and ``pwm1``
    after (a held sample when equal), the supply voltage interpolated in the series (``ts``, ``volt``)."""

    pwm0: jax.Array
    pwm1: jax.Array
    t_step: jax.Array
    p_ambient_Pa: jax.Array
    ts: jax.Array
    volt: jax.Array

    def evaluate(self, t):
        pwm = jnp.where(t < self.t_step, self.pwm0, self.pwm1)
        return jnp.stack([pwm, jnp.interp(t, self.ts, self.volt), self.p_ambient_Pa])


def _mvem_inputs(plant: CoupledPlant, throttle_deg, speed_rpm, lam):
    """The MVEM input vector; the wastegate command input is unused (the lag state is the rod)."""
    vals = {"throttle_deg": throttle_deg, "speed_rpm": speed_rpm, "lambda": lam}
    return jnp.stack([jnp.asarray(vals.get(name, 0.0), float) for name in plant.model.inputs])


def coupled_rhs(plant: CoupledPlant, t, y, args):
    """d/dt of ``[y_mvem, y_act]`` (module docstring); ``args = (params, act_params, u_mvem, act_inputs)``."""
    params, act_params, u_m, act_in = args
    n = plant.n_mvem
    ya = y[n:]
    k = plant.lag_slot()
    ym = y[:n].at[k].set(ya[2] / plant.consts.stroke_mm)
    dym = rhs(plant.model, params, ym, u_m)
    dya = actuator_vector_field(t, ya, (act_params, plant.consts, act_in))
    dym = dym.at[k].set(dya[3] / plant.consts.stroke_mm)
    return jnp.concatenate([dym, dya])


def _solve(plant, args, y0, t0, t1, saveat, options: LoopOptions, max_steps, act_params):
    dtmax = stable_dtmax(act_params, plant.consts, ActuatorSolverOptions(), False)
    return diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, a: coupled_rhs(plant, t, y, a)), diffrax.Tsit5(), t0=t0, t1=t1,
        dt0=jnp.minimum(1e-4, 0.5 * (t1 - t0)), y0=y0, args=args, saveat=saveat,
        stepsize_controller=diffrax.PIDController(rtol=options.rtol, atol=options.atol, dtmax=dtmax),
        max_steps=max_steps, throw=False)


# --- steady state and open-loop step responses -------------------------------------------------------------

def plant_steady_state(plant: CoupledPlant, params, act_params, y_guess, pwm_pct, supply_V, throttle_deg,
                       speed_rpm, lam=1.0, p_tank_kPa=32.5):
    """Steady ``[y_mvem, y_act]`` for constant PWM and supply voltage (actuator statics, then the MVEM root
    solve of :mod:`jturbo.mvem.steady` at the resulting opening).

    ``y_guess``: a scaled MVEM state, or a list of ``(opening, state)`` start candidates (e.g. a static map,
    :attr:`BoostDesign.map_states`), tried nearest opening first. Raises :class:`ModelError` when no
    candidate converges."""
    p_amb = params["boundaries"]["ambient"]["p"]
    ya = static_state(act_params, plant.consts, pwm_pct, supply_V, p_amb, p_tank_kPa)
    x = float(np.clip(float(ya[2]) / plant.consts.stroke_mm, 0.0, 1.0))
    cands = y_guess if isinstance(y_guess, (list, tuple)) else [(x, y_guess)]
    err = None
    for _, yg in sorted(cands, key=lambda c: abs(c[0] - x)):
        try:
            ym = mvem_steady(plant, params, yg, x, throttle_deg, speed_rpm, lam)
            break
        except ModelError as e:
            err = e
    else:
        raise err
    ym = ym.at[plant.lag_slot()].set(ya[2] / plant.consts.stroke_mm)
    return jnp.concatenate([ym, ya])


def mvem_steady(plant: CoupledPlant, params, y_guess, opening, throttle_deg, speed_rpm, lam=1.0):
    """Scaled MVEM steady state at wastegate ``opening`` (root solve; :class:`ModelError` if it fails)."""
    vals = {"throttle_deg": throttle_deg, "speed_rpm": speed_rpm, "lambda": lam, "wastegate": opening}
    u = jnp.array([float(vals[name]) for name in plant.model.inputs])
    o = compiled_steady_point(plant.model)(params, u, y_guess)
    if not bool(o["converged"]):
        raise ModelError(f"MVEM steady state did not converge at wastegate {opening:.3f}, throttle "
                         f"{throttle_deg} deg, {speed_rpm} rpm")
    return o["y"]


@functools.lru_cache(maxsize=128)
def _compiled_step(plant: CoupledPlant, options: LoopOptions):
    def run(params, act_params, y0, u_m, act_in, t_out):
        sol = _solve(plant, (params, act_params, u_m, act_in), y0, t_out[0], t_out[-1], diffrax.SaveAt(ts=t_out),
                     options, options.max_steps_step, act_params)
        bad = sol.result != diffrax.RESULTS.successful
        return jnp.where(bad, jnp.nan, sol.ys)
    return jax.jit(run)


def step_response(plant: CoupledPlant, params, act_params, y0, pwm0, dpwm, throttle_deg, speed_rpm, lam=1.0, *,
                  t_step=0.5, duration_s=5.0, fs_hz=100.0, supply_V=12.0, options: LoopOptions = LoopOptions()):
    """Open-loop response to a PWM step ``pwm0 -> pwm0 + dpwm`` [%] at ``t_step`` from the steady state ``y0``
    (:func:`plant_steady_state` at ``pwm0``): ``(t, boost [kPa], states (T, n))``."""
    t = np.arange(int(round(duration_s * fs_hz)) + 1) / fs_hz
    p_amb = params["boundaries"]["ambient"]["p"]
    act_in = ActuatorInputs(jnp.asarray(pwm0, float), jnp.asarray(pwm0 + dpwm, float), jnp.asarray(t_step, float),
                            jnp.asarray(p_amb, float), jnp.asarray([0.0, t[-1] + 1.0]),
                            jnp.asarray([supply_V, supply_V], float))
    ys = np.asarray(_compiled_step(plant, options)(params, act_params, jnp.asarray(y0), _mvem_inputs(
        plant, throttle_deg, speed_rpm, lam), act_in, jnp.asarray(t)))
    boost = ys[:, plant.model.volume_index(plant.boost_volume)] * P_SCALE * 1e-3
    return t, boost, ys


# --- design: static map, FOPDT, lambda tuning, schedule ------------------------------------------------------

def static_boost_map(plant: CoupledPlant, params, y_guess, openings, throttle_deg, speed_rpm, lam=1.0):
    """Steady boost [kPa] over wastegate ``openings`` (root solves, continuation from the previous point);
    ``(openings, boost, states)`` of the points that converged (at least 2, else :class:`ModelError`)."""
    keep_x, keep_p, keep_y = [], [], []
    y = y_guess
    for x in openings:
        try:
            y = mvem_steady(plant, params, y, float(x), throttle_deg, speed_rpm, lam)
        except ModelError:
            continue
        keep_x.append(float(x))
        keep_p.append(float(plant.boost_kPa(y)))
        keep_y.append(y)
    if len(keep_x) < 2:
        raise ModelError(f"static boost map at {speed_rpm} rpm: fewer than 2 steady states converged")
    return np.array(keep_x), np.array(keep_p), keep_y


class BoostDesign(NamedTuple):
    schedule: GainSchedule
    fopdt: np.ndarray  # (P, Q, 3): K [kPa/%], T [s], L [s] identified from the MVEM + actuator step responses
    p_op: np.ndarray  # (P, Q) operating boost [kPa]
    pwm_op: np.ndarray  # (P, Q) operating PWM at 12 V [%]
    step_t: np.ndarray
    step_y: np.ndarray  # (P, Q, T) boost step responses [kPa]
    dpwm: float
    static_maps: dict  # speed -> (openings, boost kPa)
    y_rest: dict  # speed -> the static map's (opening, scaled MVEM steady state) list (start candidates)


def design(plant: CoupledPlant, params, act_params, y_guess, *, p_grid=(130.0, 150.0), n_grid=(3500.0, 4500.0),
           throttle_deg=90.0, lam=1.0, dpwm=-3.0, lam_factor=1.0, openings=np.linspace(0.0, 0.6, 13),
           ff_p_grid=None, p_tank_kPa=32.5, duration_s=12.0, t_step=0.5,
           options: LoopOptions = LoopOptions()) -> BoostDesign:
    """Gain schedule over (desired boost, engine speed) from the plant itself (spec 5.6 on the MVEM).

    Per speed: the static boost map over the wastegate openings (root solves) gives the feed-forward
    (boost -> opening by interpolation, the map being monotone decreasing -> rod position -> PWM at 12 V
    by :func:`~jturbo.actuator.control.inverse_actuator_pwm12`). Per grid point: a PWM step ``dpwm`` [%]
    of the coupled plant from its steady state at the feed-forward PWM, a FOPDT fit (4.13) and lambda
    tuning (4.15) with ``lambda = lam_factor * T``. Unreachable references use the nearest reachable boost.
    """
    plant.check()
    pg, ng = np.asarray(p_grid, float), np.asarray(n_grid, float)
    if ff_p_grid is None:
        ff_p_grid = np.arange(100.0, 260.0 + 1e-9, 5.0)
    fpg = np.asarray(ff_p_grid, float)
    stroke = plant.consts.stroke_mm
    p_amb = params["boundaries"]["ambient"]["p"]
    pwm_of_x = jax.jit(jax.vmap(lambda x: inverse_actuator_pwm12(act_params, plant.consts, x, p_amb_Pa=p_amb,
                                                                  p_tank_kPa=p_tank_kPa)))
    maps, rest, ff = {}, {}, np.empty((fpg.size, ng.size))
    for j, n in enumerate(ng):
        xs, ps, ys = static_boost_map(plant, params, y_guess, openings, throttle_deg, n, lam)
        order = np.argsort(ps)
        x_ff = np.interp(fpg, ps[order], xs[order])  # clamped at the reachable range
        ff[:, j] = np.asarray(pwm_of_x(jnp.asarray(x_ff * stroke)))
        maps[float(n)] = (xs, ps)
        rest[float(n)] = list(zip(xs.tolist(), ys))
    P, Q = pg.size, ng.size
    p_op, pwm_op = np.empty((P, Q)), np.empty((P, Q))
    fop, K, Ti, Td = np.empty((P, Q, 3)), np.empty((P, Q)), np.empty((P, Q)), np.empty((P, Q))
    step_y = []
    for i, p in enumerate(pg):
        row = []
        for j, n in enumerate(ng):
            xs, ps = maps[float(n)]
            p_op[i, j] = np.clip(p, ps.min() + 2.0, ps.max() - 2.0)
            pwm_op[i, j] = float(np.interp(p_op[i, j], fpg, ff[:, j]))
            y0 = plant_steady_state(plant, params, act_params, rest[float(n)], pwm_op[i, j], 12.0, throttle_deg, n,
                                    lam, p_tank_kPa)
            t, yb, _ = step_response(plant, params, act_params, y0, pwm_op[i, j], dpwm, throttle_deg, n, lam,
                                     t_step=t_step, duration_s=duration_s, options=options)
            if not np.all(np.isfinite(yb)):
                raise ModelError(f"PWM step response at {p_op[i, j]:.1f} kPa, {n} rpm failed to integrate")
            m, _ = fit_fopdt(t, yb, dpwm, t_step)
            fop[i, j] = m
            K[i, j], Ti[i, j], Td[i, j] = lambda_tuning(m, lam_factor * m.T)
            row.append(yb)
        step_y.append(row)
    sched = GainSchedule(jnp.asarray(pg), jnp.asarray(ng), jnp.asarray(K), jnp.asarray(Ti), jnp.asarray(Td),
                         jnp.asarray(fpg), jnp.asarray(ng), jnp.asarray(ff), jnp.asarray(fop[:, :, 1]),
                         jnp.asarray(fop[:, :, 2]))
    return BoostDesign(sched, fop, p_op, pwm_op, t, np.asarray(step_y), dpwm, maps, rest)


# --- closed loop -----------------------------------------------------------------------------------------------

class MvemLoopResult(NamedTuple):
    t: np.ndarray  # controller sample times [s]
    p_ref: np.ndarray  # [kPa]
    p_boost: np.ndarray  # true boost p_ic at the samples [kPa]
    p_meas: np.ndarray  # measured boost (with noise) [kPa]
    pwm12: np.ndarray  # controller output (PWM at 12 V) [%]
    pwm: np.ndarray  # applied (compensated) PWM [%]
    wastegate: np.ndarray  # opening x_rod / stroke, 0 closed ... 1 open [-]
    x_mm: np.ndarray  # rod position [mm]
    volt: np.ndarray  # supply voltage at the samples [V]
    n_rpm: np.ndarray
    r_model: np.ndarray  # reference seen by the PID [kPa]
    omega_tc: np.ndarray  # turbo speed [rad/s]
    torque_Nm: np.ndarray  # engine torque [N m]
    p_im: np.ndarray  # intake-manifold pressure [kPa]
    states: np.ndarray  # (K, n) coupled states at the samples


@functools.lru_cache(maxsize=128)
def _compiled_loop(plant: CoupledPlant, settings: PIDSettings, options: LoopOptions, reference_model: bool):
    h = settings.h
    tq = [i for i, (name, _) in enumerate(plant.model.outputs) if name == "torque_Nm"]

    def loop(params, act_params, sched, p_ref, n_rpm, throttle_deg, lam, noise, t_v, volt_v, y0, pid0, compensate):
        ks = jnp.arange(p_ref.shape[0])
        p_amb = jnp.asarray(params["boundaries"]["ambient"]["p"], float)

        def body(carry, inp):
            y, pid, rm = carry
            k, r, n, w = inp
            t0 = k * h
            u_volt = jnp.interp(t0, t_v, volt_v)
            y_meas = plant.boost_kPa(y) + w
            u, pwm, r_pid, pid, rm = controller_sample(sched, settings, pid, rm, r, n, y_meas, u_volt,
                                                       plant.consts.voltage_ref_V, compensate, reference_model)
            act_in = ActuatorInputs(pwm, pwm, t0, p_amb, t_v, volt_v)
            u_m = _mvem_inputs(plant, throttle_deg, n, lam)
            sol = _solve(plant, (params, act_params, u_m, act_in), y, t0, t0 + h, diffrax.SaveAt(t1=True), options,
                         options.max_steps_period, act_params)
            ok = sol.result == diffrax.RESULTS.successful
            y_new = jnp.where(ok, sol.ys[-1], jnp.nan)
            ym = y[:plant.n_mvem].at[plant.lag_slot()].set(plant.opening(y))
            torque = named_outputs(plant.model, params, ym, u_m)["torque_Nm"] if tq else jnp.nan
            rec = jnp.concatenate([y, jnp.stack([y_meas, u, pwm, u_volt, r_pid, torque])])
            return (y_new, pid, rm), rec

        rm0 = jnp.stack([p_ref[0], p_ref[0]])
        _, rec = jax.lax.scan(body, (y0, pid0, rm0), (ks, p_ref, n_rpm, noise))
        return rec

    return jax.jit(loop)


def simulate_loop(plant: CoupledPlant, params, act_params, bd: BoostDesign, p_ref, n_rpm, *, throttle_deg=90.0,
                  lam=1.0, volt_t=None, volt=None, noise_kPa=0.3, seed=0, compensate=True,
                  settings: PIDSettings = PIDSettings(), reference_model=True, p_tank0_kPa=32.5,
                  options: LoopOptions = LoopOptions()) -> MvemLoopResult:
    """Closed loop at 80 Hz over the samples of ``p_ref`` [kPa] and ``n_rpm`` (one per period).

    The loop starts in steady state at the feed-forward PWM of ``p_ref[0]`` (bumpless: the integrator
    holds the feed-forward offset); the supply voltage is the series (``volt_t``, ``volt``) (default
    13.9 V); the boost sensor adds white noise of std ``noise_kPa``.
    """
    plant.check()
    p_ref = jnp.asarray(p_ref, float)
    n_rpm = jnp.broadcast_to(jnp.asarray(n_rpm, float), p_ref.shape)
    K = p_ref.shape[0]
    if volt_t is None:
        volt_t, volt = voltage_series(K * settings.h + 0.1)
    noise = noise_kPa * np.random.default_rng(seed).standard_normal(K)
    sched = bd.schedule
    _, u_ff0 = schedule_lookup(sched, p_ref[0], n_rpm[0])
    u_volt0 = float(np.interp(0.0, volt_t, volt))
    pwm0 = float(voltage_compensate(u_ff0, u_volt0)) if compensate else float(u_ff0)
    n0 = float(n_rpm[0])
    guess = bd.y_rest[min(bd.y_rest, key=lambda s: abs(s - n0))]
    y0 = plant_steady_state(plant, params, act_params, guess, pwm0, u_volt0, throttle_deg, n0, lam, p_tank0_kPa)
    pid0 = pid_init(plant.boost_kPa(y0), 0.0)  # the feed-forward carries the operating PWM
    loop = _compiled_loop(plant, settings, options, bool(reference_model))
    rec = np.asarray(loop(params, act_params, sched, p_ref, n_rpm, jnp.asarray(float(throttle_deg)),
                          jnp.asarray(float(lam)), jnp.asarray(noise), jnp.asarray(volt_t, float),
                          jnp.asarray(volt, float), y0, pid0, jnp.asarray(bool(compensate))))
    n = plant.n_mvem + ACT_STATES
    ys = rec[:, :n]
    m = plant.model
    return MvemLoopResult(
        t=np.arange(K) * settings.h, p_ref=np.asarray(p_ref), p_boost=ys[:, m.volume_index(plant.boost_volume)] * 1e2,
        p_meas=rec[:, n], pwm12=rec[:, n + 1], pwm=rec[:, n + 2],
        wastegate=np.clip(ys[:, plant.n_mvem + 2] / plant.consts.stroke_mm, 0.0, 1.0), x_mm=ys[:, plant.n_mvem + 2],
        volt=rec[:, n + 3], n_rpm=np.asarray(n_rpm), r_model=rec[:, n + 4],
        omega_tc=ys[:, 2 * m.n_volumes] * 1e4 if m.shafts else np.full(K, np.nan), torque_Nm=rec[:, n + 5],
        p_im=ys[:, m.volume_index("intake_manifold")] * 1e2 if "intake_manifold" in [v.name for v in m.volumes]
        else np.full(K, np.nan), states=ys)


__all__ += ["CONTROL_RATE_HZ", "coupled_rhs", "mvem_steady", "ActuatorInputs"]
