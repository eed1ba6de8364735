"""The contract every turbine map family honours, and the fitted model it produces (spec 03).

On the shared contract of :mod:`jturbo.family`, like :mod:`jturbo.compressor.base`. A family is a small immutable recipe (a frozen, hashable
dataclass whose fields are options). Turbines are used as Model I (spec 01 §1.6, Moraal "Turbine"):
flow from expansion ratio and speed, plus efficiency; a VGT adds the vane position xi in [0, 1]
(jturbo's convention: 1 = fully open, largest flow). A family provides

- ``init_params(m, scales)``: deterministic, data-driven, physically sensible initial parameters;
- pure predict functions on scalars, vmapped by :class:`TurbineFit`:
  ``mass_flow(params, scales, speed, expansion_ratio, vane)`` [map flow unit] and
  ``efficiency(params, scales, speed, expansion_ratio, vane)`` [-]; ``zero_flow_ratio(params, scales,
  speed, vane)`` (the expansion ratio where the flow vanishes, beta_0);
- ``transforms(params)`` (constraints as parameter transforms, not clipping) and ``free_mask`` (which
  parameters are held fixed);
- ``fit_procedure(m)`` (called by ``fit(m)`` of :mod:`jturbo.family`): by default :func:`fit_joint` — the efficiency coefficients by least squares of the
  efficiency error (the U/C model does not depend on the flow), then every flow parameter jointly by
  least squares of the relative flow error on all points. Staged and MLP families override ``fit_procedure``. Turbine families take no physics penalty.
  A family never contains an optimiser loop: it calls :mod:`jturbo.fitting`.

Every family has the options ``low_ratio_cutoff`` / ``low_ratio_weight``: efficiency points with an
expansion ratio below the cutoff get that weight (0 = excluded), because low efficiency at low
expansion ratio may be a heat-transfer artefact of the test bench (spec 03 §3.5). The vane options
``vane_model`` (``"interp"``: the source's linear interpolation between measured positions, or
``"poly"``: coefficients as polynomials of degree ``vane_degree`` in the vane position, fitted jointly)
apply to the efficiency coefficients and to the family's vane-dependent flow coefficients.

Parameters are a dict ``{"flow": pytree, "eff": {"a": (B, 6)}}``.
"""

from __future__ import annotations

import abc
import functools
from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.family import AbstractFamily, FamilyError, FamilyFit, FitRecord, is_traced, traced_call
from jturbo.maps import TurbineMap
from jturbo.metrics import error_stats
from jturbo.padding import bucket_size, pad_to
from jturbo.turbine import efficiency as te
from jturbo.turbine import scales as sc
from jturbo.turbine import vane as vb

#: per-point array sizes a map is padded to (fits of maps up to 256 points share one compilation)
POINT_BUCKETS = (256, 1024, 4096, 16384)
#: input size predictions are padded to (one compilation per family and method; evaluating 65536 points
#: takes milliseconds, compiling another size takes seconds)
PREDICT_BUCKETS = (65536,)


def bucket(n: int, buckets=POINT_BUCKETS) -> int:
    """Smallest bucket >= n, above the largest its next multiple (:func:`jturbo.padding.bucket_size`)."""
    return bucket_size(n, buckets, beyond="multiple")


@dataclass(frozen=True)
class AbstractTurbineFamily(AbstractFamily):
    """Base of all turbine families (see module docstring).

    Options:
        low_ratio_cutoff: expansion ratio below which efficiency points are down-weighted (None: off).
        low_ratio_weight: weight of those points in the efficiency fit (0 excludes them).
        vane_model: ``"interp"`` or ``"poly"`` (see :mod:`jturbo.turbine.vane`).
        vane_degree: polynomial degree in the vane position for ``"poly"`` (capped at V - 1).
        min_curvature: the efficiency parabola in U/C is kept inverted with at least this curvature
            (:mod:`jturbo.turbine.efficiency`; None: off).
        max_steps: Levenberg–Marquardt iteration cap per stage.
    """

    kind: ClassVar[str] = "turbine"
    supports_vgt: ClassVar[bool] = True
    directions: ClassVar[tuple[str, ...]] = ("I",)
    default_direction: ClassVar[str] = "I"

    low_ratio_cutoff: float | None = None
    low_ratio_weight: float = 0.0
    vane_model: str = "interp"
    vane_degree: int = 2
    min_curvature: float | None = te.MIN_CURVATURE
    max_steps: int = 300

    def __post_init__(self):
        vb.check_mode(self.vane_model)
        if not 0.0 <= float(self.low_ratio_weight) <= 1.0:
            raise FamilyError(f"low_ratio_weight must be in [0, 1], got {self.low_ratio_weight!r}")
        if self.low_ratio_cutoff is not None and not float(self.low_ratio_cutoff) > 1.0:
            raise FamilyError(f"low_ratio_cutoff is an expansion ratio > 1, got {self.low_ratio_cutoff!r}")
        if self.min_curvature is not None and not float(self.min_curvature) >= 0.0:
            raise FamilyError(f"min_curvature must be >= 0 or None, got {self.min_curvature!r}")
        if int(self.vane_degree) < 0:
            raise FamilyError(f"vane_degree must be >= 0, got {self.vane_degree!r}")

    # ---- what every family defines -------------------------------------------------------------
    @abc.abstractmethod
    def init_params(self, m: TurbineMap, scales: sc.TurbineScales) -> dict:
        """Initial ``{"flow": ..., "eff": ...}`` parameters from the map (deterministic)."""

    @abc.abstractmethod
    def mass_flow(self, params: dict, scales: sc.TurbineScales, speed, expansion_ratio, vane):
        """Flow [map flow unit] at (speed, expansion ratio, vane position), scalars."""

    def efficiency(self, params: dict, scales: sc.TurbineScales, speed, expansion_ratio, vane):
        """Efficiency [-] at (speed, expansion ratio, vane), scalars: spec (2.46) by default."""
        return te.efficiency(params["eff"]["a"], self.vane_model, self.vane_degree, scales, speed,
                             expansion_ratio, vane)

    def zero_flow_ratio(self, params: dict, scales: sc.TurbineScales, speed, vane):
        """Expansion ratio at which the flow vanishes (beta_0); default 1 (nozzle families)."""
        return jnp.ones_like(jnp.asarray(speed, float))

    def transforms(self, params: dict):
        """``{"flow": ..., "eff": ...}`` of :mod:`jturbo.fitting` transforms (``None``: unconstrained)."""
        return {"flow": None, "eff": None}

    def free_mask(self, params: dict, m: TurbineMap, scales: sc.TurbineScales):
        """``(free pytree prefix for params["flow"] or None, notes)``: which flow parameters are fitted."""
        return None, []

    # ---- helpers -------------------------------------------------------------------------------
    def basis(self, scales: sc.TurbineScales, vane):
        return vb.basis(self.vane_model, self.vane_degree, scales.vanes, vane)

    def basis_size(self, n_vanes: int) -> int:
        return vb.basis_size(self.vane_model, n_vanes, self.vane_degree)

    def eff_weights(self, m: TurbineMap) -> np.ndarray:
        if m.efficiency is None:
            return np.zeros(m.n_points)
        return te.efficiency_weights(m.expansion_ratio, m.efficiency, self.low_ratio_cutoff, self.low_ratio_weight)

    def check_map(self, m: TurbineMap) -> None:
        if not isinstance(m, TurbineMap):
            raise FamilyError(f"turbine family '{self.name}' needs a TurbineMap, got {type(m).__name__}")
        if not self.supports_vgt and m.vane_positions.size > 1:
            raise FamilyError(f"turbine family '{self.name}' is for fixed geometry; the map has "
                              f"{m.vane_positions.size} vane positions (use canova_turbine or vgt_nozzle)")

    # ---- fitting --------------------------------------------------------------------------------
    def fit_procedure(self, m: TurbineMap, direction: str = "I", **options) -> "TurbineFit":
        """The family's own fit (default: :func:`fit_joint`)."""
        return fit_joint(self, m, **options)

    def check_direction(self, direction) -> str:
        return check_direction(self, direction)


def check_direction(family, direction) -> str:
    d = str(direction).upper().replace("MODEL", "").strip()
    if d not in ("I", "1"):
        raise FamilyError(f"turbine family '{family.name}' is Model I only (flow from expansion ratio), "
                          f"not Model {direction}")
    return "I"


# ---- the fitted model -----------------------------------------------------------------------------
@functools.lru_cache(maxsize=128)
def _vmapped(family: AbstractTurbineFamily, method: str):
    fn = getattr(family, method)
    return jax.jit(jax.vmap(fn, in_axes=(None, None, 0, 0, 0)))


@functools.lru_cache(maxsize=128)
def _vmapped_slope(family: AbstractTurbineFamily, method: str):
    fn = jax.grad(getattr(family, method), argnums=3)
    return jax.jit(jax.vmap(fn, in_axes=(None, None, 0, 0, 0)))


@functools.lru_cache(maxsize=128)
def _shared_efficiency(mode: str, degree: int, slope: bool):
    """The U/C efficiency model (2.46) of every grey-box family, compiled once per vane basis (not per family)."""

    def eff(eff_params, scales, speed, ratio, vane):
        return te.efficiency(eff_params["a"], mode, degree, scales, speed, ratio, vane)

    fn = jax.grad(eff, argnums=3) if slope else eff
    f = jax.jit(jax.vmap(fn, in_axes=(None, None, 0, 0, 0)))
    return lambda params, *args: f(params["eff"], *args)


def _predictor(family: AbstractTurbineFamily, method: str, slope: bool = False):
    if method == "efficiency" and type(family).efficiency is AbstractTurbineFamily.efficiency:
        return _shared_efficiency(family.vane_model, int(family.vane_degree), slope)
    return _vmapped_slope(family, method) if slope else _vmapped(family, method)


@functools.lru_cache(maxsize=128)
def _vmapped_zero(family: AbstractTurbineFamily):
    return jax.jit(jax.vmap(family.zero_flow_ratio, in_axes=(None, None, 0, 0)))


@jax.jit
def _uc(params, scales, speed, ratio, vane):
    return sc.blade_speed_ratio(scales, speed, ratio)


def _pad(a: np.ndarray, size: int) -> np.ndarray:
    return pad_to(a, size, "last" if a.size else 0.0)


@dataclass
class TurbineFit(FitRecord, FamilyFit):
    """A fitted turbine family: parameters, fit diagnostics and vectorised predictions.

    Attributes:
        family: the family recipe.
        params: ``{"flow": ..., "eff": ...}`` (physical units of the family's docstring).
        scales: reference scales used (:mod:`jturbo.turbine.scales`).
        results: the :class:`jturbo.fitting.FitResult` of each fitted stage, by name.
        nominal: names of scales that were nominal because the map lacks them.
        notes: plain-text remarks for reports.
        param_std: standard errors like ``params`` where the family computes them; ``None``: those of
            ``results`` are reported.
        efficiency_fitted: whether efficiency parameters were fitted (False for a map without efficiency).
        extra: family-specific diagnostics (e.g. the staged procedure's intermediate values).
    """

    # the fields: family, params, scales (TurbineScales); results, nominal, notes, map_name, param_std,
    # efficiency_fitted (jturbo.family.FamilyFit and FitRecord); then these
    extra: dict = field(default_factory=dict)
    direction: str = "I"

    @property
    def vanes(self) -> np.ndarray:
        return np.asarray(self.scales.vanes)

    def _vane(self, vane, shape):
        if vane is None:
            if self.vanes.size > 1:
                raise FamilyError(f"this '{self.family.name}' fit is for a VGT map with vane positions "
                                  f"{self.vanes.tolist()}: give the vane position")
            vane = float(self.vanes[0])
        return np.broadcast_to(np.asarray(vane, float), shape)

    def _call(self, fn, speed, ratio, vane, extra_args=()):
        speed, ratio = np.broadcast_arrays(np.asarray(speed, float), np.asarray(ratio, float))
        shape = speed.shape
        vane = self._vane(vane, shape)
        s, r, v = (np.ravel(a) for a in (speed, ratio, vane))
        n = s.size
        size = bucket(max(n, 1), PREDICT_BUCKETS)
        out = fn(self.params, self.scales, jnp.asarray(_pad(s, size)), jnp.asarray(_pad(r, size)),
                 jnp.asarray(_pad(v, size)))
        return np.asarray(out)[:n].reshape(shape)

    def _traced(self, method, speed, ratio, vane):
        """The prediction as a JAX expression (inputs traced by the caller's jax.jit / grad / vmap)."""
        if vane is None:
            self._vane(None, ())  # a VGT fit needs the vane position
            vane = float(self.vanes[0])
        return traced_call(getattr(self.family, method), (self.params, self.scales), speed, ratio, vane)

    # predict_mass_flow / predict_efficiency return numpy arrays of the broadcast input shape; called with
    # JAX tracers (inside jax.jit / grad / vmap) they return a JAX expression instead, differentiable in
    # speed and expansion ratio.
    def predict_mass_flow(self, speed, expansion_ratio, vane=None) -> np.ndarray:
        """Flow [map flow unit] at map speed and expansion ratio (and vane position for a VGT)."""
        if is_traced(speed, expansion_ratio, vane):
            return self._traced("mass_flow", speed, expansion_ratio, vane)
        return self._call(_predictor(self.family, "mass_flow"), speed, expansion_ratio, vane)

    def predict_efficiency(self, speed, expansion_ratio, vane=None) -> np.ndarray:
        """Efficiency [-] at map speed and expansion ratio (and vane position for a VGT)."""
        self.require_efficiency()
        if is_traced(speed, expansion_ratio, vane):
            return self._traced("efficiency", speed, expansion_ratio, vane)
        return self._call(_predictor(self.family, "efficiency"), speed, expansion_ratio, vane)

    def predict_slope(self, what: str, speed, expansion_ratio, vane=None) -> np.ndarray:
        """d(flow)/d(beta) (``what="mass_flow"``) or d(eta)/d(beta) (``"efficiency"``) by automatic differentiation."""
        if what not in ("mass_flow", "efficiency"):
            raise FamilyError(f"predict_slope: what must be 'mass_flow' or 'efficiency', got {what!r}")
        if what == "efficiency" and not self.has_efficiency:
            raise FamilyError(f"this '{self.family.name}' fit has no efficiency model")
        return self._call(_predictor(self.family, what, slope=True), speed, expansion_ratio, vane)

    def predict_blade_speed_ratio(self, speed, expansion_ratio) -> np.ndarray:
        """U/C of spec (2.45) with this fit's scales."""
        speed, ratio = np.broadcast_arrays(np.asarray(speed, float), np.asarray(expansion_ratio, float))
        return self._call(_uc, speed, ratio, np.zeros(speed.shape))

    def zero_flow_ratio(self, speed, vane=None) -> np.ndarray:
        """beta_0 at map speed(s): the expansion ratio where the predicted flow vanishes."""
        speed = np.atleast_1d(np.asarray(speed, float))
        shape = speed.shape
        vane = np.ravel(self._vane(vane, shape))
        s = np.ravel(speed)
        size = bucket(s.size, PREDICT_BUCKETS)
        out = _vmapped_zero(self.family)(self.params, self.scales, jnp.asarray(_pad(s, size)),
                                         jnp.asarray(_pad(vane, size)))
        return np.asarray(out)[:s.size].reshape(shape)

    def speed_line(self, speed: float, vane=None, *, beta_min: float = 1.05, beta_max: float | None = None,
                   n: int = 60) -> dict:
        """A predicted speed line over expansion ratio in [beta_min, beta_max] (any speed, e.g. below the map).

        ``beta_max`` defaults to 1.25 x the largest mapped expansion ratio. Returns ``{"speed",
        "vane", "expansion_ratio", "mass_flow", "efficiency", "blade_speed_ratio"}`` arrays (efficiency
        ``None`` when the fit has none).
        """
        hi = 1.25 * float(self.scales.ratio_ref) if beta_max is None else float(beta_max)
        if not hi > beta_min:
            raise FamilyError(f"speed_line: beta_max {hi} must exceed beta_min {beta_min}")
        b = np.linspace(beta_min, hi, n)
        s = np.full_like(b, float(speed))
        v = self._vane(vane, b.shape)
        out = {"speed": s, "vane": v, "expansion_ratio": b, "mass_flow": self.predict_mass_flow(s, b, v),
               "blade_speed_ratio": self.predict_blade_speed_ratio(s, b)}
        out["efficiency"] = self.predict_efficiency(s, b, v) if self.has_efficiency else None
        return out

    def errors(self, m: TurbineMap) -> dict:
        """In-map errors: ``{"flow": relative [%], "efficiency": absolute [points] or None}``
        (:func:`jturbo.metrics.error_stats`); efficiency on points with efficiency > 0."""
        v = sc.map_vanes(m)
        q = self.predict_mass_flow(m.speed, m.expansion_ratio, v)
        out = {"flow": error_stats(q, m.mass_flow, "relative"), "efficiency": None}
        if self.has_efficiency and m.efficiency is not None:
            ok = np.asarray(m.efficiency) > 0
            e = self.predict_efficiency(m.speed, m.expansion_ratio, v)
            out["efficiency"] = error_stats(e[ok], np.asarray(m.efficiency)[ok], "absolute")
        return out


# ---- the default joint fit --------------------------------------------------------------------------
def padded_points(m: TurbineMap, size: int | None = None) -> dict:
    """Per-point numpy arrays padded to ``bucket(n)`` with copies of point 0 (weight 0).

    Keys: speed, ratio, flow, vane, eta (0.5 where absent), weight (1 on real points).
    """
    n = m.n_points
    size = bucket(n) if size is None else size

    def p(a, fill="first"):
        return pad_to(np.asarray(a, float), size, fill)

    eta = np.asarray(m.efficiency, float) if m.efficiency is not None else np.full(n, 0.5)
    return {"speed": p(m.speed), "ratio": p(m.expansion_ratio), "flow": p(m.mass_flow),
            "vane": p(sc.map_vanes(m)), "eta": p(eta, 0.5), "weight": p(np.ones(n), 0.0)}


def has_efficiency_data(family: AbstractTurbineFamily, m: TurbineMap) -> bool:
    return m.efficiency is not None and bool(np.any(family.eff_weights(m) > 0))


def fit_efficiency_stage(family: AbstractTurbineFamily, m: TurbineMap, scales, pts: dict, *, max_steps: int,
                         **lsq):
    """The efficiency coefficients of spec (2.46) on all (weighted) points: ``(A, FitResult, notes)``."""
    w = pts["weight"] * _pad(family.eff_weights(m), pts["weight"].size)
    if not np.any(w > 0):
        raise FamilyError(f"{family.name}: every efficiency point is excluded (low_ratio_cutoff="
                          f"{family.low_ratio_cutoff}, weight {family.low_ratio_weight})")
    return te.fit_efficiency(scales, pts["speed"], pts["ratio"], pts["vane"], pts["eta"], w, family.vane_model,
                             family.vane_degree, min_curvature=family.min_curvature, max_steps=max_steps, **lsq)


def initial_efficiency(family: AbstractTurbineFamily, m: TurbineMap, scales) -> np.ndarray:
    """Linear least-squares efficiency coefficients (B, 6); zeros with a constant 0.7 when no data."""
    B = family.basis_size(scales.n_vanes)
    if not has_efficiency_data(family, m):
        a = np.zeros((B, te.N_TERMS))
        a[0 if family.vane_model == "poly" else slice(None), 0] = 0.7
        return a
    pts = padded_points(m)
    X, W = te.design(scales, pts["speed"], pts["ratio"], pts["vane"], family.vane_model, family.vane_degree)
    w = pts["weight"] * _pad(family.eff_weights(m), pts["weight"].size)
    a, _, _ = te.linear_solution(X, W, pts["eta"], w)
    return a


@functools.lru_cache(maxsize=128)
def flow_residual(family: AbstractTurbineFamily):
    """Residual of the flow fit: relative flow error at every (padded) point (cached per family)."""

    def residual(flow_params, data):
        params = {"flow": flow_params, "eff": data["eff"]}
        pred = jax.vmap(family.mass_flow, in_axes=(None, None, 0, 0, 0))(
            params, data["scales"], data["speed"], data["ratio"], data["vane"])
        return pred / data["flow"] - 1.0

    return residual


def fit_flow_stage(family: AbstractTurbineFamily, m: TurbineMap, scales, pts: dict, p0: dict, *,
                   max_steps: int, **lsq):
    """Least squares of the relative flow error over all flow parameters: ``(FitResult, notes)``."""
    from jturbo.fitting import SolverOptions, least_squares

    free, notes = family.free_mask(p0, m, scales)
    tr = family.transforms(p0)["flow"]
    data = {"speed": pts["speed"], "ratio": pts["ratio"], "vane": pts["vane"], "flow": pts["flow"],
            "scales": scales, "eff": jax.tree_util.tree_map(jnp.asarray, p0["eff"])}
    res = least_squares(flow_residual(family), p0["flow"], data, weights=pts["weight"], transform=tr,
                        free=free, options=SolverOptions.from_keywords(max_steps=max_steps, **lsq))
    return res, notes


def standard_errors(params: dict, results: dict) -> dict:
    """Standard errors like ``params``: from the ``flow`` / ``efficiency`` stage results where they exist
    (covariance of the least-squares fit), NaN where a stage has none (e.g. the staged closed-form flow)."""
    nan_like = lambda t: jax.tree_util.tree_map(lambda a: np.full(np.shape(a), np.nan), t)  # noqa: E731

    def std(stage, key):
        r = results.get(key)
        if r is None or r.param_std is None:
            return nan_like(params[stage])
        return jax.tree_util.tree_map(lambda a: np.asarray(a, float), r.param_std)

    return {"flow": std("flow", "flow"), "eff": std("eff", "efficiency")}


def finish(family, m, scales, nominal, params, results, notes, **kw) -> TurbineFit:
    kw.setdefault("param_std", standard_errors(params, results))
    fit = TurbineFit(family, params, scales, results, tuple(nominal), list(notes), map_name=m.meta.name, **kw)
    if nominal:
        fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
    for name, r in results.items():
        if not bool(np.all(r.converged)):
            fit.notes.append(f"{family.name}: the {name} stage did not converge ({r.termination}: {r.message})")
    return fit


def fit_joint(family: AbstractTurbineFamily, m: TurbineMap, *, max_steps: int | None = None, **lsq) -> TurbineFit:
    """Joint fit: efficiency coefficients on all points, then all flow parameters on all points."""
    family.check_map(m)
    max_steps = family.max_steps if max_steps is None else int(max_steps)
    scales, nominal = sc.scales_for(m)
    pts = padded_points(m)
    p0 = family.init_params(m, scales)
    notes, results = [], {}
    eff_fitted = False
    if family.predicts_efficiency and has_efficiency_data(family, m):
        a, res_e, n_e = fit_efficiency_stage(family, m, scales, pts, max_steps=max_steps, **lsq)
        p0 = {"flow": p0["flow"], "eff": {"a": a}}
        results["efficiency"] = res_e
        notes += n_e
        eff_fitted = True
    elif family.predicts_efficiency:
        notes.append(f"{family.name}: the map has no efficiency data; this fit predicts no efficiency")
    res_f, n_f = fit_flow_stage(family, m, scales, pts, p0, max_steps=max_steps, **lsq)
    results["flow"] = res_f
    notes += n_f
    params = {"flow": res_f.params, "eff": p0["eff"]}
    return finish(family, m, scales, nominal, params, results, notes, efficiency_fitted=eff_fitted)
