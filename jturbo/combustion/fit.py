"""Wiebe identification by least squares (spec 04 §4.3 step 1) with :mod:`jturbo.fitting`.

Three targets:

* :func:`fit_burned_fraction` - a single or double Wiebe to a burned-fraction curve x(theta)
  (residual x_W(theta) - x).
* :func:`fit_heat_release_rate` - Q_tot * dx_W/dtheta to an apparent heat-release rate (the thesis'
  choice: "comparing predicted and apparent heat release rate"); residual scaled by max |dQ/dtheta|.
* :func:`fit_pressure` - through the single-zone model (:mod:`jturbo.combustion.single_zone`) to the
  measured pressure itself, optionally estimating at the same time the pegging offset, the TDC offset
  and the effective compression ratio (plus Q_tot and the pressure at the window start); residual in
  bar. No differentiation of the measured signal is needed.

Constraints are transforms, not clipping (see :data:`WIEBE_TRANSFORMS`): durations > 0, form exponents
in (0.3, 12), the double-Wiebe ordering (delay >= 0, extra >= 0) and beta in (0, 1); compression ratio
in (4, 40), gamma in (1.2, 1.45), TDC offset in (-6, 6) deg. The Wiebe efficiency a is held at ln 1000
(a and the duration are not separately identifiable, see :mod:`jturbo.combustion.wiebe`).

Starts are deterministic: a single Wiebe is put through CA10/CA50/CA90 of the apparent heat release
(:func:`~jturbo.combustion.wiebe.single_from_burn_angles`); the double Wiebe starts from the HRR curve
itself (:func:`double_from_rate`) and from the single Wiebe with a few fixed splits (premixed fraction,
premixed duration). For the pressure target all starts run as one vmapped batch
(:func:`jturbo.fitting.fit_batch`) for a short budget, then the two best and deterministic variants of
them run to convergence in a second batch of the same size (same compiled kernel); the lowest cost
wins. No stochastic search is used. Many traces are fitted as vmapped batches by
:func:`fit_pressure_batch` (ragged windows padded and masked) and :func:`fit_burned_fraction_batch`.

Known limitation: the double-Wiebe pressure fit is multimodal in the burn *shape* (n, split, delay);
the deterministic starts find the global optimum on the real traces tested, but a synthetic case was
seen to stop in a nearby local minimum at 1.3 x the noise RMSE (compression ratio, heat and start of
combustion still recovered).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.combustion import heat_release as hr
from jturbo.combustion.single_zone import (DEFAULT_OVERSAMPLE, DEFAULT_PICARD, SingleZoneInputs, SingleZoneParams,
                                           predict_measured, simulate_cycle)
from jturbo.combustion.wiebe import (A_DEFAULT, DoubleWiebe, SingleWiebe, burn_rate, burned_fraction,
                                     single_from_burn_angles)
from jturbo.errors import FitError, JturboError
from jturbo.fitting import FitResult, Identity, Interval, Positive, SolverOptions, fit_batch
from jturbo.traces import PressureTrace

MODELS = ("single", "double")
TARGETS = ("burned", "hrr", "pressure")

N_BOUNDS = (0.3, 12.0)
CR_BOUNDS = (4.0, 40.0)
GAMMA_BOUNDS = (1.2, 1.45)
TDC_BOUNDS = (-6.0, 6.0)
DEFAULT_T_START_K = 320.0
DEFAULT_T_WALL_K = 450.0
DEFAULT_GAMMA = 1.35
#: deterministic double-Wiebe starts: (premixed fraction, premixed duration / single duration)
DOUBLE_STARTS = ((0.3, 0.25), (0.5, 0.35), (0.15, 0.15))

WIEBE_TRANSFORMS = {
    "single": SingleWiebe(Identity(), Positive(0.1), Interval(*N_BOUNDS), Positive(0.0)),
    "double": DoubleWiebe(Identity(), Positive(0.0), Positive(0.1), Positive(0.0), Interval(*N_BOUNDS),
                          Interval(*N_BOUNDS), Interval(0.0, 1.0), Positive(0.0)),
}


def _check_model(model: str) -> str:
    if model not in MODELS:
        raise JturboError(f"Wiebe model must be one of {MODELS}, got {model!r}")
    return model


def _wiebe_free(model: str, fit_a: bool):
    if model == "single":
        return SingleWiebe(True, True, True, fit_a)
    return DoubleWiebe(True, True, True, True, True, True, True, fit_a)


def double_from_single(w: SingleWiebe, beta: float = 0.3, ratio: float = 0.25) -> DoubleWiebe:
    """A double Wiebe start from a single one: premixed fraction ``beta`` lasting ``ratio`` of its duration,
    diffusion starting a tenth of the duration later and lasting the full duration."""
    dp = max(ratio * w.duration, 1.0)
    dd = max(w.duration, dp * 1.05)
    return DoubleWiebe(w.theta_s, 0.1 * w.duration, dp, dd - dp, 2.0, max(w.n, 1.0), beta, w.a)


def _interior(x, lo, hi, margin=1e-3):
    return float(np.clip(x, lo + margin * (hi - lo), hi - margin * (hi - lo)))


def _sanitize_wiebe(w):
    if isinstance(w, SingleWiebe):
        return w._replace(n=_interior(w.n, *N_BOUNDS), duration=max(w.duration, 0.5))
    return w._replace(n_p=_interior(w.n_p, *N_BOUNDS), n_d=_interior(w.n_d, *N_BOUNDS),
                      beta=_interior(w.beta, 0.0, 1.0), delay=max(w.delay, 1e-3), extra=max(w.extra, 1e-3),
                      duration_p=max(w.duration_p, 0.5))


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x, float) for x in xs]), *trees)


def _best_of(batched: FitResult) -> tuple[int, FitResult]:
    costs = np.where(np.isfinite(np.asarray(batched.cost)), np.asarray(batched.cost), np.inf)
    i = int(np.argmin(costs))
    return i, batched[i]


# --- burned fraction and heat-release-rate targets ---------------------------------------------------------


class CurveData(NamedTuple):
    theta: jax.Array
    y: jax.Array
    scale: float


def _burned_residual(params, data: CurveData):
    return (burned_fraction(params, data.theta) - data.y) / data.scale


def _hrr_residual(params, data: CurveData):
    wiebe, q = params
    return (q * burn_rate(wiebe, data.theta) - data.y) / data.scale


@dataclass
class WiebeCurveFit:
    """A Wiebe fitted to a burned-fraction or heat-release-rate curve."""

    model: str
    target: str
    wiebe: SingleWiebe | DoubleWiebe
    q_total_J: float | None
    rmse: float                 # in the target's unit (fraction, or J/deg)
    r2: float
    fit: FitResult
    theta_deg: np.ndarray
    y: np.ndarray
    y_fit: np.ndarray

    def to_dict(self) -> dict:
        return {"model": self.model, "target": self.target, "params": wiebe_to_dict(self.wiebe),
                "q_total_J": self.q_total_J, "rmse": self.rmse, "r2": self.r2, "converged": bool(self.fit.converged),
                "n_steps": int(self.fit.n_steps)}


def _window(theta, y, window):
    th, yy = np.asarray(theta, float), np.asarray(y, float)
    if window is not None:
        m = (th >= window[0]) & (th <= window[1])
        th, yy = th[m], yy[m]
    if th.size < 8:
        raise JturboError(f"the fit window holds {th.size} samples; need at least 8")
    return th, yy


def _r2(y, yhat):
    y = np.asarray(y)
    return float(1.0 - np.sum((y - yhat) ** 2) / np.sum((y - y.mean()) ** 2))


def _single_start_from_curve(th, x):
    ca = hr.burn_angles(th, x)
    return single_from_burn_angles(ca["CA10"], ca["CA50"], ca["CA90"])


def fit_burned_fraction(theta_deg, xb, *, model: str = "single", window=None, fit_a: bool = False,
                        max_steps: int = 300, progress=None) -> WiebeCurveFit:
    """Least-squares Wiebe fit to a burned-fraction curve (deterministic starts, module docstring).

    ``progress(message)``: called before and after the (single) solve, with the best cost; None: silent.
    """
    _check_model(model)
    say = progress if progress is not None else (lambda message: None)
    th, x = _window(theta_deg, xb, window)
    w0 = _single_start_from_curve(th, x)
    data = CurveData(jnp.asarray(th), jnp.asarray(x), 1.0)
    starts = [w0] if model == "single" else [_sanitize_wiebe(double_from_single(w0, b, r)) for b, r in DOUBLE_STARTS]
    say(f"fit stage 1/1: {len(starts)} start(s), up to {max_steps} LM steps")
    t0 = time.perf_counter()
    res = fit_batch(_burned_residual, _stack(starts), data, data_in_axes=None, transform=WIEBE_TRANSFORMS[model],
                    free=_wiebe_free(model, fit_a), options=SolverOptions(max_steps=max_steps))
    _, best = _best_of(res)
    say(f"fit stage 1/1 done in {time.perf_counter() - t0:.1f} s: best cost {float(best.cost):.4g} "
        f"(burned-fraction RMSE {np.sqrt(2.0 * float(best.cost) / th.size):.3g})")
    w = type(starts[0])(*[float(v) for v in best.params])
    yfit = np.asarray(burned_fraction(w, th))
    return WiebeCurveFit(model, "burned", w, None, float(np.sqrt(np.mean((yfit - x) ** 2))), _r2(x, yfit), best,
                         th, x, yfit)


def fit_burned_fraction_batch(thetas, xbs, *, model: str = "single", fit_a: bool = False, max_steps: int = 300,
                              start_index: int = 0):
    """Wiebe fits of many burned-fraction curves as ONE vmapped batch (ragged curves padded and masked).

    Returns (list of Wiebe parameter sets, batched FitResult, list of dicts with rmse and r2).
    """
    _check_model(model)
    curves = [(np.asarray(t, float), np.asarray(x, float)) for t, x in zip(thetas, xbs)]
    n = max(t.size for t, _ in curves)
    starts, data_list = [], []
    W = np.zeros((len(curves), n))
    for k, (t, x) in enumerate(curves):
        w0 = _single_start_from_curve(t, x)
        starts.append(w0 if model == "single" else _sanitize_wiebe(double_from_single(w0, *DOUBLE_STARTS[start_index])))
        step = t[1] - t[0]
        tp = np.concatenate([t, t[-1] + step * np.arange(1, n - t.size + 1)])
        xp = np.concatenate([x, np.full(n - x.size, x[-1])])
        W[k, : t.size] = 1.0
        data_list.append(CurveData(jnp.asarray(tp), jnp.asarray(xp), 1.0))
    data = jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(v, float) for v in xs]), *data_list)
    res = fit_batch(_burned_residual, _stack(starts), data, weights=W, transform=WIEBE_TRANSFORMS[model],
                    free=_wiebe_free(model, fit_a), options=SolverOptions(max_steps=max_steps))
    W_cls = SingleWiebe if model == "single" else DoubleWiebe
    out, metrics = [], []
    for k, (t, x) in enumerate(curves):
        w = W_cls(*[float(v) for v in res[k].params])
        xf = np.asarray(burned_fraction(w, t))
        out.append(w)
        metrics.append({"rmse": float(np.sqrt(np.mean((xf - x) ** 2))), "r2": _r2(x, xf),
                        "converged": bool(res.converged[k])})
    return out, res, metrics


def fit_heat_release_rate(theta_deg, hrr_J_deg, *, model: str = "single", window=None, fit_a: bool = False,
                          max_steps: int = 300) -> WiebeCurveFit:
    """Least-squares fit of Q_tot dx_W/dtheta to an apparent heat-release rate [J/deg]."""
    _check_model(model)
    th, r = _window(theta_deg, hrr_J_deg, window)
    Q = np.asarray(hr.cumulative_trapezoid(r, th))
    x, _, _ = hr.burned_fraction(th, Q, hrr=r)
    q0 = float(max(Q.max() - Q.min(), 1e-6))
    w0 = _single_start_from_curve(th, x)
    scale = float(np.max(np.abs(r)))
    data = CurveData(jnp.asarray(th), jnp.asarray(r), scale)
    starts = [w0] if model == "single" else [_sanitize_wiebe(double_from_single(w0, b, rr)) for b, rr in DOUBLE_STARTS]
    p0 = _stack([(w, q0) for w in starts])
    res = fit_batch(_hrr_residual, p0, data, data_in_axes=None, transform=(WIEBE_TRANSFORMS[model], Positive(0.0)),
                    free=(_wiebe_free(model, fit_a), True), options=SolverOptions(max_steps=max_steps))
    _, best = _best_of(res)
    w = type(starts[0])(*[float(v) for v in best.params[0]])
    q = float(best.params[1])
    yfit = np.asarray(q * burn_rate(w, th))
    return WiebeCurveFit(model, "hrr", w, q, float(np.sqrt(np.mean((yfit - r) ** 2))), _r2(r, yfit), best, th, r, yfit)


# --- pressure target through the single-zone model ---------------------------------------------------------


class PressureData(NamedTuple):
    inputs: SingleZoneInputs
    p_meas: jax.Array
    scale: float


@lru_cache(maxsize=128)
def pressure_residual(oversample: int = DEFAULT_OVERSAMPLE, n_picard: int = DEFAULT_PICARD,
                      heat_transfer: bool = True):
    """The residual function (model - measured pressure)/scale for one model configuration (cached, so that
    the fitting engine's compile cache recognises it)."""

    def residual(params: SingleZoneParams, data: PressureData):
        p = predict_measured(params, data.inputs, oversample=oversample, n_picard=n_picard,
                             heat_transfer=heat_transfer)
        return (p - data.p_meas) / data.scale

    return residual


@dataclass(frozen=True)
class Estimate:
    """Which single-zone parameters are estimated besides the Wiebe (the rest are held at their start)."""

    q_total: bool = True
    p_start: bool = True
    pegging: bool = True
    tdc: bool = True
    compression_ratio: bool = True
    heat_transfer: bool = False
    gamma: bool = False
    wiebe_a: bool = False


def pressure_transforms(model: str) -> SingleZoneParams:
    return SingleZoneParams(WIEBE_TRANSFORMS[model], Positive(0.0), Interval(*CR_BOUNDS), Positive(0.0), Identity(),
                            Interval(*TDC_BOUNDS), Positive(0.0), Interval(*GAMMA_BOUNDS))


def pressure_free(model: str, est: Estimate) -> SingleZoneParams:
    return SingleZoneParams(_wiebe_free(model, est.wiebe_a), est.q_total, est.compression_ratio, est.p_start,
                            est.pegging, est.tdc, est.heat_transfer, est.gamma)


@dataclass
class PressureFit:
    """A Wiebe burn fitted through the single-zone model to a measured pressure trace."""

    model: str
    params: SingleZoneParams
    fit: FitResult
    theta_deg: np.ndarray        # measured angles in the window
    p_meas_Pa: np.ndarray
    p_fit_Pa: np.ndarray         # model, as the transducer would read it (p_model - pegging offset)
    rmse_Pa: float
    r2: float
    window_deg: tuple[float, float]
    estimate: Estimate
    heat_transfer: bool
    wall_heat_J: float
    starts: list = field(default_factory=list)       # (start index, cost, converged) of every start
    timings: dict = field(default_factory=dict)

    @property
    def wiebe(self):
        return self.params.wiebe

    def to_dict(self) -> dict:
        p = self.params
        return {
            "model": self.model, "target": "pressure", "params": wiebe_to_dict(p.wiebe),
            "q_total_J": float(p.q_total_J), "compression_ratio_eff": float(p.compression_ratio),
            "p_start_bar": float(p.p_start_Pa) / 1e5, "pegging_offset_bar": float(p.pegging_offset_Pa) / 1e5,
            "tdc_offset_deg": float(p.tdc_offset_deg), "heat_transfer_scale": float(p.heat_transfer_scale),
            "gamma": float(p.gamma), "rmse_kPa": self.rmse_Pa / 1e3, "r2": self.r2, "window_deg": list(self.window_deg),
            "wall_heat_J": self.wall_heat_J, "converged": bool(self.fit.converged), "n_steps": int(self.fit.n_steps),
            "termination": str(self.fit.termination), "timings": self.timings,
            "param_std": _std_dict(self.fit),
        }


def _std_dict(fit: FitResult) -> dict:
    if fit.covariance is None:
        return {}
    return {n: float(s) for n, s in zip(fit.flat_names, np.sqrt(np.clip(np.diag(fit.covariance), 0, None)))}


def wiebe_to_dict(w) -> dict:
    d = {k: float(v) for k, v in w._asdict().items()}
    if isinstance(w, DoubleWiebe):
        d["theta_s_d"] = float(w.theta_s_d)
        d["duration_d"] = float(w.duration_d)
    return d


def _inputs_for(trace: PressureTrace, theta, T_start_K=None, T_wall_K=None) -> SingleZoneInputs:
    g = trace.require_geometry()
    op = trace.operating
    if op.speed_rpm is None:
        raise JturboError("the single-zone model needs the engine speed (engine_speed in the engine file)")
    T1 = T_start_K if T_start_K is not None else (op.initial_temperature_K or op.intake_temperature_K or
                                                   DEFAULT_T_START_K)
    Tw = T_wall_K if T_wall_K is not None else (op.wall_temperature_K or DEFAULT_T_WALL_K)
    return SingleZoneInputs(jnp.asarray(theta, float), g, float(op.speed_rpm), float(T1), float(Tw))


def _pressure_start(trace: PressureTrace, th, p, model, gamma, pegging_Pa: float = 0.0) -> list[SingleZoneParams]:
    """Deterministic starts from the apparent heat release of the windowed trace (pegged by ``pegging_Pa``)."""
    g = trace.require_geometry()
    p = np.asarray(p, float) + pegging_Pa
    hrr, _, _ = hr.apparent_heat_release_rate(th, p, g, gamma=gamma,
                                              window=max(5, int(round(3.0 / float(np.median(np.diff(th))))) // 2 * 2 + 1))
    hrr = np.asarray(hrr)
    Q = np.asarray(hr.cumulative_trapezoid(hrr, th))
    x, soc, eoc = hr.burned_fraction(th, Q, hrr=hrr)
    ca = hr.burn_angles(th, x)
    w1 = single_from_burn_angles(ca["CA10"], ca["CA50"], ca["CA90"])
    q0 = 1.1 * float(Q[np.searchsorted(th, eoc)] - Q[np.searchsorted(th, soc)])
    base = SingleZoneParams(w1, max(q0, 1.0), _interior(float(g.compression_ratio), *CR_BOUNDS), float(p[0]),
                            float(pegging_Pa), 0.0, 1.0, float(gamma))
    if model == "single":
        return [base._replace(wiebe=_sanitize_wiebe(w1))]
    starts = [base._replace(wiebe=_sanitize_wiebe(double_from_rate(th, hrr, soc, ca)))]
    return starts + [base._replace(wiebe=_sanitize_wiebe(double_from_single(w1, b, r))) for b, r in DOUBLE_STARTS]


def double_from_rate(theta, hrr, soc: float, ca: dict) -> DoubleWiebe:
    """A double Wiebe start read off the heat-release-rate curve: the premixed stage starts at SOC and
    peaks at the HRR maximum (a Wiebe with n = 2 peaks at y = (1/(2a))^(1/2) of its duration), the diffusion
    stage starts half-way to that peak and ends 1.5 (CA90 - SOC) after SOC; beta = burned fraction at
    twice the peak delay after SOC."""
    th, r = np.asarray(theta), np.asarray(hrr)
    m = th >= soc
    t_pk = float(th[m][int(np.argmax(r[m]))]) if m.any() else ca["CA50"]
    rise = max(t_pk - soc, 0.5)
    dp = max(rise / np.sqrt(1.0 / (2.0 * A_DEFAULT)), 2.0)
    dd = max(1.5 * (ca["CA90"] - soc), 1.2 * dp)
    Q = np.asarray(hr.cumulative_trapezoid(r, th))
    x, _, _ = hr.burned_fraction(th, Q, hrr=r)
    beta = float(np.interp(soc + 2.0 * rise, th, x))
    return DoubleWiebe(soc, 0.5 * rise, dp, dd - dp, 2.0, 1.3, float(np.clip(beta, 0.05, 0.8)))


def fit_pressure(trace: PressureTrace, *, model: str = "double", window_deg=(-114.59, 114.59),
                 estimate: Estimate = Estimate(), heat_transfer: bool = True, gamma: float = DEFAULT_GAMMA,
                 T_start_K: float | None = None, T_wall_K: float | None = None, starts=None,
                 pegging_start_Pa: float = 0.0, explore_steps: int = 40,
                 oversample: int = DEFAULT_OVERSAMPLE, n_picard: int = DEFAULT_PICARD, max_steps: int = 400,
                 throw: bool = False, progress=None) -> PressureFit:
    """Fit a Wiebe burn through the single-zone model to the measured pressure in ``window_deg``.

    The trace must hold a single (closed-part) cycle with geometry and speed. ``estimate`` chooses the
    extra parameters (default: Q_tot, p at the window start, pegging offset, TDC offset, effective CR).
    ``starts``: explicit list of :class:`SingleZoneParams` starts (default: deterministic starts from the
    apparent heat release). Two phases, both one vmapped batch of the same size (one compiled kernel):
    all starts for ``explore_steps`` LM steps, then the two best of them and deterministic variants of
    them (:func:`_variants`) to convergence (``max_steps``). ``pegging_start_Pa``: start value of the pegging offset (e.g. from
    :func:`~jturbo.combustion.pegging.detect_pegging`). All starts are solved as one vmapped batch; the
    lowest cost is returned. ``progress(message)``: called at the start and end of each of the two
    stages (the end with the best cost = 0.5 sum((p_model - p_meas)/1 bar)^2 and the RMSE it means);
    None: silent.
    """
    _check_model(model)
    say = progress if progress is not None else (lambda message: None)
    tw = trace.window(*window_deg)
    th = np.asarray(tw.crank_angle_deg, float)
    p = np.asarray(tw.pressure_Pa, float)
    inputs = _inputs_for(trace, th, T_start_K, T_wall_K)
    p0s = starts if starts is not None else _pressure_start(trace, th, p, model, gamma, pegging_start_Pa)
    data = PressureData(inputs, jnp.asarray(p), 1e5)
    B = len(p0s)
    ones = np.ones((B, p.size))
    t0 = time.perf_counter()

    def stage_done(k, res, t_start):
        c = float(np.nanmin(np.where(np.isfinite(np.asarray(res.cost)), np.asarray(res.cost), np.nan))) \
            if np.any(np.isfinite(np.asarray(res.cost))) else float("nan")
        say(f"fit stage {k}/2 done in {time.perf_counter() - t_start:.1f} s: best cost {c:.4g} bar^2 "
            f"(pressure RMSE {100.0 * np.sqrt(2.0 * c / p.size):.3g} kPa)")

    # phase 1: every start with a short budget; phase 2: the two best and deterministic variants of them
    # (same batch size, so the same compiled kernel), run to convergence
    say(f"fit stage 1/2: {B} starts, {min(explore_steps, max_steps)} LM steps each (the first call compiles the "
        "single-zone model)")
    res1 = _solve_pressure(model, estimate, p0s, [data] * B, ones, oversample, n_picard, heat_transfer,
                           min(explore_steps, max_steps))
    stage_done(1, res1, t0)
    i1, _ = _best_of(res1)
    costs1 = np.where(np.isfinite(np.asarray(res1.cost)), np.asarray(res1.cost), np.inf)
    order = [int(k) for k in np.argsort(costs1) if np.isfinite(costs1[k])] or [0]
    top = [_params_from(res1[k].params, model) for k in order[:2]]
    # the two best explored starts, each with deterministic variants, fill the B lanes
    p0s2 = []
    for j in range(B):
        base, k = top[j % len(top)], j // len(top)
        p0s2.append(base if k == 0 else _variants(base, k)[k - 1])
    say(f"fit stage 2/2: the {len(top)} best start(s) and {B - len(top)} variants, up to {max_steps} LM steps")
    t2 = time.perf_counter()
    res = _solve_pressure(model, estimate, p0s2, [data] * B, ones, oversample, n_picard, heat_transfer, max_steps)
    stage_done(2, res, t2)
    wall = time.perf_counter() - t0
    i, best = _best_of(res)
    params = _params_from(best.params, model)
    if throw:
        best.raise_if_failed()
    pfit = np.asarray(predict_measured(params, inputs, oversample=oversample, n_picard=n_picard,
                                       heat_transfer=heat_transfer))
    if not np.all(np.isfinite(pfit)):
        raise FitError("the single-zone pressure fit returned a non-finite pressure")
    cyc = simulate_cycle(params, inputs, oversample=oversample, n_picard=n_picard, heat_transfer=heat_transfer)
    rmse = float(np.sqrt(np.mean((pfit - p) ** 2)))
    timings = {"compile_s": float(res1.timings.get("compile_s", 0.0)) + float(res.timings.get("compile_s", 0.0)),
               "run_s": float(res1.timings.get("run_s", 0.0)) + float(res.timings.get("run_s", 0.0)),
               "wall_s": wall, "n_starts": B, "best_start": i1, "best_variant": i,
               "explore_steps": int(np.max(np.asarray(res1.n_steps))),
               "explore_costs": [float(c) for c in np.asarray(res1.cost)]}
    return PressureFit(model, params, best, th, p, pfit, rmse, _r2(p, pfit), (float(th[0]), float(th[-1])), estimate,
                       heat_transfer, float(np.asarray(cyc["Qw_J"])[-1]),
                       [(k, float(res.cost[k]), bool(res.converged[k])) for k in range(B)], timings)


def _solve_pressure(model, estimate, p0s, data_list, weights, oversample, n_picard, heat_transfer, max_steps):
    """One vmapped solve over B (start, trace) pairs. Data are always batched and weighted so that single-trace
    multi-start fits and multi-trace batches of the same size share one compiled kernel."""
    data = jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x, float) for x in xs]), *data_list)
    return fit_batch(pressure_residual(oversample, n_picard, heat_transfer), _stack(p0s), data,
                     weights=np.asarray(weights, float), transform=pressure_transforms(model),
                     free=pressure_free(model, estimate), options=SolverOptions(max_steps=max_steps))


def _variants(p: SingleZoneParams, k: int) -> list[SingleZoneParams]:
    """k deterministic variants of a fitted start (to leave a nearby local minimum of the burn shape):
    the burn start moved by -/+ 1.5 % of the (main) duration, then the premixed fraction scaled."""
    w = p.wiebe
    out = []
    for j in range(k):
        sgn = -1.0 if j % 2 == 0 else 1.0
        mag = 1 + j // 2
        if isinstance(w, DoubleWiebe):
            d = sgn * 0.015 * mag * w.duration_d
            w2 = w._replace(theta_s=w.theta_s + d, delay=max(w.delay - d, 1e-3),
                            beta=_interior(w.beta * (1.0 + 0.15 * sgn * mag), 0.0, 1.0))
        else:
            w2 = w._replace(theta_s=w.theta_s + sgn * 0.015 * mag * w.duration)
        out.append(p._replace(wiebe=_sanitize_wiebe(w2)))
    return out


def _params_from(tree, model) -> SingleZoneParams:
    W = SingleWiebe if model == "single" else DoubleWiebe
    w = W(*[float(v) for v in tree.wiebe])
    rest = [float(v) for v in tree[1:]]
    return SingleZoneParams(w, *rest)


def fit_pressure_batch(traces, *, model: str = "double", window_deg=(-114.59, 114.59), estimate: Estimate = Estimate(),
                       heat_transfer: bool = True, gamma: float = DEFAULT_GAMMA, oversample: int = DEFAULT_OVERSAMPLE,
                       n_picard: int = DEFAULT_PICARD, max_steps: int = 400, explore_steps: int = 40):
    """Fit many traces, each solve ONE vmapped batch over the traces.

    The same two phases as :func:`fit_pressure`: for each deterministic start (the k-th start of every
    trace) one batched solve of ``explore_steps``; then, from each trace's best start, one batched solve
    to convergence. Windows of different lengths are padded to the longest (angles continued on each
    trace's grid, pressure repeated) and masked with zero weights. Returns (batched FitResult of the final
    solve, [SingleZoneParams], list of dicts with rmse_Pa, r2, converged per trace).
    """
    _check_model(model)
    ths, ps, ins, starts = [], [], [], []
    for tr in traces:
        tw = tr.window(*window_deg)
        th = np.asarray(tw.crank_angle_deg, float)
        p = np.asarray(tw.pressure_Pa, float)
        ths.append(th)
        ps.append(p)
        ins.append(_inputs_for(tr, th))
        starts.append(_pressure_start(tr, th, p, model, gamma))
    n = max(t.size for t in ths)
    W = np.zeros((len(ths), n))
    data_list = []
    for k, (th, p, inp) in enumerate(zip(ths, ps, ins)):
        step = th[1] - th[0]
        extra = np.arange(1, n - th.size + 1) * step + th[-1]
        thp = np.concatenate([th, extra])
        pp = np.concatenate([p, np.full(n - p.size, p[-1])])
        W[k, : th.size] = 1.0
        data_list.append(PressureData(inp._replace(theta_deg=jnp.asarray(thp)), jnp.asarray(pp), 1e5))
    n_starts = len(starts[0])
    best_cost = np.full(len(ths), np.inf)
    best = [s[0] for s in starts]
    for j in range(n_starts):
        r = _solve_pressure(model, estimate, [s[j] for s in starts], data_list, W, oversample, n_picard,
                            heat_transfer, min(explore_steps, max_steps))
        cost = np.where(np.isfinite(np.asarray(r.cost)), np.asarray(r.cost), np.inf)
        for k in np.flatnonzero(cost < best_cost):
            best_cost[k] = cost[k]
            best[k] = _params_from(r[int(k)].params, model)
    res = _solve_pressure(model, estimate, best, data_list, W, oversample, n_picard, heat_transfer, max_steps)
    params, metrics = [], []
    for k in range(len(ths)):
        pk = _params_from(res[k].params, model)
        params.append(pk)
        inp = ins[k]
        pf = np.asarray(predict_measured(pk, inp, oversample=oversample, n_picard=n_picard, heat_transfer=heat_transfer))
        metrics.append({"rmse_Pa": float(np.sqrt(np.mean((pf - ps[k]) ** 2))), "r2": _r2(ps[k], pf),
                        "converged": bool(res.converged[k])})
    return res, params, metrics


def synthetic_trace(params: SingleZoneParams, geometry, speed_rpm: float, theta_deg, *, noise_Pa: float = 0.0,
                    seed: int = 0, T_start_K: float = DEFAULT_T_START_K, T_wall_K: float = DEFAULT_T_WALL_K,
                    heat_transfer: bool = True, name: str = "synthetic") -> PressureTrace:
    """A trace generated by the single-zone model (measured = model - pegging offset, plus Gaussian noise)."""
    from jturbo.traces import OperatingPoint

    inp = SingleZoneInputs(jnp.asarray(theta_deg, float), geometry, float(speed_rpm), float(T_start_K), float(T_wall_K))
    p = np.asarray(predict_measured(params, inp, heat_transfer=heat_transfer))
    if noise_Pa:
        p = p + np.random.default_rng(seed).normal(0.0, noise_Pa, p.shape)
    op = OperatingPoint(speed_rpm=float(speed_rpm), initial_temperature_K=float(T_start_K),
                        wall_temperature_K=float(T_wall_K))
    return PressureTrace.from_arrays(np.asarray(theta_deg, float), p, geometry=geometry, operating=op, name=name)


__all__ = ["Estimate", "PressureFit", "WiebeCurveFit", "fit_burned_fraction", "fit_burned_fraction_batch",
           "fit_heat_release_rate", "fit_pressure",
           "fit_pressure_batch", "pressure_residual", "synthetic_trace", "double_from_single", "wiebe_to_dict",
           "MODELS", "TARGETS", "A_DEFAULT"]
