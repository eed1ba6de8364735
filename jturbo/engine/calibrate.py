"""Calibration of the multi-zone cycle to a measured cylinder-pressure trace (issue 20, spec 06 §6.3).

Fitted vector (transformed space; the cycle runs on the physical values)::

    z = (SOI_cmd [deg], C4, h_scale, C_mix (bounded, below), ln (p_IVC/bar), dp_peg [bar])

* ``SOI_cmd``: the commanded start of the (single, main) pulse; the shared traces do not give it. The
  ignition scale A_id is *not* fitted: with the pressure alone only the start of combustion
  SOI + delay is seen, so SOI and A_id are one direction of parameter space (A_id stays at Watson's 3.45).
* ``C4`` (turbulent time, (2.20)): the burn rate once mixed, i.e. the shape of the heat release.
  beta_k and l_I are not fitted: the turbulent time is C4 k/eps, so they act through the same product.
  C2 (injection duration, (2.4)) and C_a (entrainment, (2.8)) are *not* fitted (kept at ``calib``'s
  values): with the pressure alone C2 trades against C4 (both set the burn duration) and C_a against
  C_mix (both set the air the fuel meets); with all eight free the fit wandered between far-apart
  solutions from nearly the same start (docs/notes/engine_cycle.md).
* ``C_mix`` (mixing of the unburned sub-zones, :mod:`jturbo.engine.cycle`; not in the seed): without it
  the fuel of rich parcels never meets the O2 left in lean ones (about 20 % of this trace's fuel stayed
  unburned and the first fit, without C_mix, reached the pressure RMSE but missed the IMEP by -11.5 %:
  docs/notes/engine_cycle.md); it sets how much of the fuel burns by EVO, i.e. the late heat release.
* ``h_scale`` (heat-transfer scale of Woschni's coefficient, (2.23)): the expansion-stroke pressure
  and the compression curve. C_r (radiation) is kept: it acts on the same wall-heat term.
* ``p_IVC`` and the pegging offset ``dp_peg`` (added to the measured pressure, which is relative:
  piezo transducers): the two are separable because p_IVC scales the model's compression curve while
  dp_peg shifts the measurement by a constant (polytropic pegging with the model's own polytrope).

The tuning constants live in a physical range each (:data:`BOUNDS`, a box in log space through a sigmoid,
``C = lo (hi/lo)^sigmoid(z)``: relative steps, positivity, and no escape into the saturated regions -
a turbulent time or a wall heat going to 0, a mixing rate far beyond its cap - where the pressure no
longer depends on them and the unbounded fit wandered: docs/notes/engine_cycle.md); p_IVC is fitted as
its logarithm, SOI and the offset as they are.

Residual: ``r_k = (p_model(theta_k) - (p_meas,k + dp_peg)) / p_scale`` on the m measured samples between
IVC and EVO (model pressure linearly interpolated from its grid to the samples), p_scale = the measured
peak (so |r|/sqrt(m) is the RMSE as a fraction of p_max), plus one row for the indicated work over the
samples, ``sqrt(m) (W_model - W_meas) / |W_meas|`` (trapezoidal integral of p dV of both): a 1 % work
error weighs like a 1 % RMS pressure error over the whole trace. Without it the fit matched the pressure
to 0.45 % RMS but the IMEP only to +6 % (the low-pressure parts of the strokes carry much of the work but
little of the RMSE: docs/notes/engine_cycle.md). Solver: the project's
Levenberg-Marquardt (:func:`jturbo.fitting.levenberg_marquardt.lm_solve`, initial damping tau = 1e-3,
Nielsen's value: cautious first steps), Jacobian by forward mode
through the whole jit-compiled cycle. Standard errors: Gauss-Newton covariance s^2 (J^T J)^-1
(:func:`jturbo.fitting.covariance.covariance_from_jacobian`) of the physical parameters (the z-Jacobian's
columns divided by d phys/d z); when that Jacobian is rank-deficient because a bounded constant sits on its
bound, that constant gets no standard error and the others' are conditional on it.

Acceptance metrics (:func:`trace_metrics`, numpy, evaluated identically on the measured and predicted
traces): pressure RMSE, p_max, gross closed-cycle IMEP (the integral of p dV from IVC to EVO / V_d) and
CA50 from the apparent heat release (spec 04 §4.2, gamma = 1.35, Savitzky-Golay smoothed) of each trace,
so that the comparison of CA50 is like with like (the model's chemical CA50 is a different quantity).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.combustion import geometry as geo
from jturbo.combustion.heat_release import pv_work
from jturbo.engine import submodels as sm
from jturbo.engine.cycle import CycleResult, simulate_cycle
from jturbo.engine.inputs import CalibrationConstants, CycleConfig, EngineSpec, InjectionPattern, OperatingPoint
from jturbo.errors import FitError
from jturbo.fitting import termination
from jturbo.fitting.covariance import covariance_from_jacobian
from jturbo.fitting.levenberg_marquardt import LMOptions, lm_solve

#: names of the fitted parameters in the physical space, in the order of z
PARAMETERS = ("soi_deg", "C4", "heat_transfer_scale", "C_mix", "p_ivc_bar", "pegging_offset_bar")
#: physical range of the positive constants (log-space box, sigmoid transform); None = unbounded
BOUNDS = {"C_a": (0.2, 5.0), "C4": (1e-3, 1.0), "C2": (0.3, 3.0), "heat_transfer_scale": (0.2, 3.0),
          "C_mix": (0.01, 100.0)}
_LOG = (False, True, True, True, True, False)
_LO = np.array([BOUNDS.get(n, (1.0, 1.0))[0] for n in PARAMETERS])
_HI = np.array([BOUNDS.get(n, (1.0, 1.0))[1] for n in PARAMETERS])
_BOX = np.array([n in BOUNDS for n in PARAMETERS])
I_SOI, I_PIVC, I_PEG = 0, 4, 5
#: start value of C_mix (the cycle's default 0 means off, which has no logarithm): one exchange per k/eps
C_MIX_START = 1.0


class CalibrationTarget(NamedTuple):
    """Measured samples on the fit window: crank angle [deg], pressure as measured [Pa] (offset unknown),
    and the pressure scale of the residual [Pa] (the measured peak)."""

    theta_deg: jnp.ndarray
    p_meas_Pa: jnp.ndarray
    p_scale_Pa: jnp.ndarray


class CalibrationResult(NamedTuple):
    """Outcome of :func:`calibrate`. ``params``/``std``: physical values and standard errors (dicts keyed by
    :data:`PARAMETERS`); ``calib``, ``op``, ``injection``: the fitted inputs; ``cycle``: the cycle at the
    optimum; ``p_meas_pegged_Pa``: the measured samples plus the fitted offset; ``metrics``:
    :func:`compare_traces` of the fit."""

    converged: bool
    termination: str
    message: str
    n_steps: int
    params: dict
    std: dict
    z: np.ndarray
    calib: CalibrationConstants
    op: OperatingPoint
    injection: InjectionPattern
    cycle: CycleResult
    theta_meas_deg: np.ndarray
    p_meas_pegged_Pa: np.ndarray
    metrics: dict


def to_physical(z):
    """z -> physical parameter vector (module docstring): ``lo (hi/lo)^sigmoid(z)`` for the bounded constants,
    ``exp(z)`` for p_IVC, z for SOI and the pegging offset."""
    box = _LO * (_HI / _LO) ** jax.nn.sigmoid(z)
    return jnp.where(_BOX, box, jnp.where(jnp.asarray(_LOG), jnp.exp(z), z))


def physical_derivative(z):
    """d phys / d z per component (for the standard errors)."""
    s = jax.nn.sigmoid(z)
    return jnp.where(_BOX, to_physical(z) * np.log(_HI / _LO) * s * (1.0 - s),
                     jnp.where(jnp.asarray(_LOG), jnp.exp(z), 1.0))


def to_z(phys):
    """Inverse of :func:`to_physical` (bounded values are first moved 0.1 % inside their range)."""
    phys = jnp.asarray(phys, float)
    f = jnp.log(jnp.clip(phys, _LO * 1.001, _HI / 1.001) / _LO) / np.log(_HI / _LO)
    box = jnp.log(f / (1.0 - f))
    return jnp.where(_BOX, box, jnp.where(jnp.asarray(_LOG), jnp.log(jnp.where(jnp.asarray(_LOG), phys, 1.0)), phys))


def apply_parameters(z, calib: CalibrationConstants, op: OperatingPoint, inj: InjectionPattern):
    """The cycle inputs with the fitted parameters z put in (the main pulse is pulse 0)."""
    soi, C4, hs, C_mix, p_ivc_bar, _ = to_physical(z)
    calib = calib._replace(C4=C4, heat_transfer_scale=hs, C_mix=C_mix)
    op = op._replace(p_ivc_Pa=p_ivc_bar * 1e5)
    inj = inj._replace(soi_deg=jnp.asarray(inj.soi_deg, float).at[0].set(soi))
    return calib, op, inj


def pressure_residual(z, args, cfg: CycleConfig = CycleConfig(n_pulses=1)):
    """Scaled pressure residual and the work row (module docstring); ``args = (engine, calib, op, inj, target)``."""
    engine, calib, op, inj, target = args
    c, o, i = apply_parameters(z, calib, op, inj)
    r = simulate_cycle(engine, c, o, i, cfg)
    p_model = jnp.interp(target.theta_deg, r.theta_deg, r.p_Pa)
    p_meas = target.p_meas_Pa + z[I_PEG] * 1e5
    r_p = (p_model - p_meas) / target.p_scale_Pa
    V = geo.volume(target.theta_deg, engine.geometry)
    w_model, w_meas = pv_work(p_model, V), pv_work(p_meas, V)
    r_w = jnp.sqrt(r_p.shape[0]) * (w_model - w_meas) / jnp.abs(w_meas)
    return jnp.concatenate([r_p, r_w[None]])


@partial(jax.jit, static_argnames=("cfg",))
def _fit(z0, engine, calib, op, inj, target, cfg, max_steps):
    args = (engine, calib, op, inj, target)
    fun = partial(pressure_residual, cfg=cfg)
    st = lm_solve(fun, z0, args, LMOptions(max_steps=max_steps, tau=1e-3, rtol=1e-6, atol=1e-8, gtol=1e-6))
    J, r = jax.jacfwd(lambda z: (fun(z, args),) * 2, has_aux=True)(st.x)
    return st, r, J


# ----------------------------------------------------------------------------- start values


def start_values(theta_deg, p_meas_Pa, engine: EngineSpec, calib: CalibrationConstants, op: OperatingPoint):
    """Start vector z0 from the trace alone (no hand values): pegging offset and p_IVC from polytropic
    pegging (n = 1.35, -100...-60 deg, :func:`jturbo.combustion.pegging.peg_polytropic`); SOI = CA5 of the
    apparent heat release (taken as the start of combustion) minus the Watson delay (2.15) at the pegged pressure and the
    mean gas temperature there, minus the hydraulic delay (2.3); C_mix at ``calib.C_mix`` or :data:`C_MIX_START` when that is 0; the rest at ``calib``'s values."""
    from jturbo.combustion import geometry as geo
    from jturbo.combustion.pegging import peg_polytropic

    g = engine.geometry
    th, p = np.asarray(theta_deg, float), np.asarray(p_meas_Pa, float)
    peg = peg_polytropic(th, p, g, n=1.35).offset_Pa
    pp = p + peg
    p_ivc = float(np.interp(op.theta_ivc_deg, th, pp))
    met = trace_metrics(th, pp, g, op.theta_ivc_deg, op.theta_evo_deg)
    soc = met["ca05_deg"]
    V = np.asarray(geo.volume(np.array([op.theta_ivc_deg, soc]), g))
    p_soc = float(np.interp(soc, th, pp))
    T_soc = op.T_ivc_K * p_soc * V[1] / (p_ivc * V[0])
    delay_deg = float(sm.ignition_delay_s(p_soc, T_soc, calib.A_id)) * 6.0 * op.speed_rpm
    soi = soc - delay_deg - 6.0 * op.speed_rpm * float(calib.C1)
    C_mix = float(calib.C_mix) if float(calib.C_mix) > 0 else C_MIX_START
    phys = np.array([soi, calib.C4, calib.heat_transfer_scale, C_mix, p_ivc / 1e5, peg / 1e5], float)
    return np.asarray(to_z(phys))


# ----------------------------------------------------------------------------- metrics (numpy)


def trace_metrics(theta_deg, p_Pa, geometry, theta_ivc_deg, theta_evo_deg) -> dict:
    """p_max [Pa] and its angle, closed-cycle gross IMEP [Pa] (trapezoidal integral of p dV from IVC to EVO /
    V_d) and CA5/10/50/90 [deg] of the apparent heat release (gamma 1.35, spec 04 §4.2)
    of one trace on a uniform grid, restricted to IVC...EVO."""
    from jturbo.combustion import geometry as geo
    from jturbo.combustion import heat_release as hr

    th, p = np.asarray(theta_deg, float), np.asarray(p_Pa, float)
    m = (th >= theta_ivc_deg - 1e-9) & (th <= theta_evo_deg + 1e-9)
    th, p = th[m], p[m]
    V = np.asarray(geo.volume(th, geometry))
    imep = float(np.trapezoid(p, V)) / float(geometry.displacement_m3)
    q, _, _ = hr.apparent_heat_release_rate(th, p, geometry, gamma=hr.DEFAULT_GAMMA)
    Q = hr.cumulative_trapezoid(np.asarray(q), th)
    xb, soc, _ = hr.burned_fraction(th, Q, hrr=np.asarray(q), search_deg=(-60.0, min(theta_evo_deg, 120.0)))
    ang = hr.burn_angles(th, xb, fractions=(0.05, 0.1, 0.5, 0.9))
    i = int(np.argmax(p))
    return {"p_max_Pa": float(p[i]), "p_max_deg": float(th[i]), "imep_Pa": imep, "ca10_deg": ang["CA10"],
            "ca50_deg": ang["CA50"], "ca90_deg": ang["CA90"], "ca05_deg": ang["CA5"]}


def compare_traces(theta_deg, p_meas_Pa, p_model_Pa, geometry, theta_ivc_deg, theta_evo_deg) -> dict:
    """Acceptance numbers of a predicted trace against a (pegged) measured one on the same samples:
    RMSE [kPa and % of the measured p_max], p_max, IMEP and CA50 errors (model - measured)."""
    a = trace_metrics(theta_deg, p_meas_Pa, geometry, theta_ivc_deg, theta_evo_deg)
    b = trace_metrics(theta_deg, p_model_Pa, geometry, theta_ivc_deg, theta_evo_deg)
    th = np.asarray(theta_deg, float)
    m = (th >= theta_ivc_deg - 1e-9) & (th <= theta_evo_deg + 1e-9)
    rmse = float(np.sqrt(np.mean((np.asarray(p_model_Pa)[m] - np.asarray(p_meas_Pa)[m]) ** 2)))
    return {"pressure_rmse_kPa": rmse / 1e3, "pressure_rmse_pct_pmax": 100.0 * rmse / a["p_max_Pa"],
            "p_max_error_pct": 100.0 * (b["p_max_Pa"] / a["p_max_Pa"] - 1.0),
            "p_max_deg_error": b["p_max_deg"] - a["p_max_deg"],
            "ca50_error_deg": b["ca50_deg"] - a["ca50_deg"],
            "imep_error_pct": 100.0 * (b["imep_Pa"] / a["imep_Pa"] - 1.0),
            "measured": a, "predicted": b}


# ----------------------------------------------------------------------------- driver


def calibrate(engine: EngineSpec, calib: CalibrationConstants, op: OperatingPoint, injection: InjectionPattern,
              theta_deg, p_meas_Pa, cfg: CycleConfig = CycleConfig(n_pulses=1), *, z0=None,
              max_steps: int = 30) -> CalibrationResult:
    """Fit :data:`PARAMETERS` to a measured trace (module docstring) and return a :class:`CalibrationResult`.

    ``theta_deg``/``p_meas_Pa``: the measured single cycle (pressure as measured, any offset); samples
    between IVC and EVO of ``op`` are used. ``injection``: pulse 0 is the main pulse whose SOI is fitted
    (its volume is kept). ``z0``: start vector (default :func:`start_values`). Raises
    :class:`~jturbo.errors.FitError` when the residual is not finite at the start or the fit ends with
    non-finite values; a fit that stops at ``max_steps`` returns ``converged=False``.
    """
    th, p = np.asarray(theta_deg, float), np.asarray(p_meas_Pa, float)
    m = (th > op.theta_ivc_deg) & (th < op.theta_evo_deg)
    if m.sum() < 20:
        raise FitError(f"calibration: only {int(m.sum())} trace samples lie between IVC ({op.theta_ivc_deg} deg) "
                       f"and EVO ({op.theta_evo_deg} deg); at least 20 are needed")
    if z0 is None:
        z0 = start_values(th, p, engine, calib, op)
    z0 = jnp.asarray(z0, float)
    target = CalibrationTarget(jnp.asarray(th[m]), jnp.asarray(p[m]), jnp.asarray(float(np.max(p[m]))))
    st, r, J = _fit(z0, engine, calib, op, injection, target, cfg, max_steps)
    code = int(st.termination_code)
    if code == termination.NONFINITE or not np.all(np.isfinite(np.asarray(r))):
        raise FitError(f"calibration failed: {termination.MESSAGES[termination.NONFINITE]}")
    z = np.asarray(st.x)
    phys = np.asarray(to_physical(z))
    # Gauss-Newton covariance of the physical parameters: Jacobian columns divided by d phys / d z
    Jp = J / physical_derivative(jnp.asarray(z))[None, :]
    std = np.asarray(covariance_from_jacobian(Jp, st.cost, r.shape[0]).std)
    at_bound = _BOX & (np.abs(np.asarray(jax.nn.sigmoid(jnp.asarray(z))) - 0.5) > 0.5 - 1e-3)
    if not np.all(np.isfinite(std)) and at_bound.any() and not at_bound.all():
        # rank-deficient: a constant saturated on its bound (sigmoid(z) within 1e-3 of 0 or 1; e.g. C4 at 1e-3,
        # where the turbulent time no longer matters) carries no information. Its standard error is None, the
        # others' are conditional on it (Jacobian without its column).
        keep = ~at_bound
        std = np.full(len(PARAMETERS), np.nan)
        std[keep] = np.asarray(covariance_from_jacobian(Jp[:, keep], st.cost, r.shape[0]).std)
    c, o, i = apply_parameters(jnp.asarray(z), calib, op, injection)
    res = simulate_cycle(engine, c, o, i, cfg)
    p_peg = p + z[I_PEG] * 1e5
    p_model = np.interp(th, np.asarray(res.theta_deg), np.asarray(res.p_Pa))
    metrics = compare_traces(th[m], p_peg[m], p_model[m], engine.geometry, op.theta_ivc_deg, op.theta_evo_deg)
    return CalibrationResult(bool(st.converged), termination.name(code), termination.MESSAGES[code], int(st.n_steps),
                             dict(zip(PARAMETERS, map(float, phys))),
                             dict(zip(PARAMETERS, (float(s) if np.isfinite(s) else None for s in std))), z, c, o, i,
                             res, th, p_peg, metrics)
