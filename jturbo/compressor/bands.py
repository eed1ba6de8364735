"""Prediction bands of a fitted compressor family: how far a predicted point may be from a new measurement.

A band at a level ``L`` (default 90 %) is ``prediction ± z sigma(N, m)`` with ``z`` the two-sided standard
normal quantile (1.645 for 90 %) and the variance of a new measurement's error relative to the prediction

    sigma²(N, m) = var_param(N, m) + s²_noise + (c d(N))²                                        (B.1)

for pressure ratio as a *relative* error (fraction of Pi, the lab's pressure-ratio error / 100) and for
efficiency as an absolute error (fraction, the lab's efficiency error / 100):

- ``var_param``: the uncertainty of the fitted model.
  *Delta method* (grey boxes and every family with at most :data:`MAX_DELTA_PARAMS` parameters in a stage):
  ``var_param = gᵀ C g / Pi²`` with ``g = d Pi / d theta`` from ``jax.jacfwd`` of the family's pure predict
  function (no finite differences) and ``C = s² (Jᵀ J)⁺`` the covariance of the fitted physical parameters,
  ``J`` the Jacobian (``jax.jacfwd`` again) of the fit's residual (relative Pi error; efficiency error) on the
  training points and ``s² = |r|² / (n - rank J)``. The pseudo-inverse drops directions the data do not
  determine (singular values below ``RCOND`` x the largest): ``C = L Lᵀ`` with ``L = s V S⁻¹`` over the kept
  singular vectors, so ``var_param = |Lᵀ g|²``. All leaves of the parameter pytree are treated as free; the
  efficiency band holds the flow parameters at their fitted values (the efficiency stage was fitted so).
  *Ensemble spread* (data-driven families: more parameters than that, e.g. MLP weights, MLS data):
  the jackknife variance ``(n-1)/n sum_i (f_i - f_mean)²`` of the predictions of refits on resampled speed
  lines (leave one line out, :func:`leave_one_line_out`) when members are given, else 0 (then the
  discrepancy term, calibrated on the same held-out residuals, carries the model uncertainty).
- ``s²_noise``: the fit's residual variance on its training points (the in-map scatter); plus
  :data:`SIGMA_FLOOR`² (1e-9: an exact model's band is not decided by rounding).
- ``(c d(N))²``: the *model discrepancy*, zero on a measured line and growing with the distance
  ``d(N) = min_j |N - N_j| / N_top`` from the measured speed lines ``N_j`` (``N_top`` the top measured speed),
  so that bands widen outside the map instead of staying at the in-map noise. ``c >= 0`` is learnt from
  leave-one-line-out residuals (:func:`calibrate_discrepancy`: the normalised held-out errors get variance
  one, ``mean(e² / (sigma_0² + c² d²)) = 1``; ``c = 0`` when the model's own variance already explains them),
  one ``c`` each below, between and above the measured lines (:func:`discrepancy_from`).

Cost and differentiability: :func:`band_core` is a pure function of ``(params, scales, state, speed, flow)``
on scalars — one ``jax.jacfwd`` of the prediction with its primal as auxiliary output — so ``jax.grad``
through a band edge works and a vmapped band costs a few forward passes (measured in the tests and
docs/notes). Ensemble members add one prediction each.

Assumptions: errors are independent, normal, of constant relative size (pressure ratio) along the map; the
discrepancy grows linearly with the speed distance, equally in both directions (calibrated on the lines a
fit saw; see docs/lab-protocol.md for how the lab calibrates it without seeing the held-out lines).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from scipy.stats import norm

from jturbo.compressor.fitted import CompressorFit, map_has_efficiency
from jturbo.family import FamilyError, is_traced
from jturbo.maps import CompressorMap

LEVEL = 0.90
#: stages with more parameters than this get the ensemble spread instead of the delta method
MAX_DELTA_PARAMS = 64
#: singular values of the residual Jacobian below RCOND x the largest are dropped (undetermined directions)
RCOND = 1e-9
#: training points are padded to a multiple of this (one compiled Jacobian per family and size)
POINT_STEP = 256
#: measured line speeds are padded to a multiple of this (repeats of the first: the min is unchanged)
LINE_STEP = 32
#: sigma floor (relative Pi; efficiency fraction): an exact model's band is not decided by rounding
SIGMA_FLOOR = 1e-9
#: band evaluations are padded to a multiple of this many points
EVAL_STEP = 1024


class BandError(FamilyError):
    """A band cannot be computed (bad level, a fit without the needed model, too few points)."""


def z_of(level: float) -> float:
    """Two-sided standard normal quantile of ``level`` (1.645 for 0.90)."""
    level = float(level)
    if not 0.0 < level < 1.0:
        raise BandError(f"band level must be in (0, 1), got {level!r}")
    return float(norm.ppf(0.5 + level / 2.0))


# ---- the pure kernel --------------------------------------------------------------------------------------
def distance2(state: dict, speed):
    """d(N)² = min_j ((N - N_j)/N_top)² (smooth in N; 0 on a measured line)."""
    return jnp.min(((speed - state["line_speeds"]) / state["speed_ref"]) ** 2)


def _pr_of_flow(family, params, scales, speed, mass_flow):
    def f(flow):
        y = family.pressure_ratio({"flow": flow, "eff": params["eff"]}, scales, speed, mass_flow)
        return y, y
    return f


def _eff_of_eff(family, params, scales, speed, mass_flow):
    def f(eff):
        y = family.efficiency({"flow": params["flow"], "eff": eff}, scales, speed, mass_flow)
        return y, y
    return f


def _delta_var(f, theta, L):
    """(value, |Lᵀ g|²) with g = d f / d theta by jax.jacfwd (primal as auxiliary output)."""
    g, y = jax.jacfwd(f, has_aux=True)(theta)
    gflat = ravel_pytree(g)[0]
    return y, jnp.sum((L.T @ gflat) ** 2)


def band_core(family, params: dict, scales, state: dict, speed, mass_flow, output: str = "pressure_ratio"):
    """``(prediction, sigma)`` of (B.1) at one point (scalars, pure): pressure ratio (sigma relative) or
    efficiency (sigma absolute). ``state`` is :attr:`Bands.state` (arrays only)."""
    st = state[output]
    if st["L"] is None:  # no delta method for this stage (ensemble path): the prediction alone
        fn = family.pressure_ratio if output == "pressure_ratio" else family.efficiency
        y, vp = fn(params, scales, speed, mass_flow), 0.0
    elif output == "pressure_ratio":
        y, vp = _delta_var(_pr_of_flow(family, params, scales, speed, mass_flow), params["flow"], st["L"])
        vp = vp / y**2
    else:  # efficiency, delta method
        y, vp = _delta_var(_eff_of_eff(family, params, scales, speed, mass_flow), params["eff"], st["L"])
    c = jnp.where(speed < state["speed_min"], st["c"][0], jnp.where(speed > state["speed_ref"], st["c"][2], st["c"][1]))
    var = vp + st["noise2"] + c**2 * distance2(state, speed) + SIGMA_FLOOR**2
    return y, jnp.sqrt(var)


@functools.lru_cache(maxsize=128)
def _vmapped_core(family, output: str):
    return jax.jit(jax.vmap(lambda p, sc, st, s, q: band_core(family, p, sc, st, s, q, output),
                            in_axes=(None, None, None, 0, 0)))


# ---- covariance of the fitted parameters -------------------------------------------------------------------
@functools.lru_cache(maxsize=128)
def _residual_jacobian(family, output: str):
    """jit of (params, scales, speed, flow, target, weight) -> (residuals, d residuals / d stage params)."""

    def resid(theta, params, scales, s, q, target, w):
        if output == "pressure_ratio":
            p = {"flow": theta, "eff": params["eff"]}
            pred = jax.vmap(family.pressure_ratio, in_axes=(None, None, 0, 0))(p, scales, s, q)
            return w * (pred / target - 1.0)
        p = {"flow": params["flow"], "eff": theta}
        pred = jax.vmap(family.efficiency, in_axes=(None, None, 0, 0))(p, scales, s, q)
        return w * (pred - target)

    def fn(params, scales, s, q, target, w):
        theta = params["flow"] if output == "pressure_ratio" else params["eff"]
        J = jax.jacfwd(resid)(theta, params, scales, s, q, target, w)
        Jflat = jnp.concatenate([j.reshape(s.shape[0], -1) for j in jax.tree_util.tree_leaves(J)], axis=1)
        return resid(theta, params, scales, s, q, target, w), Jflat

    return jax.jit(fn)


def _pad(a, size, fill):
    a = np.asarray(a, float)
    return np.concatenate([a, np.full(size - a.size, fill)])


def _stage_points(m: CompressorMap, output: str):
    s, q = np.asarray(m.speed, float), np.asarray(m.mass_flow, float)
    if output == "pressure_ratio":
        return s, q, np.asarray(m.pressure_ratio, float), np.ones(s.size)
    eff = np.asarray(m.efficiency, float)
    return s, q, np.where(eff > 0, eff, 0.5), (eff > 0).astype(float)


def covariance_factor(fit: CompressorFit, m: CompressorMap, output: str = "pressure_ratio") -> tuple[np.ndarray, float, int]:
    """``(L, s², n)``: ``C = L Lᵀ = s² (Jᵀ J)⁺`` of the stage's physical parameters (module docstring) from
    the residual Jacobian on the training map ``m``, the residual variance and the number of points."""
    s, q, target, w = _stage_points(m, output)
    n = int(np.sum(w > 0))
    size = -(-s.size // POINT_STEP) * POINT_STEP
    args = [jnp.asarray(_pad(a, size, a[0])) for a in (s, q, target)] + [jnp.asarray(_pad(w, size, 0.0))]
    r, J = _residual_jacobian(fit.family, output)(fit.params, fit.scales, *args)
    r, J = np.asarray(r, float), np.asarray(J, float)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
        raise BandError(f"{fit.family.name}: the residual or its Jacobian is not finite on the training points")
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    keep = S > RCOND * (S[0] if S.size else 0.0)
    rank = int(np.sum(keep))
    dof = n - rank
    if dof < 1:
        raise BandError(f"{fit.family.name}: {n} {output} points for {rank} determined parameters: no residual "
                        "variance to estimate (need more points than parameters)")
    s2 = float(np.sum(r**2) / dof)
    L = (Vt[keep].T / S[keep]) * np.sqrt(s2)
    return L, s2, n


def _n_params(tree) -> int:
    return int(sum(np.size(a) for a in jax.tree_util.tree_leaves(tree)))


def uses_delta_method(fit: CompressorFit, output: str = "pressure_ratio") -> bool:
    """Whether the band of this stage is the delta method (1 to :data:`MAX_DELTA_PARAMS` parameters) or the
    ensemble spread (more; or none: a stage predicted by the other stage's parameters, e.g. one network)."""
    return 0 < _n_params(fit.params["flow" if output == "pressure_ratio" else "eff"]) <= MAX_DELTA_PARAMS


def noise_variance(fit: CompressorFit, m: CompressorMap, output: str) -> float:
    """Mean squared residual of the fit on ``m`` (relative Pi error; efficiency error), for the ensemble path."""
    s, q, target, w = _stage_points(m, output)
    sel = w > 0
    if output == "pressure_ratio":
        e = fit.predict_pressure_ratio(s[sel], q[sel]) / target[sel] - 1.0
    else:
        e = fit.predict_efficiency(s[sel], q[sel]) - target[sel]
    return float(np.mean(e**2))


# ---- the band object ----------------------------------------------------------------------------------------
@dataclass
class Bands:
    """Prediction bands of one fit (module docstring): ``bands.pressure_ratio(N, m)`` and
    ``bands.efficiency(N, m)`` return ``(lower, prediction, upper)``; numpy in, numpy out, or JAX
    expressions when called with tracers (``jax.grad`` through a band edge works).

    Attributes:
        fit: the fitted model.
        level: the band level.
        z: the normal quantile of the level.
        state: ``{"line_speeds", "speed_ref", "pressure_ratio": {"L", "noise2", "c"}, "efficiency": {...}}``.
        members: ensemble fits (data-driven families; empty for the delta method).
        method: ``{"pressure_ratio": "delta" | "ensemble", "efficiency": ...}``.
    """

    fit: CompressorFit
    level: float
    z: float
    state: dict
    members: tuple = ()
    method: dict = field(default_factory=dict)
    _device: tuple | None = field(default=None, repr=False, compare=False)

    def sigma(self, speed, mass_flow, output: str = "pressure_ratio"):
        """``(prediction, sigma)`` of (B.1) (sigma relative for pressure ratio, absolute for efficiency)."""
        if output not in self.state:
            raise BandError(f"this '{self.fit.family.name}' band has no {output} model")
        if is_traced(speed, mass_flow):
            s, q = jnp.broadcast_arrays(jnp.asarray(speed, float), jnp.asarray(mass_flow, float))
            y, sig = jax.vmap(lambda a, b: band_core(self.fit.family, self.fit.params, self.fit.scales, self.state,
                                                     a, b, output))(s.ravel(), q.ravel())
            y, sig = y.reshape(s.shape), sig.reshape(s.shape)
            if self.members:
                sig = jnp.sqrt(sig**2 + self._ensemble_var(s, q, y, output))
            return y, sig
        s, q = np.broadcast_arrays(np.asarray(speed, float), np.asarray(mass_flow, float))
        n = s.size
        if n == 0:
            return np.zeros(s.shape), np.zeros(s.shape)
        size = -(-n // EVAL_STEP) * EVAL_STEP  # a few compiled shapes, not one per call
        sp, qp = (np.concatenate([a.ravel(), np.full(size - n, a.ravel()[0])]) for a in (s, q))
        fn = _vmapped_core(self.fit.family, output)
        if self._device is None:  # parameters and state on the device once, not at every call
            self._device = jax.device_put((self.fit.params, self.fit.scales, self.state))
        y, sig = fn(*self._device, jnp.asarray(sp), jnp.asarray(qp))
        y, sig = np.asarray(y)[:n].reshape(s.shape), np.asarray(sig)[:n].reshape(s.shape)
        if self.members:
            sig = np.sqrt(sig**2 + self._ensemble_var(s, q, y, output))
        return y, sig

    def _ensemble_var(self, s, q, y, output):
        """Jackknife variance of the members' predictions (relative for pressure ratio)."""
        method = "predict_pressure_ratio" if output == "pressure_ratio" else "predict_efficiency"
        preds = [getattr(f, method)(s, q) for f in self.members]
        xp = jnp if is_traced(s, q) else np
        P = xp.stack(preds)
        if output == "pressure_ratio":
            P = P / y
        n = len(preds)
        return (n - 1) / n * xp.sum((P - P.mean(axis=0)) ** 2, axis=0)

    def pressure_ratio(self, speed, mass_flow):
        """``(lower, prediction, upper)`` pressure ratio at (corrected speed, corrected flow)."""
        y, sig = self.sigma(speed, mass_flow, "pressure_ratio")
        return y * (1.0 - self.z * sig), y, y * (1.0 + self.z * sig)

    def efficiency(self, speed, mass_flow):
        """``(lower, prediction, upper)`` isentropic efficiency at (corrected speed, corrected flow)."""
        y, sig = self.sigma(speed, mass_flow, "efficiency")
        return y - self.z * sig, y, y + self.z * sig

    def speed_line(self, speed: float, n: int = 60, flow_max: float | None = None) -> dict:
        """The fit's speed line (:meth:`CompressorFit.speed_line`) with ``pressure_ratio_lo/hi`` and
        ``efficiency_lo/hi`` band edges."""
        line = self.fit.speed_line(speed, n, flow_max=flow_max)
        line["pressure_ratio_lo"], _, line["pressure_ratio_hi"] = self.pressure_ratio(line["speed"], line["mass_flow"])
        if "efficiency" in self.state and line["efficiency"] is not None:
            line["efficiency_lo"], _, line["efficiency_hi"] = self.efficiency(line["speed"], line["mass_flow"])
        return line


def _line_state(m: CompressorMap) -> dict:
    speeds = np.asarray(m.line_speeds, float)
    size = -(-speeds.size // LINE_STEP) * LINE_STEP
    return {"line_speeds": jnp.asarray(_pad(speeds, size, speeds[0])), "speed_ref": jnp.asarray(float(speeds.max())),
            "speed_min": jnp.asarray(float(speeds.min()))}


def base_bands(fit: CompressorFit, m: CompressorMap, *, level: float = LEVEL, members=(),
               discrepancy: dict | None = None) -> Bands:
    """The bands of ``fit`` (fitted on the training map ``m``) with discrepancy coefficients ``discrepancy``
    (``{"pressure_ratio": (c_below, c_inside, c_above), "efficiency": ...}``, default 0) and ensemble
    ``members`` (module docstring)."""
    if fit.direction != "II" and "II" not in fit.family.directions:
        raise BandError(f"family '{fit.family.name}' has no Model II: its bands are stated on pressure ratio")
    z = z_of(level)
    discrepancy = discrepancy or {}
    state = _line_state(m)
    method = {}
    outputs = ["pressure_ratio"] + (["efficiency"] if fit.has_efficiency and map_has_efficiency(m) else [])
    members = tuple(members)
    for o in outputs:
        if uses_delta_method(fit, o):
            L, s2, _ = covariance_factor(fit, m, o)
            method[o] = "delta"
        else:
            L, s2 = None, noise_variance(fit, m, o)
            method[o] = "ensemble" if members else "noise+discrepancy"
        state[o] = {"L": None if L is None else jnp.asarray(L), "noise2": jnp.asarray(s2), "c": jnp.asarray(np.broadcast_to(np.asarray(discrepancy.get(o, 0.0), float), (3,)))}
    delta_everywhere = all(v == "delta" for v in method.values())
    return Bands(fit, float(level), z, state, () if delta_everywhere else members, method)


# ---- the discrepancy -----------------------------------------------------------------------------------------
def calibrate_discrepancy(errors, base_sigma, d2, level: float = LEVEL) -> float:
    """The discrepancy coefficient ``c`` of (B.1) from held-out points: errors ``e`` (same units as sigma),
    the band's own sigma there without discrepancy, and ``d² > 0``. ``c`` makes the held-out errors'
    normalised variance one, ``mean(e² / (sigma² + c² d²)) = 1`` (the normal model of (B.1); bisection, the
    left side falls with c), and ``c = 0`` when the band's own variance already explains them
    (``mean(e²/sigma²) <= 1``: a correct model with known noise gets no discrepancy). ``level`` is unused
    by this variance match (kept for the call signature of the band level)."""
    e, v, d2 = (np.asarray(a, float).ravel() for a in (errors, base_sigma, d2))
    ok = np.isfinite(e) & np.isfinite(v) & np.isfinite(d2) & (d2 > 0)
    e2, v2, d2 = e[ok] ** 2, v[ok] ** 2, d2[ok]
    if e2.size == 0:
        return 0.0

    def excess(c):
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.mean(np.where(e2 > 0, e2 / (v2 + c * c * d2), 0.0))) - 1.0

    if excess(0.0) <= 0.0:
        return 0.0
    lo, hi = 0.0, float(np.sqrt(np.max(e2 / d2))) + 1e-300
    while excess(hi) > 0.0:  # mean(e²/(c² d²)) <= 1 at the largest per-point c: rarely needed
        hi *= 2.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) > 0.0 else (lo, mid)
    return hi


def distances2(m_train: CompressorMap, speed) -> np.ndarray:
    """d(N)² of (B.1) of points at ``speed`` from the lines of the training map (numpy)."""
    lines = np.asarray(m_train.line_speeds, float)
    s = np.asarray(speed, float)
    return np.min(((s[..., None] - lines) / lines.max()) ** 2, axis=-1)


SIDES = ("below", "inside", "above")


def side_of(m_train: CompressorMap, speeds) -> str:
    """``"below"`` / ``"above"`` when all ``speeds`` lie below / above the training lines, else ``"inside"``."""
    lines = np.asarray(m_train.line_speeds, float)
    s = np.asarray(speeds, float)
    if s.size and np.all(s < lines.min()):
        return "below"
    if s.size and np.all(s > lines.max()):
        return "above"
    return "inside"


@dataclass
class HeldOut:
    """The held-out residuals of one refit: points' errors (relative Pi, efficiency fraction), the band
    sigma of the refit there without discrepancy, ``d²`` from the refit's lines and the side
    (:func:`side_of`) of the held-out points."""

    errors: dict
    sigma: dict
    d2: np.ndarray
    side: str = "inside"


def held_out(fit: CompressorFit, m_train: CompressorMap, m_judged: CompressorMap, *, level: float = LEVEL) -> HeldOut:
    """The residuals of ``fit`` (fitted on ``m_train``) on the held-out map ``m_judged``."""
    b = base_bands(fit, m_train, level=level)
    s, q = np.asarray(m_judged.speed, float), np.asarray(m_judged.mass_flow, float)
    errors, sigma = {}, {}
    y, sig = b.sigma(s, q, "pressure_ratio")
    errors["pressure_ratio"], sigma["pressure_ratio"] = y / np.asarray(m_judged.pressure_ratio, float) - 1.0, sig
    if "efficiency" in b.state and m_judged.efficiency is not None:
        eff = np.asarray(m_judged.efficiency, float)
        y, sig = b.sigma(s, q, "efficiency")
        errors["efficiency"] = np.where(eff > 0, y - eff, np.nan)
        sigma["efficiency"] = sig
    return HeldOut(errors, sigma, distances2(m_train, s), side_of(m_train, s))


def discrepancy_from(records, level: float = LEVEL) -> dict:
    """``{output: (c_below, c_inside, c_above)}`` calibrated (:func:`calibrate_discrepancy`) on the pooled
    :class:`HeldOut` records: ``c_inside`` (predictions between the measured lines) on the interpolated
    lines' records, ``c_below`` / ``c_above`` (below / above the map) on those plus the records extrapolated
    to that side — extrapolation up and down differ (the top line is the hard one), interpolation is common."""
    out = {}
    for o in ("pressure_ratio", "efficiency"):
        cs = []
        for where in SIDES:
            rs = [r for r in records if o in r.errors and r.side in ("inside", where)]
            cs.append(calibrate_discrepancy(np.concatenate([r.errors[o] for r in rs]),
                                            np.concatenate([r.sigma[o] for r in rs]),
                                            np.concatenate([r.d2 for r in rs]), level) if rs else 0.0)
        out[o] = tuple(cs)
    return out


def leave_one_line_out(family, m: CompressorMap, direction: str = "II", **fit_options) -> list:
    """``[(line index, refit without that line, HeldOut record)]`` for every speed line of ``m``."""
    out = []
    for i in range(m.n_lines):
        keep = np.asarray(m.line) != i
        m_fit, m_out = m.select(keep), m.select(~keep)
        f = family.fit(m_fit, direction, **fit_options)
        out.append((i, f, held_out(f, m_fit, m_out)))
    return out


def prediction_bands(fit: CompressorFit, m: CompressorMap, *, level: float = LEVEL, refits=None,
                     **fit_options) -> Bands:
    """Calibrated bands of ``fit`` (fitted on all of ``m``): the discrepancy learnt from leave-one-line-out
    refits (``refits``: the output of :func:`leave_one_line_out`, computed here when None) and, for
    data-driven families, those refits as the ensemble (module docstring)."""
    if m.n_lines < 3:
        raise BandError(f"calibrated bands need >= 3 speed lines (leave one out, >= 2 left), the map has {m.n_lines}")
    if refits is None:
        refits = leave_one_line_out(fit.family, m, fit.direction, **fit_options)
    c = discrepancy_from([r for _, _, r in refits], level)
    return base_bands(fit, m, level=level, members=tuple(f for _, f, _ in refits), discrepancy=c)
