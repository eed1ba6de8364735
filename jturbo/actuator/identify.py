"""Identification of the wastegate actuator from measured time series (thesis 4.3.1, spec 5.4).

All model parameters (valve polynomials (4.9)/(4.10), regulation band, leak areas, pump flow, spring
curve, damping and optionally Dahl friction (4.8)) are fitted *jointly* to one or several experiments
by Levenberg-Marquardt on the simulation error, with Jacobians by forward-mode differentiation through
the diffrax solution (``jturbo.fitting.least_squares``, ``jacfwd``). Per experiment the initial tank
pressure is fitted too (a nuisance parameter); the initial chamber pressure and rod position are the
means of the first samples; the pump's initial switch state is read from the first tank-pressure slope.

Residuals are ``(y_model - y_measured) / sigma_channel`` on the measured channels ``p_tank_Pa``,
``p_actuator_Pa``, ``position_mm`` (any subset), sampled every ``output_step_s`` (the inputs are used
at their full rate). ``sigma`` is each channel's noise level estimated from the data
(:func:`noise_std`), so the weighted cost is a log-likelihood and ``s^2 (J^T J)^-1`` the covariance.

Experiments of different lengths are padded to a common length (inputs held, residuals masked) and
simulated with ``vmap``, so one compiled solver serves any set of experiments of a given padded size.

:func:`hysteresis_test` decides from data whether Dahl friction is needed: it fits the model without and
with Dahl friction (nested: F_c -> 0 removes it) and compares them by an F-test on the weighted residual
sums of squares and by Akaike's information criterion.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.actuator.reference import REFERENCE_CONSTANTS
from jturbo.actuator.wastegate import (
    BASE_PARAMS,
    DAHL_PARAMS,
    PARAM_UNITS,
    ActuatorConstants,
    SolverOptions,
    effective_duty,
    simulate,
    static_chamber_pressure_kPa,
    static_position_mm,
)
from jturbo.errors import FitError, TimeSeriesValidationError
from jturbo.timeseries import ACTUATOR_INPUTS, ACTUATOR_OUTPUTS, TimeSeries

#: channel -> (state index, factor from model state units to channel units)
_CHANNEL_STATE = {"p_tank_Pa": (0, 1e3), "p_actuator_Pa": (1, 1e3), "position_mm": (2, 1.0)}

#: generic starting values for the dynamic parameters (typical of vacuum wastegate actuators; the
#: static ones come from :func:`initial_params`' steady-state pre-fit when the data allow it)
GENERIC_START: dict[str, float] = {
    "cda_0": 0.5, "cda_1": 1.0, "cda_2": -0.3,
    "ppwm_0": 100.0, "ppwm_1": -20.0, "ppwm_2": -30.0, "ppwm_3": 10.0,
    "dp_reg": 3.0,
    "leak_amb_act": 0.05, "leak_act_tank": 0.05, "leak_amb_tank": 0.05,
    "pump_flow": 0.1,
    "spring_f0": 20.0, "spring_k1": 8.0, "spring_k2": 0.0,
    "damping": 80.0,
    "dahl_fc": 2.0, "dahl_xs": 0.1, "dahl_alpha": 1.0,
}

_POSITIVE = {"dp_reg", "leak_amb_act", "leak_act_tank", "leak_amb_tank", "pump_flow", "damping",
             "dahl_fc", "dahl_xs"}


def param_names(dahl: bool) -> tuple[str, ...]:
    return BASE_PARAMS + (DAHL_PARAMS if dahl else ())


# --- data preparation --------------------------------------------------------------------------------

def noise_std(y) -> float:
    """Robust white-noise std of a sampled signal (:func:`jturbo.actuator.adequacy.noise_level`)."""
    from jturbo.actuator.adequacy import noise_level

    return noise_level(y)


class Dataset(NamedTuple):
    """Stacked, padded experiments (a pytree of arrays; E experiments)."""

    t_in: jax.Array  # (E, N) input sample times [s]
    pwm: jax.Array  # (E, N) [%]
    volt: jax.Array  # (E, N) [V]
    p_amb: jax.Array  # (E, N) [Pa]
    t_out: jax.Array  # (E, M) residual times [s]
    y_meas: jax.Array  # (E, M, 3) p_tank [kPa], p_act [kPa], x [mm]
    mask: jax.Array  # (E, M, 3) 1 where measured and not padding
    sigma: jax.Array  # (E, 3) noise std in the same units
    p_act0: jax.Array  # (E,) initial chamber pressure [kPa] (nan: use the static value)
    x0: jax.Array  # (E,) initial position [mm] (nan: static)
    pump0: jax.Array  # (E,) initial pump state (0/1)


@dataclasses.dataclass(frozen=True)
class DatasetInfo:
    names: tuple[str, ...]  # experiment labels
    channels: tuple[tuple[str, ...], ...]  # measured channels per experiment
    n_samples: tuple[int, ...]  # residual samples per experiment (before padding)


_STATE_KEYS = ("p_tank_Pa", "p_actuator_Pa", "position_mm")
_SCALE = (1e-3, 1e-3, 1.0)  # channel units -> state units


def prepare_dataset(series, *, output_step_s: float = 0.005, consts: ActuatorConstants = REFERENCE_CONSTANTS,
                    sigma_floor=(1e-3, 1e-3, 1e-4)):
    """``(Dataset, DatasetInfo)`` from a list of :class:`TimeSeries` (validated here).

    Series may differ in length, sampling and measured channels: shorter ones are padded (inputs held,
    residuals masked); ``sigma_floor`` (kPa, kPa, mm) bounds the estimated noise levels from below.
    """
    series = list(series)
    if not series:
        raise ValueError("no experiments given")
    rows = []
    for k, ts in enumerate(series):
        path = ts.meta.get("path")
        ts.validate(required=ACTUATOR_INPUTS, path=path)
        measured = tuple(c for c in ACTUATOR_OUTPUTS if c in ts)
        if not measured:
            raise TimeSeriesValidationError(
                "no measured output channel", path=path,
                expected="at least one of " + ", ".join(ACTUATOR_OUTPUTS))
        t = np.asarray(ts.time_s, float)
        dt_in = float(np.median(np.diff(t)))
        step = max(1, int(round(output_step_s / dt_in)))
        idx = np.arange(0, t.size, step)
        p_amb = np.asarray(ts["p_ambient_Pa"], float) if "p_ambient_Pa" in ts else np.full(t.size,
                                                                                           consts.p_ambient_default_Pa)
        y = np.full((idx.size, 3), np.nan)
        m = np.zeros((idx.size, 3))
        sig = np.ones(3)
        for j, c in enumerate(_STATE_KEYS):
            if c in measured:
                full = np.asarray(ts[c], float) * _SCALE[j]
                y[:, j] = full[idx]
                m[:, j] = 1.0
                sig[j] = max(noise_std(full), sigma_floor[j])
        n0 = max(1, min(20, int(round(0.02 / dt_in))))
        p_act0 = float(np.mean(np.asarray(ts["p_actuator_Pa"])[:n0])) * 1e-3 if "p_actuator_Pa" in ts else np.nan
        x0 = float(np.mean(np.asarray(ts["position_mm"])[:n0])) if "position_mm" in ts else np.nan
        pump0 = 0.0
        if "p_tank_Pa" in ts:
            pump0 = float(pump_state_from_tank(t, np.asarray(ts["p_tank_Pa"]) * 1e-3, consts=consts)[0][0])
        rows.append(dict(t=t, pwm=np.asarray(ts["pwm_pct"], float), volt=np.asarray(ts["supply_voltage_V"], float),
                         p_amb=p_amb, t_out=t[idx], y=y, m=m, sig=sig, p_act0=p_act0, x0=x0, pump0=pump0,
                         name=ts.meta.get("experiment", ts.meta.get("path", f"experiment {k + 1}")),
                         channels=measured))
    N = max(r["t"].size for r in rows)
    M = max(r["t_out"].size for r in rows)

    def pad_time(t, n):
        if t.size == n:
            return t
        dt = t[-1] - t[-2]
        return np.concatenate([t, t[-1] + dt * np.arange(1, n - t.size + 1)])

    def pad_hold(v, n):
        return np.concatenate([v, np.repeat(v[-1:], n - v.size, axis=0)]) if v.size < n else v

    def pad_rows(a, n):
        if a.shape[0] == n:
            return a
        return np.concatenate([a, np.repeat(a[-1:], n - a.shape[0], axis=0)])

    data = Dataset(
        t_in=jnp.asarray(np.stack([pad_time(r["t"], N) for r in rows])),
        pwm=jnp.asarray(np.stack([pad_hold(r["pwm"], N) for r in rows])),
        volt=jnp.asarray(np.stack([pad_hold(r["volt"], N) for r in rows])),
        p_amb=jnp.asarray(np.stack([pad_hold(r["p_amb"], N) for r in rows])),
        t_out=jnp.asarray(np.stack([np.minimum(pad_time(r["t_out"], M), pad_time(r["t"], N)[-1]) for r in rows])),
        y_meas=jnp.asarray(np.nan_to_num(np.stack([pad_rows(r["y"], M) for r in rows]))),
        mask=jnp.asarray(np.stack([np.concatenate([r["m"], np.zeros((M - r["m"].shape[0], 3))]) for r in rows])),
        sigma=jnp.asarray(np.stack([r["sig"] for r in rows])),
        p_act0=jnp.asarray([r["p_act0"] for r in rows]),
        x0=jnp.asarray([r["x0"] for r in rows]),
        pump0=jnp.asarray([r["pump0"] for r in rows]),
    )
    _check_padded_times(data)
    info = DatasetInfo(tuple(r["name"] for r in rows), tuple(r["channels"] for r in rows),
                       tuple(int(r["t_out"].size) for r in rows))
    return data, info


def _check_padded_times(data: Dataset):
    t_out = np.asarray(data.t_out)
    # padded output times may repeat the last input time; diffrax needs non-decreasing save times
    if np.any(np.diff(t_out, axis=1) < 0):
        raise ValueError("internal error: residual times are not sorted")


def initial_tank_pressure(data: Dataset) -> jax.Array:
    """Mean of the first measured tank-pressure samples [kPa] (32 kPa where the tank is not measured)."""
    y = np.asarray(data.y_meas[:, :5, 0])
    have = np.asarray(data.mask[:, 0, 0]) > 0
    return jnp.asarray(np.where(have, y.mean(axis=1), 32.0))


# --- simulation of a dataset -------------------------------------------------------------------------

def initial_states(model_params, p_tank0, data: Dataset, consts: ActuatorConstants):
    """(E, 6) initial state vectors (static chamber pressure/position where not measured)."""

    def one(pt0, pa0, x0, pump0, pwm0, volt0, pamb0):
        u = effective_duty(pwm0, volt0, consts)
        pa_s = static_chamber_pressure_kPa(model_params, consts, u, pt0, pamb0)
        pa = jnp.where(jnp.isnan(pa0), pa_s, pa0)
        x_s = static_position_mm(model_params, consts, pa, pamb0)
        x = jnp.where(jnp.isnan(x0), x_s, x0)
        z = jnp.zeros_like(pt0)
        return jnp.stack([pt0, pa, x, z, pump0, z])

    return jax.vmap(one)(p_tank0, data.p_act0, data.x0, data.pump0, data.pwm[:, 0], data.volt[:, 0],
                         data.p_amb[:, 0])


def simulate_dataset(model_params, p_tank0, data: Dataset, *, consts: ActuatorConstants = REFERENCE_CONSTANTS,
                     dahl: bool = False, options: SolverOptions = SolverOptions()):
    """Model outputs (E, M, 3) in state units (kPa, kPa, mm) at the dataset's residual times."""
    y0 = initial_states(model_params, p_tank0, data, consts)

    def one(t_in, pwm, volt, p_amb, y0_e, t_out):
        ys, _ = simulate(model_params, consts, t_in, pwm, volt, p_amb, y0_e, t_out, dahl=dahl, options=options)
        return ys[:, :3]

    return jax.vmap(one)(data.t_in, data.pwm, data.volt, data.p_amb, y0, data.t_out)


@functools.lru_cache(maxsize=128)
def make_residual(*, consts: ActuatorConstants = REFERENCE_CONSTANTS, dahl: bool = False,
                  options: SolverOptions = SolverOptions()):
    """``residual(params, data) -> r`` with params ``{"model": {...}, "p_tank0": (E,)}`` (pure JAX).

    Cached per (consts, dahl, options): the fitting engine keys its compiled solvers on the residual
    function's identity, so repeated fits of same-shaped datasets compile once.
    """

    def residual(params, data: Dataset):
        y = simulate_dataset(params["model"], params["p_tank0"], data, consts=consts, dahl=dahl, options=options)
        r = (y - data.y_meas) / data.sigma[:, None, :] * data.mask
        return r.reshape(-1)

    return residual


# --- initial guess ---------------------------------------------------------------------------------

def steady_points(series, *, consts: ActuatorConstants = REFERENCE_CONSTANTS, min_hold_s: float = 0.6):
    """(u, p_act [kPa], x [mm], p_amb [Pa]) averaged over the last 40 % of each constant-input hold."""
    out = []
    for ts in series:
        if not ("p_actuator_Pa" in ts):
            continue
        t = np.asarray(ts.time_s)
        pwm = np.asarray(ts["pwm_pct"])
        volt = np.asarray(ts["supply_voltage_V"])
        u = np.clip(volt / consts.voltage_ref_V * pwm / 100.0, 0, 1)
        change = np.flatnonzero(np.abs(np.diff(u)) > 1e-9) + 1
        bounds = np.concatenate([[0], change, [t.size]])
        for a, b in zip(bounds[:-1], bounds[1:]):
            if b - a < 2 or t[b - 1] - t[a] < min_hold_s:
                continue
            s = a + int(0.6 * (b - a))
            pa = float(np.mean(np.asarray(ts["p_actuator_Pa"])[s:b])) * 1e-3
            x = float(np.mean(np.asarray(ts["position_mm"])[s:b])) if "position_mm" in ts else np.nan
            pamb = float(np.mean(np.asarray(ts["p_ambient_Pa"])[s:b])) if "p_ambient_Pa" in ts \
                else consts.p_ambient_default_Pa
            out.append((float(np.mean(u[s:b])), pa, x, pamb))
    return np.asarray(out).reshape(-1, 4)


def _moving_average(y, n):
    if n <= 1:
        return np.asarray(y, float)
    k = np.ones(n) / n
    ypad = np.concatenate([np.repeat(y[:1], n // 2), y, np.repeat(y[-1:], n - 1 - n // 2)])
    return np.convolve(ypad, k, mode="valid")


def pump_state_from_tank(t, p_tank_kPa, *, consts: ActuatorConstants = REFERENCE_CONSTANTS,
                         smooth_s: float = 0.025, margin_kPa: float = 0.1):
    """Pump on/off (0/1 per sample) reconstructed from a measured tank pressure with the known switch
    thresholds (on above ``pump_on_kPa``, off below ``pump_off_kPa``, each relaxed by ``margin_kPa``
    so that noise cannot hide a switch); the initial state from the first 0.3 s slope (the pump drains
    a few kPa/s, leaks raise the pressure by less than 1 kPa/s)."""
    t = np.asarray(t, float)
    dt = float(np.median(np.diff(t)))
    y = _moving_average(np.asarray(p_tank_kPa, float), max(1, int(round(smooth_s / dt))))
    w = t <= t[0] + 0.3
    on = bool(np.polyfit(t[w] - t[0], y[w], 1)[0] < -0.5) if w.sum() >= 5 else False
    s = np.zeros(t.size)
    for i, v in enumerate(y):
        if v > consts.pump_on_kPa - margin_kPa:
            on = True
        elif v < consts.pump_off_kPa + margin_kPa:
            on = False
        s[i] = 1.0 if on else 0.0
    return s, y


def tank_start(series, *, consts: ActuatorConstants = REFERENCE_CONSTANTS) -> dict:
    """Data-driven starting values of the pump flow and the leak areas from the tank-pressure traces.

    With the pump state reconstructed (:func:`pump_state_from_tank`) and the tank-pressure slope from a
    smoothed central difference, the median slope with the pump off, ``r_off``, is the leak inflow and
    ``r_on - r_off`` the pump: ``pump_flow = V_t/(R T) (r_off - r_on)``. The leak inflow is shared by the
    three leak passages with one common area (ambient->tank, chamber->tank, ambient->chamber, whose
    flow ends in the tank through the valve), each passage's flow per unit area evaluated at the mean
    measured pressures. Returns {} when no experiment measures the tank, and no ``pump_flow`` when the
    pump never ran. A good start matters here: the pump switching times depend on the tank pressure,
    which makes the least-squares problem non-convex in these parameters.
    """
    from jturbo.actuator.orifice import R_AIR, mass_flow_bidirectional

    T = consts.gas_temperature_K
    k = consts.tank_volume_m3 / (R_AIR * T) * 1e3  # kg per kPa
    on_rates, off_rates, pa_all, pt_all, pamb_all = [], [], [], [], []
    for ts in series:
        if "p_tank_Pa" not in ts:
            continue
        t = np.asarray(ts.time_s, float)
        s, y = pump_state_from_tank(t, np.asarray(ts["p_tank_Pa"]) * 1e-3, consts=consts)
        dt = float(np.median(np.diff(t)))
        h = max(1, int(round(0.025 / dt)))
        if t.size <= 2 * h + 2:
            continue
        slope = (y[2 * h:] - y[:-2 * h]) / (t[2 * h:] - t[:-2 * h])
        sc = s[h:-h]
        steady = (s[2 * h:] == s[:-2 * h])  # no switching inside the difference window
        on_rates.append(slope[steady & (sc == 1)])
        off_rates.append(slope[steady & (sc == 0)])
        pt_all.append(np.asarray(ts["p_tank_Pa"], float))
        if "p_actuator_Pa" in ts:
            pa_all.append(np.asarray(ts["p_actuator_Pa"], float))
        pamb_all.append(np.asarray(ts["p_ambient_Pa"], float) if "p_ambient_Pa" in ts
                        else np.full(t.size, consts.p_ambient_default_Pa))
    if not pt_all:
        return {}
    off = np.concatenate(off_rates) if off_rates else np.zeros(0)
    on = np.concatenate(on_rates) if on_rates else np.zeros(0)
    out = {}
    r_off = float(np.median(off)) if off.size > 10 else None
    if on.size > 10 and r_off is not None:
        out["pump_flow"] = max(k * (r_off - float(np.median(on))) * 1e3, 1e-4)  # g/s
    if r_off is not None and r_off > 0:
        pt = float(np.mean(np.concatenate(pt_all)))
        pamb = float(np.mean(np.concatenate(pamb_all)))
        pa = float(np.mean(np.concatenate(pa_all))) if pa_all else 0.5 * (pt + pamb)
        per_area = (mass_flow_bidirectional(pamb, pt, T, 1e-6) + mass_flow_bidirectional(pa, pt, T, 1e-6)
                    + mass_flow_bidirectional(pamb, pa, T, 1e-6))  # kg/s per mm^2
        area = float(k * r_off / float(per_area))
        out.update(leak_amb_act=area, leak_act_tank=area, leak_amb_tank=area)
    return out


def initial_params(series, *, dahl: bool = False, consts: ActuatorConstants = REFERENCE_CONSTANTS) -> dict:
    """Starting values: steady-state pre-fit of p_PWM(u) (4.10) and the spring curve, tank-trace
    estimates of the pump flow and leaks (:func:`tank_start`), generic values otherwise.

    Deterministic and data-driven where the data allow it (constant-input holds: >= 4 distinct duties
    for the cubic, >= 3 positions inside the stroke for the quadratic spring); :data:`GENERIC_START`
    elsewhere.
    """
    p = {k: GENERIC_START[k] for k in param_names(dahl)}
    p.update(tank_start(series, consts=consts))
    sp = steady_points(series, consts=consts)
    if sp.shape[0] >= 4 and np.unique(np.round(sp[:, 0], 3)).size >= 4:
        # chamber pressure is at most ambient: saturated points (near the vent) carry no p_PWM information
        keep = sp[:, 1] < sp[:, 3] * 1e-3 - 1.0
        if keep.sum() >= 4:
            c = np.polyfit(sp[keep, 0], sp[keep, 1], 3)
            p.update(ppwm_3=float(c[0]), ppwm_2=float(c[1]), ppwm_1=float(c[2]), ppwm_0=float(c[3]))
    if sp.shape[0] >= 2:
        spring = _spring_prefit(sp, consts)
        if spring is not None:
            p.update(spring)
    return p


def _spring_prefit(sp, consts: ActuatorConstants):
    """Spring ``f0, k1, k2`` from steady (position, pressure force) pairs inside the stroke, or None.

    Quadratic only when >= 4 points span >= 30 % of the stroke, else a straight line (k2 = 0) through
    >= 2 points 1 mm apart; a curve that is not increasing over the stroke falls back to the line.
    """
    x = sp[:, 2]
    inside = np.isfinite(x) & (x > 0.3) & (x < consts.stroke_mm - 0.3)
    if inside.sum() < 2:
        return None
    xi = x[inside]
    force = (sp[inside, 3] - sp[inside, 1] * 1e3) * consts.membrane_area_m2
    span = float(xi.max() - xi.min())
    xs = np.linspace(0.0, consts.stroke_mm, 21)
    if inside.sum() >= 4 and span >= 0.3 * consts.stroke_mm:
        c2 = np.polyfit(xi, force, 2)
        if np.all(np.polyval(np.polyder(c2), xs) > 0):
            return {"spring_k2": float(c2[0]), "spring_k1": float(c2[1]), "spring_f0": float(c2[2])}
    if span >= 1.0:
        c1 = np.polyfit(xi, force, 1)
        if c1[0] > 0:
            return {"spring_k2": 0.0, "spring_k1": float(c1[0]), "spring_f0": float(c1[1])}
    return None


# --- fitting ---------------------------------------------------------------------------------------

ALL_PARAMS: tuple[str, ...] = BASE_PARAMS + DAHL_PARAMS
#: presliding displacement used for the Dahl direction of the hysteresis test and to start Dahl fits
DAHL_XS_TEST_MM = 0.1


def _least_squares(residual, params0, data, *, transform, free, max_steps, covariance=False, rtol=1e-6):
    """Adapter to the package's fitting engine (``jturbo.fitting.least_squares``: Levenberg-Marquardt,
    forward-mode Jacobians). The covariance is computed here (:func:`jacobian_function`), from the same
    compiled Jacobian that the hysteresis test needs, so the engine is asked not to."""
    from jturbo.fitting import SolverOptions as FitOptions  # the fitting engine's (not the ODE's SolverOptions)
    from jturbo.fitting import least_squares

    # rtol 1e-6 on the cost: 1e-6 of a chi-square of ~n is far below any statistical meaning, and the
    # adaptive ODE solution makes the cost noisy at the ~1e-8 level, where LM would only creep
    return least_squares(residual, params0, data, transform=transform, free=free,
                         options=FitOptions(method="lm", max_steps=max_steps, rtol=rtol, atol=1e-10, gtol=1e-8,
                                            covariance=covariance))


def _transforms(names):
    from jturbo.fitting import Identity, Interval, Positive

    model = {}
    for k in names:
        if k in _POSITIVE:
            model[k] = Positive()
        elif k == "dahl_alpha":
            model[k] = Interval(0.3, 4.0)
        else:
            model[k] = Identity()
    return {"model": model, "p_tank0": Positive()}


@functools.lru_cache(maxsize=128)
def jacobian_function(*, consts: ActuatorConstants = REFERENCE_CONSTANTS, options: SolverOptions = SolverOptions()):
    """Jitted ``f(theta, p_tank0, data) -> (r, J)`` of the weighted residual of the model *with* Dahl
    friction, ``theta`` ordered as :data:`ALL_PARAMS`, ``J = dr/d[theta, p_tank0]`` (forward mode
    through the ODE solution). At ``dahl_fc = 0`` it is the model without friction plus the Dahl
    direction: one compiled function serves the covariance of every fit, the hysteresis score test and
    the finite-difference checks."""
    residual = make_residual(consts=consts, dahl=True, options=options)
    n = len(ALL_PARAMS)

    def f(theta, p_tank0, data):
        def g(x):
            model = {k: x[i] for i, k in enumerate(ALL_PARAMS)}
            r = residual({"model": model, "p_tank0": x[n:]}, data)
            return r, r

        J, r = jax.jacfwd(g, has_aux=True)(jnp.concatenate([theta, p_tank0]))
        return r, J

    return jax.jit(f)


def theta_vector(params: dict, *, dahl_xs: float = DAHL_XS_TEST_MM) -> jax.Array:
    """:data:`ALL_PARAMS` vector from a parameter dict (Dahl friction off, ``F_c = 0``, if absent)."""
    full = {"dahl_fc": 0.0, "dahl_xs": dahl_xs, "dahl_alpha": 1.0, **params}
    return jnp.asarray([float(full[k]) for k in ALL_PARAMS])


@dataclasses.dataclass
class ActuatorFit:
    """Result of :func:`identify` (plain data; ``fit`` is the engine's FitResult)."""

    params: dict
    param_std: dict
    converged: bool
    termination: str
    rmse: dict  # channel -> RMS simulation error in the channel's units (Pa, mm)
    cost: float
    rss: float  # weighted (noise-normalised) residual sum of squares = 2 * cost
    n_residuals: int
    n_params: int  # free parameters including the initial tank pressures
    free_names: tuple
    covariance: np.ndarray | None  # over free_names, physical units
    dahl: bool
    p_tank0_kPa: list
    info: DatasetInfo
    data: Dataset
    fit: object
    timings: dict
    start: dict  # the starting values the fit used (physical units)
    adequacy: object = None  # jturbo.actuator.adequacy.Adequacy of the fit's (free-run) residuals

    def to_dict(self) -> dict:
        out = {
            "converged": bool(self.converged),
            "termination": self.termination,
            "dahl": self.dahl,
            "params": {k: float(v) for k, v in self.params.items()},
            "param_std": {k: float(v) for k, v in self.param_std.items()},
            "units": {k: PARAM_UNITS[k] for k in self.params},
            "rmse": {k: float(v) for k, v in self.rmse.items()},
            "cost": float(self.cost),
            "n_residuals": int(self.n_residuals),
            "n_params": int(self.n_params),
            "experiments": list(self.info.names),
            "p_tank0_kPa": [float(v) for v in self.p_tank0_kPa],
            "timings": {k: float(v) for k, v in self.timings.items()},
            "model": "spec05",
        }
        if self.adequacy is not None:
            out.update(self.adequacy.to_dict())
        if self.dahl:
            out["params"]["dahl_sigma"] = self.params["dahl_fc"] / self.params["dahl_xs"]
            out["units"]["dahl_sigma"] = "N/mm"
        return out


def _rmse_from_residuals(r, data: Dataset) -> dict:
    r = np.asarray(r).reshape(np.asarray(data.mask).shape)
    m = np.asarray(data.mask)
    err = r * np.asarray(data.sigma)[:, None, :]
    out = {}
    for j, c in enumerate(_STATE_KEYS):
        if m[:, :, j].sum() > 0:
            out[c] = float(np.sqrt((err[:, :, j] ** 2).sum() / m[:, :, j].sum()) / _SCALE[j])
    return out


def adequacy_of_residuals(r, data: Dataset):
    """:class:`jturbo.actuator.adequacy.Adequacy` of noise-normalised residuals ``r`` of a free-run fit
    (every experiment simulated from its start, as :func:`identify` does) against the noise levels
    estimated from the data (``data.sigma``, the RMS over the experiments that measure a channel)."""
    from jturbo.actuator.adequacy import adequacy_verdict

    m = np.asarray(data.mask)
    sig = np.asarray(data.sigma)
    err = np.asarray(r).reshape(m.shape) * sig[:, None, :] / np.asarray(_SCALE)
    noise = {}
    for j, c in enumerate(_STATE_KEYS):
        have = m[:, :, j].sum(axis=1) > 0
        if have.any():
            noise[c] = float(np.sqrt(np.mean((sig[have, j] / _SCALE[j]) ** 2)))
    return adequacy_verdict(err, m, noise, _STATE_KEYS)


def covariance_at(params: dict, p_tank0, data: Dataset, free_names, *, dahl_xs=DAHL_XS_TEST_MM,
                  consts=REFERENCE_CONSTANTS, options=SolverOptions()):
    """(r, J_all, CovarianceInfo over ``free_names`` (+ every initial tank pressure)) at ``params``."""
    from jturbo.fitting.covariance import covariance_from_jacobian

    f = jacobian_function(consts=consts, options=options)
    r, J = f(theta_vector(params, dahl_xs=params.get("dahl_xs", dahl_xs)), jnp.asarray(p_tank0, float), data)
    r, J = np.asarray(r), np.asarray(J)
    n_th = len(ALL_PARAMS)
    cols = [ALL_PARAMS.index(k) for k in free_names] + list(range(n_th, J.shape[1]))
    n_eff = float(np.asarray(data.mask).sum())
    info = covariance_from_jacobian(jnp.asarray(J[:, cols]), 0.5 * float(r @ r), n_eff)
    return r, J, info


def identify(series=None, *, dahl: bool = False, params0: dict | None = None, fixed=(),
             output_step_s: float = 0.005, consts: ActuatorConstants = REFERENCE_CONSTANTS,
             options: SolverOptions = SolverOptions(), max_steps: int = 200, raise_on_failure: bool = False,
             dataset=None, progress=None) -> ActuatorFit:
    """Fit all actuator parameters jointly to the experiments ``series`` (list of TimeSeries).

    ``params0`` (default :func:`initial_params`) in physical units; ``fixed`` names parameters held at
    their start value (e.g. ``("dahl_alpha",)``); ``dataset`` a prepared ``(Dataset, DatasetInfo)``
    (then ``series`` is only used for the starting values when ``params0`` is None). Returns an
    :class:`ActuatorFit` with standard errors from ``s^2 (J^T J)^-1``; ``converged=False`` (or
    :class:`FitError` with ``raise_on_failure``) when the fit failed or the Jacobian is rank deficient.
    ``progress(message)`` is called before the Levenberg-Marquardt solve, before the covariance and at
    the end (with the cost); None: silent.
    """
    say = progress if progress is not None else (lambda message: None)
    names = param_names(dahl)
    if dataset is None:
        data, info = prepare_dataset(series, output_step_s=output_step_s, consts=consts)
    else:
        data, info = dataset
    if params0 is None:
        if series is None:
            raise ValueError("identify needs the experiments (series) or params0")
        params0 = initial_params(series, dahl=dahl, consts=consts)
    p0 = dict(params0)
    missing = [k for k in names if k not in p0]
    if missing:
        raise ValueError(f"params0 lacks {', '.join(missing)}")
    unknown = [k for k in fixed if k not in names]
    if unknown:
        raise ValueError(f"cannot fix unknown parameter(s) {', '.join(unknown)}")
    params0_tree = {"model": {k: jnp.asarray(float(p0[k])) for k in names}, "p_tank0": initial_tank_pressure(data)}
    free = {"model": {k: k not in fixed for k in names}, "p_tank0": True}
    residual = make_residual(consts=consts, dahl=dahl, options=options)
    say(f"Levenberg-Marquardt on {len(names) - len(fixed)} parameters + {len(info.names)} initial tank pressures, "
        f"{int(np.asarray(data.mask).sum())} residuals, up to {max_steps} steps")
    res = _least_squares(residual, params0_tree, data, transform=_transforms(names), free=free,
                         max_steps=max_steps)
    say(f"Levenberg-Marquardt stopped after {int(res.n_steps)} steps ({res.termination}), cost "
        f"{float(res.cost):.6g}; standard errors from the Jacobian")
    params = {k: float(v) for k, v in res.params["model"].items()}
    p_tank0 = np.asarray(res.params["p_tank0"], float)
    free_names = tuple(k for k in names if k not in fixed)
    r, _, cov = covariance_at(params, p_tank0, data, free_names, consts=consts, options=options)
    rank_ok = int(cov.rank) == len(free_names) + p_tank0.size
    finite = bool(np.all(np.isfinite(r)))
    converged = bool(res.converged) and finite and rank_ok
    termination = str(res.termination) if rank_ok else "singular"
    say(f"identification done: converged={converged}, cost {0.5 * float(r @ r):.6g}")
    if raise_on_failure and not converged:
        raise FitError(f"actuator identification did not converge ({termination}: {res.message})")
    std = np.asarray(cov.std, float)
    param_std = {k: 0.0 for k in names}
    param_std.update({k: float(std[i]) for i, k in enumerate(free_names)})
    return ActuatorFit(
        params=params, param_std=param_std, converged=converged, termination=termination,
        rmse=_rmse_from_residuals(r, data), cost=0.5 * float(r @ r), rss=float(r @ r),
        n_residuals=int(np.asarray(data.mask).sum()), n_params=len(free_names) + p_tank0.size,
        free_names=free_names, covariance=np.asarray(cov.covariance) if rank_ok else None, dahl=dahl,
        p_tank0_kPa=[float(v) for v in p_tank0], info=info, data=data, fit=res,
        timings=dict(getattr(res, "timings", {}) or {}), start={k: float(p0[k]) for k in names},
        adequacy=adequacy_of_residuals(r, data) if finite else None,
    )


# --- hysteresis decision ---------------------------------------------------------------------------

def f_test_p_value(F: float, d1: int, d2: int) -> float:
    """Upper tail P(F(d1, d2) > F) via the regularised incomplete beta function."""
    if not np.isfinite(F):
        return 0.0
    if F <= 0:
        return 1.0
    x = d2 / (d2 + d1 * F)
    return float(jax.scipy.special.betainc(d2 / 2.0, d1 / 2.0, x))


@dataclasses.dataclass
class HysteresisTest:
    """Is Dahl friction needed? Score (Lagrange-multiplier) F-test of ``F_c = 0`` at the no-Dahl fit."""

    needed: bool
    F: float  # F(1, dof) statistic of adding Coulomb-like Dahl friction
    p_value: float  # one-sided (F_c > 0)
    dof: int
    fc_one_step_N: float  # one Gauss-Newton step estimate of F_c from the no-Dahl fit
    fc_std_N: float
    delta_aic: float  # AIC(with) - AIC(without), linearised; negative favours Dahl
    alpha: float
    dahl_xs_mm: float
    fit_without: ActuatorFit
    fit_with: ActuatorFit | None = None  # full nonlinear Dahl fit, when requested
    F_full: float | None = None  # nested-model F-test of the full fits
    p_full: float | None = None
    delta_aic_full: float | None = None

    def to_dict(self) -> dict:
        out = {"hysteresis_needed": bool(self.needed), "F": self.F, "p_value": self.p_value, "dof": self.dof,
               "fc_one_step_N": self.fc_one_step_N, "fc_std_N": self.fc_std_N, "delta_aic": self.delta_aic,
               "alpha": self.alpha, "dahl_xs_mm": self.dahl_xs_mm}
        if self.fit_with is not None:
            out.update(F_full=self.F_full, p_full=self.p_full, delta_aic_full=self.delta_aic_full,
                       dahl_params={k: self.fit_with.params[k] for k in DAHL_PARAMS})
        return out


def compare_nested(fit0: ActuatorFit, fit1: ActuatorFit) -> tuple[float, float, float]:
    """(F, p, AIC1 - AIC0) of nested fits on the same data (noise-normalised residuals)."""
    n = fit1.n_residuals
    q = fit1.n_params - fit0.n_params
    dof = n - fit1.n_params
    F = ((fit0.rss - fit1.rss) / q) / (fit1.rss / dof)
    aic0 = n * math.log(fit0.rss / n) + 2 * fit0.n_params
    aic1 = n * math.log(fit1.rss / n) + 2 * fit1.n_params
    return float(F), f_test_p_value(F, q, dof), float(aic1 - aic0)


def hysteresis_test(fit_without: ActuatorFit, *, alpha: float = 1e-3, min_delta_aic: float = 10.0,
                    dahl_xs_mm: float = DAHL_XS_TEST_MM, refit: bool = False, max_steps: int = 200,
                    consts: ActuatorConstants = REFERENCE_CONSTANTS,
                    options: SolverOptions = SolverOptions(), progress=None) -> HysteresisTest:
    """Decide from the data of ``fit_without`` (a fit without Dahl) whether Dahl friction is needed.

    Dahl's model (4.8) nests the frictionless one at ``F_c = 0`` (the friction force is ``F_c z`` with
    ``z`` driven by the motion only). At the no-Dahl optimum the residual ``r`` and Jacobian ``J0`` are
    augmented by the Dahl direction ``j = dr/dF_c`` (``x_s = dahl_xs_mm``; for ``x_s`` well below the
    travel of the experiment this is Coulomb friction and the test is insensitive to ``x_s``). With
    ``j_perp`` the part of ``j`` orthogonal to the columns of ``J0``, one Gauss-Newton step gives
    ``F_c_hat = -(j_perp . r) / |j_perp|^2`` and the RSS decrease ``(j_perp . r)^2 / |j_perp|^2``
    relative to the Gauss-Newton RSS of the null model ``RSS_0 = |r|^2 - |Q^T r|^2`` (``Q`` an
    orthonormal basis of ``J0``; equal to ``|r|^2`` at the optimum), so

    ``F = dRSS / (RSS_1 / (n - p - 1))`` ~ F(1, n - p - 1) under "no hysteresis" (Rao's score test;
    asymptotically the nested-model F-test), one-sided because friction cannot be negative;
    ``dAIC = n ln(RSS_1/RSS_0) + 2``.

    Hysteresis is needed when ``F_c_hat > 0``, ``p < alpha`` **and** ``dAIC < -min_delta_aic``. With
    ``refit=True`` and a positive decision, the full nonlinear Dahl model is also fitted (``F_c``,
    ``x_s`` free, ``alpha`` = 1 fixed) and the exact nested F-test and AIC are reported.
    ``progress(message)``: called at each step (score test, Dahl fit); None: silent.
    """
    say = progress if progress is not None else (lambda message: None)
    if fit_without.dahl:
        raise ValueError("hysteresis_test takes the fit without Dahl friction")
    data = fit_without.data
    p_tank0 = np.asarray(fit_without.p_tank0_kPa)
    params = {**fit_without.params, "dahl_fc": 0.0, "dahl_xs": dahl_xs_mm, "dahl_alpha": 1.0}
    say("hysteresis score test: Jacobian with the Dahl direction at the frictionless fit")
    r, J, _ = covariance_at(params, p_tank0, data, fit_without.free_names, consts=consts, options=options)
    n_th = len(ALL_PARAMS)
    cols = [ALL_PARAMS.index(k) for k in fit_without.free_names] + list(range(n_th, J.shape[1]))
    J0 = J[:, cols]
    j = J[:, ALL_PARAMS.index("dahl_fc")]
    Q, _ = np.linalg.qr(J0)
    jp = j - Q @ (Q.T @ j)
    denom = float(jp @ jp)
    n = fit_without.n_residuals
    dof = n - J0.shape[1] - 1
    # Gauss-Newton RSS of the null model (= r.r at its optimum; robust to a not fully converged fit)
    rss0 = float(r @ r) - float(np.sum((Q.T @ r) ** 2))
    if denom <= 1e-12 * max(float(j @ j), 1e-300):
        # the data cannot see friction at all (no motion): hysteresis is not identifiable, not needed
        return HysteresisTest(False, 0.0, 1.0, dof, 0.0, float("inf"), 0.0, alpha, dahl_xs_mm, fit_without)
    proj = float(jp @ r)
    fc_hat = -proj / denom
    d_rss = proj**2 / denom
    rss1 = rss0 - d_rss
    F = d_rss / (rss1 / dof)
    p_two = f_test_p_value(F, 1, dof)
    p_one = 0.5 * p_two if fc_hat > 0 else 1.0 - 0.5 * p_two
    d_aic = n * math.log(rss1 / rss0) + 2.0
    fc_std = math.sqrt(rss1 / dof / denom)
    needed = bool(fc_hat > 0 and p_one < alpha and d_aic < -min_delta_aic)
    out = HysteresisTest(needed, float(F), float(p_one), int(dof), float(fc_hat), float(fc_std), float(d_aic),
                         alpha, dahl_xs_mm, fit_without)
    if refit and needed:
        # start from the frictionless fit, except the tank parameters: the frictionless model bends them
        # to absorb the hysteresis, and a wrong pump-switching pattern is a local minimum that the Dahl
        # fit would not leave, so they restart from the fit's data-driven starting values. A second start
        # restarts the valve polynomial (4.9) as well and the lower cost wins: on the 4 s reference
        # experiments (wastegate_identify.py --quick) the frictionless fit bent cda_0 from 0.35 to 0.62,
        # and the Dahl fit from there stopped ("step") at 21 x the noise-normalised RSS of the true
        # parameters with cda_* 50-84 % and leak_act_tank 254 % off; from the second start it reaches the
        # truth's RSS with all 18 parameters recovered (docs/notes/wastegate_dahl_refit.md)
        tank = ("leak_amb_act", "leak_act_tank", "leak_amb_tank", "pump_flow")
        valve = ("cda_0", "cda_1", "cda_2")
        dahl0 = {"dahl_fc": max(fc_hat, 0.5), "dahl_xs": dahl_xs_mm, "dahl_alpha": 1.0}
        starts = [{**fit_without.params, **{k: fit_without.start[k] for k in restart}, **dahl0}
                  for restart in (tank, tank + valve)]
        say(f"hysteresis needed (F = {F:.3g}, dAIC = {d_aic:.1f}): fitting the Dahl model from 2 starts")
        fits = []
        for j, start in enumerate(starts):
            say(f"Dahl fit, start {j + 1}/2 ({'tank' if j == 0 else 'tank and valve'} parameters restarted)")
            fits.append(identify(params0=start, dahl=True, fixed=("dahl_alpha",), consts=consts, options=options,
                                 max_steps=max_steps, dataset=(data, fit_without.info), progress=progress))
        fit_with = min(fits, key=lambda f: f.cost if np.isfinite(f.cost) else np.inf)
        out.fit_with = fit_with
        out.F_full, out.p_full, out.delta_aic_full = compare_nested(fit_without, fit_with)
    return out


# --- prediction for reports ------------------------------------------------------------------------

def _predict(params, consts, t, pwm, volt, p_amb, y0, dahl, options):
    ys, _ = simulate(params, consts, t, pwm, volt, p_amb, y0, t, dahl=dahl, options=options)
    return ys


_predict_jit = jax.jit(_predict, static_argnames=("consts", "dahl", "options"))


def predict_series(params: dict, ts: TimeSeries, *, p_tank0_kPa: float | None = None, dahl: bool | None = None,
                   consts: ActuatorConstants = REFERENCE_CONSTANTS, options: SolverOptions = SolverOptions()) -> dict:
    """Model response (channels in SI units, at the series' own samples) to the inputs of ``ts``.

    Initial state as in the identification: chamber pressure and position from the first samples
    (static values where not measured), the pump state from the first tank slope, the tank pressure
    ``p_tank0_kPa`` (default: the first samples).
    """
    data, _ = prepare_dataset([ts], output_step_s=0.0, consts=consts)
    if dahl is None:
        dahl = "dahl_fc" in params
    names = param_names(dahl) if "cda_0" in params else tuple(k for k in params if k in PARAM_UNITS)
    mp = {k: jnp.asarray(float(params[k])) for k in names}
    pt0 = initial_tank_pressure(data) if p_tank0_kPa is None else jnp.asarray([float(p_tank0_kPa)])
    y0 = initial_states(mp, pt0, data, consts)[0]
    ys = np.asarray(_predict_jit(mp, consts, data.t_in[0], data.pwm[0], data.volt[0], data.p_amb[0], y0, dahl,
                                 options))
    return {"time_s": np.asarray(data.t_in[0]), "p_tank_Pa": ys[:, 0] * 1e3, "p_actuator_Pa": ys[:, 1] * 1e3,
            "position_mm": ys[:, 2]}
