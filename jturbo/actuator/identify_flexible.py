"""Identification of the *flexible* actuator model, meant for hardware whose laws we do not know (issue 27).

What the spec-05 model lacks, found on two independent test plants (``tests/actuator/actuator_test_plants.py``:
exponential and power-law pressure-converter characteristics with a dead zone, square-root and
decreasing valve-area laws, two-rate and exponentially stiffening springs, a rolling diaphragm, a
rotary-vane pump whose flow falls with the vacuum, LuGre friction) and what was chosen:

- **Valve and spring laws as monotone splines** (:func:`jturbo.actuator.wastegate.monotone_spline`,
  6 knots each): ``p_PWM(u) = ppwm_0 - G(u)`` decreasing and ``F_spring(x) = f0 + G(x)`` increasing
  (stiffness >= 0 everywhere), monotone by sign constraints on the knot slopes (softplus transforms), and
  ``CdA(u)`` a positive piecewise-linear function. The cubic (4.10) cannot follow a dead zone or an
  exponential saturation (up to 3 kPa of static error, i.e. 0.5-1 mm of position), a quadratic spring
  not a two-rate one; a higher-order polynomial would, but oscillates between the few steady levels an
  experiment visits, while a C1 quadratic spline with non-negative slopes cannot.
- **Pump flow depending on tank pressure** (``pump_slope``): displacement pumps lose flow as the vacuum
  deepens; a constant flow misplaces the pump's switch-off times and so the whole tank trace.
- **Separate, then joint**: the static laws have their own information (the constant-input holds and the
  quasi-static parts of the slow ramp), so they are *started* by a linear non-negative least-squares
  fit (:func:`flexible_start`, each point a steady chamber pressure or force balance), the pump and leaks
  from the tank trace (:func:`jturbo.actuator.identify.tank_start`); but everything is then refined
  *jointly* through the ODE because the dynamics bias the quasi-static points (ramp lag, unknown
  friction) and the chamber pressure's dynamics depend on the valve area as well as on the static law.
- **Multistart** over the dynamic parameters that the holds do not show (valve area scale, regulation
  band, damping): ``n_starts`` deterministic starts (x1, x0.4, x2.5 ...) are run for a few
  Levenberg-Marquardt steps each (one compiled solver), the cheapest continues to convergence.
- **Noise weighting**: residuals are divided by each channel's noise level estimated from the data
  (:func:`jturbo.actuator.adequacy.noise_level`), so the cost is a log-likelihood and no channel
  dominates by its units.
- **Speed**: the fit runs on windows of the experiments simulated side by side, with decimated residuals
  (:mod:`jturbo.actuator.segments`); the result is judged by the *free-run* simulation of the whole
  experiments against the noise (:func:`evaluate_free_run`, :mod:`jturbo.actuator.adequacy`).

Dahl friction is not part of the flexible model (the hysteresis test of
:func:`jturbo.actuator.identify.hysteresis_test` is built on the spec-05 parameter set).
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.actuator.adequacy import Adequacy, adequacy_verdict, noise_level
from jturbo.actuator.reference import REFERENCE_CONSTANTS
from jturbo.actuator.segments import windowed_dataset
from jturbo.actuator.wastegate import (
    FLEX_PARAMS,
    PARAM_UNITS,
    SPLINE_KNOTS,
    ActuatorConstants,
    SolverOptions,
    monotone_spline,
)
from jturbo.errors import FitError

#: positive (softplus-transformed) parameters of the flexible model
FLEX_POSITIVE = frozenset([f"cda_n{k}" for k in range(SPLINE_KNOTS)] + [f"ppwm_s{k}" for k in range(SPLINE_KNOTS)]
                          + [f"spring_s{k}" for k in range(SPLINE_KNOTS)]
                          + ["dp_reg", "leak_amb_act", "leak_act_tank", "leak_amb_tank", "pump_flow", "damping"])
#: integration of the flexible fit: Bosh3 at constant 2 ms steps (capped by
#: :func:`jturbo.actuator.wastegate.stable_dtmax`). At these steps the stiff rod/end-stop modes, not the
#: accuracy, limit an explicit solver, so a 3-stage method at the stability limit does the work of the
#: adaptive 7-stage Tsit5 at 2.7 x less cost per Jacobian; the cost of a fit differs from Tsit5's
#: (rtol 1e-6) by 6e-5 relative (measured on plant B, docs/notes/2026-12-22-actuator-flexible.md)
FLEX_OPTIONS = SolverOptions(solver="bosh3", fixed_step=0.002)
#: (valve-area scale, regulation-band scale, damping scale) of the multistart starts, in order
START_SCALES = ((1.0, 1.0, 1.0), (0.4, 1.5, 0.5), (2.5, 0.6, 2.0), (1.0, 0.4, 1.0), (0.6, 2.5, 1.5))


def _basis(xi, lo, hi):
    """(n, K+1) columns ``G_k(xi)`` of :func:`monotone_spline` for unit knot slopes."""
    eye = np.eye(SPLINE_KNOTS)
    return np.stack([np.asarray(monotone_spline(np.asarray(xi, float), lo, hi, list(e))) for e in eye], axis=1)


def _nnls_ridge(A, b, free_cols=(), lam=1e-3, smooth=slice(None)):
    """min |A c - b|^2 + lam |D2 c_smooth|^2 with c >= 0 except ``free_cols`` (split into +/- parts)."""
    from scipy.optimize import nnls

    n = A.shape[1]
    cols = [A] + [-A[:, [j]] for j in free_cols]
    M = np.concatenate(cols, axis=1)
    idx = np.arange(n)[smooth]
    D = np.zeros((max(idx.size - 2, 0), M.shape[1]))
    for r in range(D.shape[0]):
        D[r, idx[r]], D[r, idx[r + 1]], D[r, idx[r + 2]] = 1.0, -2.0, 1.0
    scale = max(float(np.linalg.norm(A)), 1e-12)
    M2 = np.concatenate([M, np.sqrt(lam) * scale * D])
    b2 = np.concatenate([b, np.zeros(D.shape[0])])
    c, _ = nnls(M2, b2, maxiter=50 * M2.shape[1])
    out = c[:n].copy()
    for k, j in enumerate(free_cols):
        out[j] -= c[n + k]
    return out


def quasi_steady_points(series, *, consts: ActuatorConstants = REFERENCE_CONSTANTS, block_s: float = 0.1,
                        history_s: float = 0.3, du_block: float = 0.03, du_history: float = 0.08):
    """(u, p_act [kPa], x [mm], p_amb [Pa]) block means where the duty has (nearly) settled: the last
    ``block_s`` varies by < ``du_block`` and the ``history_s`` before it by < ``du_history`` (holds and
    the slow parts of a ramp)."""
    out = []
    for ts in series:
        if "p_actuator_Pa" not in ts:
            continue
        t = np.asarray(ts.time_s, float)
        dt = float(np.median(np.diff(t)))
        u = np.clip(np.asarray(ts["supply_voltage_V"]) / consts.voltage_ref_V * np.asarray(ts["pwm_pct"]) / 100.0,
                    0, 1)
        nb = max(2, int(round(block_s / dt)))
        nh = max(1, int(round(history_s / dt)))
        pa = np.asarray(ts["p_actuator_Pa"], float) * 1e-3
        x = np.asarray(ts["position_mm"], float) if "position_mm" in ts else np.full(t.size, np.nan)
        pamb = (np.asarray(ts["p_ambient_Pa"], float) if "p_ambient_Pa" in ts
                else np.full(t.size, consts.p_ambient_default_Pa))
        for a in range(nh, t.size - nb + 1, nb):
            b = a + nb
            if np.ptp(u[a:b]) < du_block and np.ptp(u[a - nh:b]) < du_history:
                out.append((u[a:b].mean(), pa[a:b].mean(), x[a:b].mean(), pamb[a:b].mean()))
    return np.asarray(out).reshape(-1, 4)


def flexible_start(series, *, consts: ActuatorConstants = REFERENCE_CONSTANTS) -> dict:
    """Data-driven starting values of the flexible model (see the module docstring).

    ``p_PWM`` spline from quasi-steady (u, p_act) points below ambient, spring spline from (x, pressure
    force) points inside the stroke (both non-negative least squares with a small second-difference
    penalty on the knot slopes), pump and leaks from the tank trace; valve areas 1 mm^2, band 3 kPa,
    damping 80 N s/m (varied by the multistart).
    """
    from jturbo.actuator.identify import GENERIC_START, tank_start

    p = {f"cda_n{k}": 1.0 for k in range(SPLINE_KNOTS)}
    p.update({"ppwm_0": 100.0, **{f"ppwm_s{k}": 40.0 for k in range(SPLINE_KNOTS)}})
    p.update({"spring_f0": GENERIC_START["spring_f0"], **{f"spring_s{k}": 8.0 for k in range(SPLINE_KNOTS)}})
    p.update({k: GENERIC_START[k] for k in ("dp_reg", "leak_amb_act", "leak_act_tank", "leak_amb_tank",
                                            "pump_flow", "damping")})
    p["dp_reg"] = 3.0
    p["pump_slope"] = 0.0
    p.update(tank_start(series, consts=consts))
    sp = quasi_steady_points(series, consts=consts)
    if sp.shape[0] >= 4:
        below = sp[:, 1] < sp[:, 3] * 1e-3 - 1.0
        if below.sum() >= 4 and np.ptp(sp[below, 0]) > 0.2:
            A = np.concatenate([np.ones((below.sum(), 1)), -_basis(sp[below, 0], 0.0, 1.0)], axis=1)
            c = _nnls_ridge(A, sp[below, 1], smooth=slice(1, None))
            p["ppwm_0"] = float(c[0])
            p.update({f"ppwm_s{k}": float(max(c[k + 1], 0.5)) for k in range(SPLINE_KNOTS)})
        x = sp[:, 2]
        inside = np.isfinite(x) & (x > 0.2) & (x < consts.stroke_mm - 0.2)
        if inside.sum() >= 4 and np.ptp(x[inside]) > 1.0:
            force = (sp[inside, 3] - sp[inside, 1] * 1e3) * consts.membrane_area_m2
            A = np.concatenate([np.ones((inside.sum(), 1)), _basis(x[inside], 0.0, consts.stroke_mm)], axis=1)
            c = _nnls_ridge(A, force, free_cols=(0,), smooth=slice(1, None))
            p["spring_f0"] = float(c[0])
            p.update({f"spring_s{k}": float(max(c[k + 1], 0.2)) for k in range(SPLINE_KNOTS)})
    return p


def _transforms():
    from jturbo.fitting import Identity, Positive

    return {"model": {k: (Positive() if k in FLEX_POSITIVE else Identity()) for k in FLEX_PARAMS},
            "p_tank0": Positive()}


def _scaled_start(p0: dict, scales) -> dict:
    a, b, d = scales
    p = dict(p0)
    for k in range(SPLINE_KNOTS):
        p[f"cda_n{k}"] = p0[f"cda_n{k}"] * a
    p["dp_reg"] = p0["dp_reg"] * b
    p["damping"] = p0["damping"] * d
    return p


def _predict_dataset(params, p_tank0, data, consts, options):
    from jturbo.actuator.identify import simulate_dataset

    return simulate_dataset(params, p_tank0, data, consts=consts, dahl=False, options=options)


_predict_dataset_jit = jax.jit(_predict_dataset, static_argnames=("consts", "options"))


def evaluate_free_run(params: dict, series, *, output_step_s: float = 0.005,
                      consts: ActuatorConstants = REFERENCE_CONSTANTS, options: SolverOptions = SolverOptions(),
                      ratio_max: float = 3.0, dahl: bool = False) -> Adequacy:
    """Adequacy (:class:`jturbo.actuator.adequacy.Adequacy`) of ``params`` on the whole experiments.

    The model runs free from the start of each experiment (initial state as in
    :func:`jturbo.actuator.identify.prepare_dataset`, the tank at its first measured samples) over its
    whole length; its error at every ``output_step_s`` sample is compared with the noise level of each
    channel estimated from the full-rate data. Works for both the spec-05 and the flexible parameters.
    """
    from jturbo.actuator.identify import _SCALE, _STATE_KEYS, initial_tank_pressure, prepare_dataset, simulate_dataset

    data, _ = prepare_dataset(series, output_step_s=output_step_s, consts=consts)
    names = tuple(params)
    mp = {k: jnp.asarray(float(params[k])) for k in names}
    pt0 = initial_tank_pressure(data)
    if dahl:
        y = simulate_dataset(mp, pt0, data, consts=consts, dahl=True, options=options)
    else:
        y = _predict_dataset_jit(mp, pt0, data, consts, options)
    err = (np.asarray(y) - np.asarray(data.y_meas)) / np.asarray(_SCALE)  # channel units
    mask = np.asarray(data.mask)
    err = np.where(mask > 0, err, 0.0)
    if not np.all(np.isfinite(err)):
        raise FitError("the free-run simulation of the identified actuator model failed (non-finite states)")
    noise = {}
    for j, c in enumerate(_STATE_KEYS):
        lv = [noise_level(np.asarray(ts[c], float)) for ts in series if c in ts]
        if lv:
            noise[c] = float(np.sqrt(np.mean(np.square(lv))))
    return adequacy_verdict(err, mask, noise, _STATE_KEYS, ratio_max=ratio_max)


@dataclasses.dataclass
class FlexibleFit:
    """Result of :func:`identify_flexible` (plain data)."""

    params: dict
    param_std: dict  # NaN where the data do not determine a parameter (rank-deficient Jacobian)
    converged: bool
    termination: str
    cost: float
    n_residuals: int
    n_params: int
    adequacy: Adequacy
    start_costs: list  # cost of every multistart start after its probe steps
    best_start: int
    n_windows: int
    timings: dict  # wall seconds: prepare, multistart, refine, free_run, total; cpu_s: CPU seconds (all threads)
    start: dict
    model: str = "flexible"
    dahl: bool = False

    @property
    def rmse(self) -> dict:
        return dict(self.adequacy.rmse)

    def to_dict(self) -> dict:
        return {"model": self.model, "converged": bool(self.converged), "termination": self.termination,
                "dahl": False, "params": dict(self.params), "param_std": dict(self.param_std),
                "units": {k: PARAM_UNITS[k] for k in self.params}, "rmse": self.rmse, "cost": self.cost,
                "n_residuals": self.n_residuals, "n_params": self.n_params, "start_costs": list(self.start_costs),
                "best_start": self.best_start, "n_windows": self.n_windows, "timings": dict(self.timings),
                **self.adequacy.to_dict()}


def identify_flexible(series, *, window_s: float = 2.0, output_step_s: float = 0.005, n_starts: int = 2,
                      probe_steps: int = 3, max_steps: int = 100, consts: ActuatorConstants = REFERENCE_CONSTANTS,
                      options: SolverOptions = FLEX_OPTIONS, params0: dict | None = None, ratio_max: float = 3.0,
                      raise_on_failure: bool = False, progress=None) -> FlexibleFit:
    """Fit the flexible actuator model (module docstring) to the experiments ``series``.

    Windows of ``window_s`` (:mod:`jturbo.actuator.segments`), residuals every ``output_step_s`` after
    anti-alias filtering; ``n_starts`` multistart starts of ``probe_steps`` Levenberg-Marquardt steps,
    the best refined for up to ``max_steps``; the result judged on the free-run simulation
    (:func:`evaluate_free_run`). ``progress(message)`` is called at every stage (None: silent).
    """
    from jturbo.actuator.identify import _least_squares, make_residual

    say = progress if progress is not None else (lambda message: None)
    t_all = time.perf_counter()
    cpu_all = time.process_time()
    series = list(series)
    if not 1 <= n_starts <= len(START_SCALES):
        raise ValueError(f"n_starts must be between 1 and {len(START_SCALES)}, got {n_starts}")
    data, info, p_tank0 = windowed_dataset(series, window_s=window_s, output_step_s=output_step_s, consts=consts)
    p0 = flexible_start(series, consts=consts) if params0 is None else dict(params0)
    missing = [k for k in FLEX_PARAMS if k not in p0]
    if missing:
        raise ValueError(f"params0 lacks {', '.join(missing)}")
    t_prep = time.perf_counter() - t_all
    residual = make_residual(consts=consts, dahl=False, options=options)
    free = {"model": {k: True for k in FLEX_PARAMS}, "p_tank0": False}
    pt = jnp.asarray(p_tank0)
    n_res = int(np.asarray(data.mask).sum())
    say(f"flexible actuator model: {len(FLEX_PARAMS)} parameters, {len(series)} experiments cut into "
        f"{len(info.names)} windows of <= {window_s:g} s, {n_res} residuals")

    def run(start, steps):
        tree = {"model": {k: jnp.asarray(float(start[k])) for k in FLEX_PARAMS}, "p_tank0": pt}
        # rtol 1e-5 on the cost (~n/2 ~ 1e4 at the noise level: a change of ~0.1 in chi-square, far below
        # any statistical meaning); at 1e-6 plant B's fit crept on past 60 steps with no visible change
        return _least_squares(residual, tree, data, transform=_transforms(), free=free, max_steps=steps,
                              covariance=True, rtol=1e-5)

    t0 = time.perf_counter()
    probes = []
    if n_starts > 1:
        for j in range(n_starts):
            res = run(_scaled_start(p0, START_SCALES[j]), probe_steps)
            c = float(res.cost) if np.isfinite(float(res.cost)) else np.inf
            probes.append((c, res))
            say(f"multistart {j + 1}/{n_starts}: cost {c:.6g} after {int(res.n_steps)} steps "
                f"({time.perf_counter() - t0:.1f} s)")
        best = int(np.argmin([c for c, _ in probes]))
        start = {k: float(v) for k, v in probes[best][1].params["model"].items()}
    else:
        best, start = 0, p0
    t_multi = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = run(start, max_steps)
    say(f"refinement of start {best + 1}: {int(res.n_steps)} steps ({res.termination}), cost {float(res.cost):.6g} "
        f"({time.perf_counter() - t0:.1f} s)")
    t_ref = time.perf_counter() - t0
    params = {k: float(v) for k, v in res.params["model"].items()}
    t0 = time.perf_counter()
    say("free-run simulation of the whole experiments, residuals against the estimated noise")
    adequacy = evaluate_free_run(params, series, output_step_s=output_step_s, consts=consts, options=options,
                                 ratio_max=ratio_max)
    t_free = time.perf_counter() - t0
    converged = bool(res.converged) and np.isfinite(float(res.cost))
    std_tree = res.param_std["model"] if res.param_std is not None else {}
    param_std = {k: float(np.asarray(std_tree.get(k, np.nan))) for k in FLEX_PARAMS}
    timings = {"prepare_s": t_prep, "multistart_s": t_multi, "refine_s": t_ref, "free_run_s": t_free,
               "total_s": time.perf_counter() - t_all, "cpu_s": time.process_time() - cpu_all}
    say(f"identification done in {timings['total_s']:.1f} s: converged={converged}, adequate={adequacy.adequate}")
    if raise_on_failure and not converged:
        raise FitError(f"flexible actuator identification did not converge ({res.termination}: {res.message})")
    return FlexibleFit(params=params, param_std=param_std, converged=converged, termination=str(res.termination),
                       cost=float(res.cost), n_residuals=n_res, n_params=len(FLEX_PARAMS), adequacy=adequacy,
                       start_costs=[c for c, _ in probes], best_start=best, n_windows=len(info.names),
                       timings=timings, start=dict(p0))
