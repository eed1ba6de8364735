"""Wastegate position and boost-pressure control (thesis 4.4-4.5, spec 5.5-5.6): pure functions.

- Supply-voltage compensator, spec (4.12): ``PWM_comp = (12 / U) * PWM_12`` (the plunger follows
  ``U/12 * PWM``), with :func:`inverse_actuator_pwm12` giving ``PWM_12`` for a desired wastegate
  position from the (identified) static actuator model.
- First-order-plus-dead-time model, spec (4.13), ``G(s) = K_p / (1 + T s) exp(-L s)``, identified from
  control-signal steps (:func:`fit_fopdt`, two-point start :func:`fopdt_two_point`).
- PID, spec (4.14) (series form ``K (1 + 1/(s T_i)) (1 + s T_d)``; :func:`series_to_ideal`), tuned by
  the lambda rules (4.15) for the non-interacting form ``u = K (e + 1/T_i int e - T_d dy_f/dt)``:
  ``K = (1/K_p) (L/2 + T) / (L/2 + lambda)``, ``T_i = T + L/2``, ``T_d = T L / (L + 2 T)``.
- Discrete-time controller at 80 Hz (:func:`pid_update`): derivative on the filtered process variable
  (not on the error), tracking anti-windup with ``T_t = sqrt(T_i T_d)``, output saturation, static
  feed-forward added before the saturation.
- Gain scheduling over a grid of (desired boost, engine speed) with bilinear interpolation
  (:func:`schedule_lookup`); the schedule is designed by :func:`jturbo.actuator.closed_loop.design_gain_schedule`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.actuator.wastegate import (
    ActuatorConstants,
    spring_force_N,
    static_chamber_pressure_kPa,
    stop_force_N,
)

CONTROL_RATE_HZ = 80.0


# --- compensator (4.12) and inverse actuator model -----------------------------------------------------

def voltage_compensate(pwm12_pct, supply_V, voltage_ref_V: float = 12.0):
    """Compensated duty ``PWM_comp = (12/U) PWM_12`` [%], spec (4.12), limited to 0..100 %."""
    return jnp.clip(voltage_ref_V / supply_V * pwm12_pct, 0.0, 100.0)


def chamber_pressure_for_position_kPa(params, consts: ActuatorConstants, x_mm, p_amb_Pa):
    """Static chamber pressure [kPa] that holds the rod at ``x_mm`` (force balance (4.6)-(4.7))."""
    force = spring_force_N(params, x_mm, consts) - stop_force_N(x_mm, consts)
    return (p_amb_Pa - force / consts.membrane_area_m2) * 1e-3


def inverse_actuator_pwm12(params, consts: ActuatorConstants, x_mm, *, p_amb_Pa=100e3, p_tank_kPa=32.5,
                           n_iter: int = 50):
    """PWM at 12 V [%] whose steady state puts the rod at ``x_mm`` (bisection on the static model).

    The steady chamber pressure decreases monotonically with the duty (p_PWM of (4.10) decreasing),
    so the duty is found by bisection on ``static_chamber_pressure(u) - p_target`` over u in [0, 1].
    Positions the actuator cannot reach return the nearest end of the duty range.
    """
    target = chamber_pressure_for_position_kPa(params, consts, x_mm, p_amb_Pa)

    def g(u):
        return static_chamber_pressure_kPa(params, consts, u, p_tank_kPa, p_amb_Pa) - target

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        pos = g(mid) > 0
        return jnp.where(pos, mid, lo), jnp.where(pos, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_iter, body, (jnp.asarray(0.0), jnp.asarray(1.0)))
    return 50.0 * (lo + hi)


# --- FOPDT (4.13) ----------------------------------------------------------------------------------

class FOPDT(NamedTuple):
    K: float  # static gain [output unit / input unit]
    T: float  # time constant [s]
    L: float  # dead time [s]


def fopdt_step_response(t, K, T, L, du, y0=0.0, t_step=0.0):
    """Response of (4.13) to a step ``du`` at ``t_step``: ``y0 + K du (1 - exp(-(t - t_step - L)/T))``."""
    tau = jnp.maximum(t - t_step - L, 0.0)
    return y0 + K * du * (1.0 - jnp.exp(-tau / T))


def fopdt_two_point(t, y, du, t_step=0.0) -> FOPDT:
    """Two-point (28.3 % / 63.2 %) FOPDT estimate from a step response (host-side numpy).

    ``y`` starts at its pre-step value and settles by the end of the record.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    y0 = float(np.mean(y[t <= t_step])) if np.any(t <= t_step) else float(y[0])
    n_end = max(3, y.size // 20)
    y_inf = float(np.mean(y[-n_end:]))
    dy = y_inf - y0
    if dy == 0 or du == 0:
        raise ValueError("step response has no change: cannot identify a FOPDT model")
    frac = (y - y0) / dy
    after = t > t_step

    def crossing(level):
        idx = np.flatnonzero(after & (frac >= level))
        if idx.size == 0:
            raise ValueError(f"step response never reaches {level:.1%} of its final change")
        i = idx[0]
        if i == 0:
            return float(t[0])
        f0, f1 = frac[i - 1], frac[i]
        return float(t[i - 1] + (level - f0) / (f1 - f0) * (t[i] - t[i - 1]))

    t28, t63 = crossing(0.283), crossing(0.632)
    T = max(1.5 * (t63 - t28), 1e-3)
    L = max(t63 - t_step - T, 0.0)
    return FOPDT(K=dy / du, T=T, L=L)


def _fopdt_residual(p, data):
    t, y, du, t_step = data
    return fopdt_step_response(t, p["K"], p["T"], p["L"], du, p["y0"], t_step) - y


def fit_fopdt(t, y, du, t_step=0.0):
    """Least-squares FOPDT (4.13) to a step response, started from :func:`fopdt_two_point`.

    Returns ``(FOPDT, FitResult)``; T and L constrained positive (``jturbo.fitting`` transforms).
    """
    from jturbo.fitting import Identity, Positive, SolverOptions, least_squares

    start = fopdt_two_point(t, y, du, t_step)
    t = jnp.asarray(t, float)
    y = jnp.asarray(y, float)
    y0 = float(jnp.mean(y[: max(1, int(np.sum(np.asarray(t) <= t_step)))]))
    p0 = {"K": start.K, "T": start.T, "L": max(start.L, 1e-3), "y0": y0}
    tr = {"K": Identity(), "T": Positive(), "L": Positive(), "y0": Identity()}
    res = least_squares(_fopdt_residual, p0, (t, y, jnp.asarray(du, float), jnp.asarray(t_step, float)),
                        transform=tr, options=SolverOptions(max_steps=100))
    p = res.params
    return FOPDT(float(p["K"]), float(p["T"]), float(p["L"])), res


# --- PID (4.14)-(4.15) ------------------------------------------------------------------------------

class PIDGains(NamedTuple):
    """Non-interacting (ideal) PID ``u = K (e + 1/T_i int e dt - T_d dy_f/dt)``."""

    K: float
    Ti: float
    Td: float


def lambda_tuning(model: FOPDT, lam: float) -> PIDGains:
    """Lambda tuning rules, spec (4.15): K = (1/K_p)(L/2+T)/(L/2+lambda), T_i = T + L/2, T_d = TL/(L+2T)."""
    K = (1.0 / model.K) * (model.L / 2.0 + model.T) / (model.L / 2.0 + lam)
    Ti = model.T + model.L / 2.0
    Td = model.T * model.L / (model.L + 2.0 * model.T)
    return PIDGains(K, Ti, Td)


def series_to_ideal(K, Ti, Td) -> PIDGains:
    """Series PID (4.14) ``K (1 + 1/(s T_i)) (1 + s T_d)`` as the equivalent ideal form."""
    f = 1.0 + Td / Ti
    return PIDGains(K * f, Ti * f, Td / f)


def ideal_to_series(K, Ti, Td) -> PIDGains:
    """Inverse of :func:`series_to_ideal` (exists when T_i >= 4 T_d)."""
    disc = 1.0 - 4.0 * Td / Ti
    if disc < 0:
        raise ValueError(f"no series form: T_i = {Ti} < 4 T_d = {4 * Td}")
    f = 0.5 * (1.0 + np.sqrt(disc))
    return PIDGains(K * f, Ti * f, Td / f)


class PIDSettings(NamedTuple):
    h: float = 1.0 / CONTROL_RATE_HZ  # sample time [s]
    derivative_filter_N: float = 8.0  # T_f = T_d / N for the process-variable filter
    u_min: float = 0.0  # output limits [% PWM at 12 V]
    u_max: float = 100.0
    setpoint_weight: float = 1.0  # b in the proportional term K (b r - y); 1 = error feedback


class PIDState(NamedTuple):
    integral: jax.Array
    y_filt: jax.Array


def pid_init(y0, u0=0.0) -> PIDState:
    """State for bumpless start at output ``u0`` (integral holds it) with the filter at ``y0``."""
    return PIDState(jnp.asarray(u0, float), jnp.asarray(y0, float))


def pid_update(state: PIDState, gains: PIDGains, r, y, u_ff, settings: PIDSettings = PIDSettings()):
    """One 80 Hz step; returns ``(u, v, new_state)`` with ``u`` the saturated output.

    ``v = u_ff + K (b r - y) + I - K T_d (y_f[k] - y_f[k-1]) / h`` (derivative on the filtered process
    variable ``y_f``, first-order filter ``T_f = T_d / N``, backward Euler; ``b`` the set-point weight,
    1 by default), ``u = sat(v)``, and the
    integral ``I += K h / T_i (r - y) + h / T_t (u - v)`` with the tracking time ``T_t = sqrt(T_i T_d)``.
    """
    h = settings.h
    K, Ti, Td = gains
    Tf = Td / settings.derivative_filter_N
    y_f = state.y_filt + h / (Tf + h) * (y - state.y_filt)
    D = -K * Td * (y_f - state.y_filt) / h
    e = r - y
    v = u_ff + K * (settings.setpoint_weight * r - y) + state.integral + D
    u = jnp.clip(v, settings.u_min, settings.u_max)
    Tt = jnp.sqrt(Ti * Td)
    integral = state.integral + K * h / Ti * e + h / Tt * (u - v)
    return u, v, PIDState(integral, y_f)


# --- gain schedule ------------------------------------------------------------------------------

class GainSchedule(NamedTuple):
    """Grid over desired boost ``p_grid`` [kPa] x engine speed ``n_grid`` [rpm] (arrays (P,), (Q,))."""

    p_grid: jax.Array
    n_grid: jax.Array
    K: jax.Array  # (P, Q)
    Ti: jax.Array
    Td: jax.Array
    ff_p_grid: jax.Array  # feed-forward map axes (finer)
    ff_n_grid: jax.Array
    ff_pwm12: jax.Array  # (P', Q') static feed-forward PWM at 12 V [%]
    T: jax.Array  # (P, Q) FOPDT time constants [s] (reference model of the 2-DOF structure)
    L: jax.Array  # (P, Q) FOPDT dead times [s]


def bilinear(xg, yg, table, x, y):
    """Bilinear interpolation of ``table[i, j]`` on the grid ``xg[i], yg[j]`` (clamped at the edges)."""
    col = jax.vmap(lambda row: jnp.interp(y, yg, row))(table)
    return jnp.interp(x, xg, col)


def schedule_lookup(s: GainSchedule, p_ref, n_rpm):
    """``(PIDGains, u_ff)`` at the operating point (bilinear in (desired boost, engine speed))."""
    K = bilinear(s.p_grid, s.n_grid, s.K, p_ref, n_rpm)
    Ti = bilinear(s.p_grid, s.n_grid, s.Ti, p_ref, n_rpm)
    Td = bilinear(s.p_grid, s.n_grid, s.Td, p_ref, n_rpm)
    u_ff = bilinear(s.ff_p_grid, s.ff_n_grid, s.ff_pwm12, p_ref, n_rpm)
    return PIDGains(K, Ti, Td), u_ff


def reference_model_update(rm, r, T, L, h=1.0 / CONTROL_RATE_HZ):
    """Reference model ``r_m = r / ((1 + T s)(1 + L s))`` (the FOPDT (4.13) with its dead time replaced
    by a lag), one backward-Euler step of its two states ``rm = (r1, r_m)``.

    With the static feed-forward doing the tracking, the plant answers a reference step roughly like
    the FOPDT model; comparing the measurement with ``r_m`` rather than with the raw step keeps the
    PID (a regulator of model errors and disturbances) from integrating the expected transient, the
    usual two-degree-of-freedom arrangement of feed-forward and feedback.
    """
    r1, r2 = rm
    r1 = r1 + h / (T + h) * (r - r1)
    r2 = r2 + h / (L + h) * (r1 - r2)
    return jnp.stack([r1, r2])


def controller_sample(s: GainSchedule, settings: PIDSettings, pid: PIDState, rm, r, n_rpm, y_meas, supply_V,
                      voltage_ref_V: float, compensate, reference_model: bool):
    """One 80 Hz sample of the boost controller (thesis 4.5): gain-scheduled PID with static feed-forward
    (:func:`schedule_lookup`), the reference model (:func:`reference_model_update`, when
    ``reference_model``) between the set point ``r`` [kPa] and the PID, and the supply-voltage compensator
    (4.12) when ``compensate`` (a traced flag: one compiled loop serves both cases; the PID output is then
    limited to ``100 U / U_ref`` so the compensated PWM never saturates unseen).

    Returns ``(u, pwm, r_pid, pid, rm)``: the PID output (PWM at 12 V) [%], the applied PWM [%], the
    reference the PID saw [kPa] and the new PID and reference-model states.
    """
    gains, u_ff = schedule_lookup(s, r, n_rpm)
    if reference_model:
        T = bilinear(s.p_grid, s.n_grid, s.T, r, n_rpm)
        L = bilinear(s.p_grid, s.n_grid, s.L, r, n_rpm)
        rm = reference_model_update(rm, r, T, L, settings.h)
        r_pid = rm[1]
    else:
        r_pid = r
    u_max = jnp.where(compensate, jnp.minimum(100.0, 100.0 * supply_V / voltage_ref_V), 100.0)
    u, _, pid = pid_update(pid, gains, r_pid, y_meas, u_ff, settings._replace(u_max=u_max))
    pwm = jnp.where(compensate, voltage_compensate(u, supply_V, voltage_ref_V), jnp.clip(u, 0.0, 100.0))
    return u, pwm, r_pid, pid, rm
