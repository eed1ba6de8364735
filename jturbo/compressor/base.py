"""The contract every compressor map family honours, and the fitted model it produces.

A family is a small immutable recipe (a frozen, hashable dataclass whose fields are options such as
``alpha="speed"``). It knows its name, which directions it supports (Model I: flow from pressure ratio,
Model II: pressure ratio from flow; spec 01 §1.6) and whether it predicts efficiency, and provides:

- ``init_params(m, scales)``: deterministic, data-driven, physically sensible initial parameters;
- pure predict functions of ``(params, scales, speed, x)`` on scalars (vmapped by :class:`CompressorFit`):
  ``pressure_ratio`` (Model II), ``mass_flow`` (Model I) and ``efficiency``;
- ``fit(m, direction)``: by default the joint fit of :func:`fit_joint` (flow parameters by weighted least
  squares of the relative error in the predicted variable, then efficiency parameters by least squares
  of the error in efficiency points); staged or ODR families override it. A family never contains an
  optimiser loop: it calls :mod:`jturbo.fitting`. Every ``fit`` (the default and each override, wrapped
  once by ``__init_subclass__``) also accepts ``physics_weight``: > 0 adds the physics-informed
  extrapolation penalties of spec 02 §2.8 as a polish of the family's own fit
  (:mod:`jturbo.compressor.physics`); 0 (the default) leaves the fit untouched.

Parameters are a dict ``{"flow": pytree, "eff": pytree}`` so that the two fits are separate problems.
Constraints are parameter transforms (``transforms()``), not clipping.
"""

from __future__ import annotations

import abc
import functools
from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor.scales import Scales, scales_for
from jturbo.errors import JturboError
from jturbo.maps import CompressorMap

DIRECTIONS = ("I", "II")


class FamilyError(JturboError, ValueError):
    """A family was asked for something it cannot do (e.g. a direction it has no inverse for)."""


@dataclass(frozen=True)
class AbstractCompressorFamily(abc.ABC):
    """Base of all compressor families (see module docstring)."""

    name: ClassVar[str]
    directions: ClassVar[tuple[str, ...]] = ("II",)
    predicts_efficiency: ClassVar[bool] = True
    description: ClassVar[str] = ""

    # ---- what every family defines -------------------------------------------------------------
    @abc.abstractmethod
    def init_params(self, m: CompressorMap, scales: Scales) -> dict:
        """Initial ``{"flow": ..., "eff": ...}`` parameters from the map (deterministic)."""

    def pressure_ratio(self, params: dict, scales: Scales, speed, mass_flow):
        """Model II: pressure ratio at (corrected speed, corrected flow), scalars."""
        raise FamilyError(f"family '{self.name}' has no Model II (pressure ratio from flow)")

    def mass_flow(self, params: dict, scales: Scales, speed, pressure_ratio):
        """Model I: corrected flow at (corrected speed, pressure ratio), scalars."""
        raise FamilyError(
            f"family '{self.name}' has no Model I (flow from pressure ratio): "
            "its speed lines cannot be inverted uniquely"
        )

    def efficiency(self, params: dict, scales: Scales, speed, mass_flow):
        """Isentropic efficiency at (corrected speed, corrected flow), scalars."""
        raise FamilyError(f"family '{self.name}' does not predict efficiency")

    def transforms(self, params: dict):
        """Pytree of :mod:`jturbo.fitting` transforms matching ``params`` (``None``: unconstrained)."""
        return None

    def flow_limits(self, params: dict, scales: Scales, speed):
        """(lowest, highest) flow at which the speed line at ``speed`` is valid (pure, scalars).

        Default: from zero flow to no limit (``inf``); families with a singularity or a choke line say
        where it is, and predictions and extrapolated speed lines stay inside.
        """
        return jnp.zeros_like(speed), jnp.full_like(speed, jnp.inf)

    #: True for families whose own ``fit`` takes ``physics_weight`` (penalties built into their fit);
    #: every other family gets the generic penalised polish of :func:`_physics_dispatch`
    native_physics: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        own = cls.__dict__.get("fit")
        if own is not None and not getattr(own, "_physics_dispatch", False):
            cls.fit = _physics_dispatch(own)

    # ---- fitting ------------------------------------------------------------------------------
    def fit(self, m: CompressorMap, direction: str = "II", **options) -> "CompressorFit":
        """Fit the family to a map (default: :func:`fit_joint`)."""
        return fit_joint(self, m, direction, **options)

    def check_direction(self, direction: str) -> str:
        direction = normalise_direction(direction)
        if direction not in self.directions:
            supported = ", ".join(f"Model {d}" for d in self.directions)
            raise FamilyError(f"family '{self.name}' supports {supported} only, not Model {direction}")
        return direction


def _physics_dispatch(fit_method):
    """Wrap a family's ``fit`` so that it accepts ``physics_weight`` (spec 02 §2.8 penalties).

    ``physics_weight`` absent, None or 0: the family's own fit, unchanged (bit-identical). > 0: the
    family's own fit, then :func:`jturbo.compressor.physics.refine_with_physics` (a penalised polish of
    the flow and efficiency parameters on virtual points outside the map). Families without Model II
    raise :class:`FamilyError` (the penalties are stated on pressure ratio). Families with
    ``native_physics = True`` receive ``physics_weight`` in their own ``fit`` instead.
    """

    @functools.wraps(fit_method)
    def fit(self, m, *args, physics_weight=None, **options):
        if self.native_physics:
            if physics_weight is not None:
                options["physics_weight"] = physics_weight
            return fit_method(self, m, *args, **options)
        weight = 0.0 if physics_weight is None else _check_weight(physics_weight)
        if weight == 0.0:
            return fit_method(self, m, *args, **options)
        if "II" not in self.directions:
            raise FamilyError(f"family '{self.name}' has no Model II (pressure ratio from flow): "
                              f"physics_weight = {weight:g} cannot be applied (the penalties of spec 02 §2.8 "
                              "are stated on pressure ratio); use physics_weight = 0")
        from jturbo.compressor.physics import refine_with_physics

        return refine_with_physics(fit_method(self, m, *args, **options), m, weight)

    fit._physics_dispatch = True
    return fit


def _check_weight(weight) -> float:
    try:
        w = float(weight)
    except (TypeError, ValueError):
        raise FamilyError(f"physics_weight must be a number >= 0, got {weight!r}") from None
    if not (np.isfinite(w) and w >= 0.0):
        raise FamilyError(f"physics_weight must be a finite number >= 0, got {weight!r}")
    return w


AbstractCompressorFamily.fit = _physics_dispatch(AbstractCompressorFamily.fit)


def normalise_direction(direction) -> str:
    d = str(direction).upper().replace("MODEL", "").strip()
    if d in ("1", "I"):
        return "I"
    if d in ("2", "II"):
        return "II"
    raise FamilyError(f"unknown direction '{direction}' (expected 'I' or 'II')")


# ---- the fitted model -----------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _vmapped(family: AbstractCompressorFamily, method: str):
    fn = getattr(family, method)
    return jax.jit(jax.vmap(fn, in_axes=(None, None, 0, 0)))


@functools.lru_cache(maxsize=None)
def _vmapped_limits(family: AbstractCompressorFamily):
    return jax.jit(jax.vmap(family.flow_limits, in_axes=(None, None, 0)))


#: predictions of up to ``PREDICT_CHUNKS x PREDICT_CHUNK`` points run as chunks of ``PREDICT_CHUNK``
#: points (the last one padded with copies of the last point), so that ONE compiled program per family and
#: method serves the lab's judging, sanity grid and figure curves alike: every extra shape costs a trace
#: and a compilation (or cache load) in each new process (~0.05 s for the closed-form families, ~0.2 s for
#: MLS), while 4096 points cost well under a millisecond to evaluate for the closed-form families. Larger
#: calls are padded to the next of ``PREDICT_BUCKETS`` and run at once (fewer dispatches). Each point is
#: evaluated independently (vmap), so chunking does not change the values.
PREDICT_CHUNK = 4096
PREDICT_CHUNKS = 16
PREDICT_BUCKETS = (65536, 262144, 1048576)


def _predict_bucket(n: int) -> int:
    """The padded size of a prediction call of ``n`` points (a multiple of the chunk up to the chunked
    range, then the next bucket)."""
    if n <= 0:
        return 0
    if n <= PREDICT_CHUNK * PREDICT_CHUNKS:
        return -(-n // PREDICT_CHUNK) * PREDICT_CHUNK
    for b in PREDICT_BUCKETS:
        if n <= b:
            return b
    return n


def _evaluate(fn, *arrays):
    """``fn`` (a vmapped, jitted prediction taking 1-D arrays) on equal-length numpy arrays, padded and
    chunked as described at :data:`PREDICT_CHUNK`; numpy output(s) of length n. Chunks run one after the
    other, each finished before the next is dispatched (one XLA execution at a time)."""
    n = arrays[0].shape[0]
    size = _predict_bucket(n)
    if size > n:
        arrays = [np.concatenate([a, np.full(size - n, a[-1])]) for a in arrays]
    step = PREDICT_CHUNK if size <= PREDICT_CHUNK * PREDICT_CHUNKS else size
    parts = [jax.tree_util.tree_map(np.asarray, fn(*(jnp.asarray(a[i:i + step]) for a in arrays)))
             for i in range(0, size, step)]
    if len(parts) == 1:
        return jax.tree_util.tree_map(lambda x: x[:n], parts[0])
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:n], *parts)


def is_traced(*arrays) -> bool:
    """Whether any input is a JAX tracer (the call happens inside ``jax.jit``, ``grad``, ``vmap``, ...)."""
    return any(isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(arrays))


def traced_call(fn, fixed: tuple, *arrays):
    """``fn(*fixed, *point)`` at every point of the broadcast ``arrays``, as a JAX expression of the same
    shape (``jax.vmap`` over the flattened points): the predict methods' path for traced inputs, so that a
    user can ``jax.jit``, ``jax.grad`` and ``jax.vmap`` through a fitted model. Differentiable in the
    inputs wherever the family's pure predict function is."""
    arrays = jnp.broadcast_arrays(*(jnp.asarray(a, float) for a in arrays))
    shape = arrays[0].shape
    flat = [a.reshape(-1) for a in arrays]
    in_axes = (None,) * len(fixed) + (0,) * len(flat)
    out = jax.vmap(fn, in_axes=in_axes)(*fixed, *flat)
    return jax.tree_util.tree_map(lambda o: o.reshape(shape), out)


@dataclass
class CompressorFit:
    """A fitted compressor family: parameters, fit diagnostics and vectorised predictions.

    Attributes:
        family: the family recipe.
        params: ``{"flow": ..., "eff": ...}`` (physical units).
        scales: reference scales used (:mod:`jturbo.compressor.scales`).
        direction: ``"I"`` or ``"II"`` — which variable the flow fit minimised the error of.
        results: the :class:`jturbo.fitting.FitResult` of each fitted stage, by name.
        nominal: names of scales that were nominal because the map lacks them.
        notes: plain-text remarks for reports (e.g. where a singularity limits the valid range).
        param_std: standard errors like ``params`` (physical units), when the family computes them (e.g.
            families fitted in internal coordinates); ``None``: those of ``results`` are reported.
        efficiency_fitted: whether the fit determined efficiency parameters (``None``: the family's
            ``predicts_efficiency``); False for a map without efficiency data.
    """

    family: AbstractCompressorFamily
    params: dict
    scales: Scales
    direction: str
    results: dict = field(default_factory=dict)
    nominal: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)
    map_name: str | None = None
    param_std: dict | None = None
    efficiency_fitted: bool | None = None

    @property
    def has_efficiency(self) -> bool:
        if self.efficiency_fitted is None:
            return bool(self.family.predicts_efficiency)
        return bool(self.efficiency_fitted and self.family.predicts_efficiency)

    @property
    def converged(self) -> bool:
        return all(bool(np.all(r.converged)) for r in self.results.values())

    def _call(self, method, speed, x):
        if is_traced(speed, x):  # inside the caller's jax.jit / grad / vmap: a traceable JAX expression
            return traced_call(getattr(self.family, method), (self.params, self.scales), speed, x)
        # numpy for the broadcasting and padding: eager jnp ops would compile once per input shape
        speed, x = np.broadcast_arrays(np.asarray(speed, float), np.asarray(x, float))
        shape = speed.shape
        if speed.size == 0:
            return np.zeros(shape)
        fn = _vmapped(self.family, method)
        out = _evaluate(lambda s, q: fn(self.params, self.scales, s, q), speed.ravel(), x.ravel())
        return np.asarray(out).reshape(shape)

    # The predict methods take arrays (broadcast together) in the map's units and return numpy arrays of
    # that shape; called with JAX tracers (inside jax.jit / grad / vmap) they return a JAX expression
    # instead, differentiable in speed and flow / pressure ratio (the project's differentiable maps).
    def predict_pressure_ratio(self, speed, mass_flow) -> np.ndarray:
        """Model II: pressure ratio at (corrected speed [map unit], corrected flow [kg/s])."""
        return self._call("pressure_ratio", speed, mass_flow)

    def predict_mass_flow(self, speed, pressure_ratio) -> np.ndarray:
        """Model I: corrected flow [kg/s] at (corrected speed [map unit], pressure ratio)."""
        return self._call("mass_flow", speed, pressure_ratio)

    def predict_efficiency(self, speed, mass_flow) -> np.ndarray:
        """Isentropic efficiency [-] at (corrected speed [map unit], corrected flow [kg/s])."""
        if not self.has_efficiency:
            why = ("the family does not predict efficiency" if not self.family.predicts_efficiency
                   else "the map it was fitted to has no efficiency data")
            raise FamilyError(f"this '{self.family.name}' fit has no efficiency model: {why}")
        return self._call("efficiency", speed, mass_flow)

    def flow_limits(self, speed) -> tuple[np.ndarray, np.ndarray]:
        if is_traced(speed):
            return traced_call(self.family.flow_limits, (self.params, self.scales), jnp.atleast_1d(speed).ravel())
        speed = np.atleast_1d(np.asarray(speed, float)).ravel()
        if speed.size == 0:
            return np.zeros(0), np.zeros(0)
        fn = _vmapped_limits(self.family)
        lo, hi = _evaluate(lambda s: fn(self.params, self.scales, s), speed)
        return np.asarray(lo), np.asarray(hi)

    def speed_line(self, speed: float, n: int = 60, flow_max: float | None = None) -> dict:
        """A predicted speed line from zero flow to the family's flow limit (or ``flow_max``).

        Returns ``{"speed", "mass_flow", "pressure_ratio", "efficiency"}`` arrays (efficiency None when the
        family does not predict it). Works for any speed, including below the map.
        """
        lo, hi = self.flow_limits(speed)
        lo, hi = float(lo[0]), float(hi[0])
        if flow_max is not None:
            hi = min(hi, flow_max)
        if not np.isfinite(hi):
            raise FamilyError(f"family '{self.family.name}' gives no flow limit: pass flow_max")
        q = np.linspace(lo, hi, n)
        s = np.full_like(q, speed)
        out = {"speed": s, "mass_flow": q, "pressure_ratio": self.predict_pressure_ratio(s, q)}
        out["efficiency"] = self.predict_efficiency(s, q) if self.has_efficiency else None
        return out

    def summary(self) -> dict:
        """Plain-data summary; efficiency parameters the fit did not determine (``has_efficiency``
        False) are ``None``, with their standard errors (:func:`unfitted_as_none`)."""
        params = jax.tree_util.tree_map(lambda a: np.asarray(a).tolist(), self.params)
        std = (jax.tree_util.tree_map(lambda a: np.asarray(a).tolist(), self.param_std)
               if self.param_std is not None else {k: r.param_std for k, r in self.results.items()})
        return {
            "family": self.family.name,
            "direction": self.direction,
            "converged": self.converged,
            "efficiency_fitted": self.has_efficiency,
            "params": unfitted_as_none(params, self.has_efficiency),
            "param_std": unfitted_as_none(std, self.has_efficiency),
            "nominal_scales": list(self.nominal),
            "notes": list(self.notes),
        }


def unfitted_as_none(tree: dict, has_efficiency: bool) -> dict:
    """``tree`` (a ``{"flow": ..., "eff": ...}`` dict of lists) with every ``eff`` value ``None`` when the
    efficiency was not fitted (so that defaults are never reported as fitted values)."""
    if has_efficiency or not isinstance(tree, dict) or "eff" not in tree:
        return tree

    def none(t):
        if isinstance(t, dict):
            return {k: none(v) for k, v in t.items()}
        return [none(v) for v in t] if isinstance(t, list) else None

    return dict(tree, eff=none(tree["eff"]))


# ---- the default joint fit --------------------------------------------------------------------------
def map_has_efficiency(m: CompressorMap) -> bool:
    """Whether a map has efficiency data to fit: an efficiency column with at least one value > 0 (0 marks
    padding rows without a measured efficiency). Families fit their efficiency parameters only then, and
    record it in :attr:`CompressorFit.efficiency_fitted`."""
    return m.efficiency is not None and bool(np.any(np.asarray(m.efficiency, float) > 0))


def map_arrays(m: CompressorMap) -> dict:
    """The per-point arrays a residual needs, as a pytree of float arrays."""
    eff = m.efficiency if m.efficiency is not None else np.zeros(m.n_points)
    eff_w = (eff > 0).astype(float) if m.efficiency is not None else np.zeros(m.n_points)
    return {
        "speed": jnp.asarray(m.speed),
        "mass_flow": jnp.asarray(m.mass_flow),
        "pressure_ratio": jnp.asarray(m.pressure_ratio),
        "efficiency": jnp.asarray(eff),
        "eff_weight": jnp.asarray(eff_w),
    }


@functools.lru_cache(maxsize=None)
def flow_residual(family: AbstractCompressorFamily, direction: str):
    """Residual of the flow fit: relative error of the predicted variable (cached per family)."""
    if direction == "II":

        def residual(flow_params, data):
            params = {"flow": flow_params, "eff": data["eff_params"]}
            pred = jax.vmap(family.pressure_ratio, in_axes=(None, None, 0, 0))(
                params, data["scales"], data["speed"], data["mass_flow"])
            return pred / data["pressure_ratio"] - 1.0

    else:

        def residual(flow_params, data):
            params = {"flow": flow_params, "eff": data["eff_params"]}
            pred = jax.vmap(family.mass_flow, in_axes=(None, None, 0, 0))(
                params, data["scales"], data["speed"], data["pressure_ratio"])
            return pred / data["mass_flow"] - 1.0

    return residual


@functools.lru_cache(maxsize=None)
def efficiency_residual(family: AbstractCompressorFamily):
    """Residual of the efficiency fit: error in efficiency (fraction), zero-weight padding points."""

    def residual(eff_params, data):
        params = {"flow": data["flow_params"], "eff": eff_params}
        pred = jax.vmap(family.efficiency, in_axes=(None, None, 0, 0))(
            params, data["scales"], data["speed"], data["mass_flow"])
        return (pred - data["efficiency"]) * data["eff_weight"]

    return residual


def fit_joint(family: AbstractCompressorFamily, m: CompressorMap, direction: str = "II", *,
              weights=None, max_steps: int = 300, **lsq_options) -> CompressorFit:
    """Joint fit: all flow parameters on all points, then all efficiency parameters on all points."""
    from jturbo.fitting import least_squares

    direction = family.check_direction(direction)
    scales, nominal = scales_for(m)
    p0 = family.init_params(m, scales)
    tr = family.transforms(p0) or {"flow": None, "eff": None}
    data = map_arrays(m)
    data["scales"] = scales
    data["eff_params"] = p0["eff"]
    res_flow = least_squares(flow_residual(family, direction), p0["flow"], data, weights=weights,
                             transform=tr["flow"], max_steps=max_steps, **lsq_options)
    params = {"flow": res_flow.params, "eff": p0["eff"]}
    results = {"flow": res_flow}
    eff_fitted = bool(family.predicts_efficiency and map_has_efficiency(m))
    if eff_fitted:
        data_e = dict(data)
        data_e["flow_params"] = res_flow.params
        del data_e["eff_params"]
        res_eff = least_squares(efficiency_residual(family), p0["eff"], data_e, transform=tr["eff"],
                                max_steps=max_steps, **lsq_options)
        params["eff"] = res_eff.params
        results["efficiency"] = res_eff
    fit = CompressorFit(family, params, scales, direction, results, nominal, map_name=m.meta.name,
                        efficiency_fitted=eff_fitted)
    if nominal:
        fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
    return fit

