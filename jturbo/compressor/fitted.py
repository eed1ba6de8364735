"""A fitted compressor family (:class:`CompressorFit`) and the residuals of the default joint fit.

Kept apart from :mod:`jturbo.compressor.base` (the family contract) so that the modules that refine or
batch fits (:mod:`jturbo.compressor.physics`, :mod:`jturbo.compressor.joint_batch`) import the fitted
model without importing the contract that calls them.

:class:`CompressorFit` vectorises a family's pure predict functions of ``(params, scales, speed, x)`` on
scalars (``jax.vmap``), padding and chunking the inputs as described at :data:`PREDICT_CHUNK`; called with
JAX tracers it returns a traceable expression instead (:func:`jturbo.family.traced_call`). The residuals
(:func:`flow_residual`: relative error of the predicted variable, pressure ratio for Model II and flow
for Model I; :func:`efficiency_residual`: error in efficiency fraction, weight 0 on padding points) are
cached per family so that their identity, and hence their compiled solver, is stable.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.family import AbstractFamily, DirectedFit, FamilyError, FitRecord, is_traced, traced_call
from jturbo.maps import CompressorMap
from jturbo.padding import chunked_size, pad_to


# ---- the fitted model -----------------------------------------------------------------------------
@functools.lru_cache(maxsize=128)
def _vmapped(family: AbstractFamily, method: str):
    fn = getattr(family, method)
    return jax.jit(jax.vmap(fn, in_axes=(None, None, 0, 0)))


@functools.lru_cache(maxsize=128)
def _vmapped_limits(family: AbstractFamily):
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
    return chunked_size(n, PREDICT_CHUNK, PREDICT_CHUNKS, PREDICT_BUCKETS)


def _evaluate(fn, *arrays):
    """``fn`` (a vmapped, jitted prediction taking 1-D arrays) on equal-length numpy arrays, padded and
    chunked as described at :data:`PREDICT_CHUNK`; numpy output(s) of length n. Chunks run one after the
    other, each finished before the next is dispatched (one XLA execution at a time)."""
    n = arrays[0].shape[0]
    size = _predict_bucket(n)
    if size > n:
        arrays = [pad_to(a, size) for a in arrays]
    step = PREDICT_CHUNK if size <= PREDICT_CHUNK * PREDICT_CHUNKS else size
    parts = [jax.tree_util.tree_map(np.asarray, fn(*(jnp.asarray(a[i:i + step]) for a in arrays)))
             for i in range(0, size, step)]
    if len(parts) == 1:
        return jax.tree_util.tree_map(lambda x: x[:n], parts[0])
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:n], *parts)


@dataclass
class CompressorFit(FitRecord, DirectedFit):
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

    # the fields (in this order): family, params, scales (Scales), direction; results, nominal, notes,
    # map_name, param_std, efficiency_fitted (jturbo.family.DirectedFit and FitRecord)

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
        self.require_efficiency()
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


@functools.lru_cache(maxsize=128)
def flow_residual(family: AbstractFamily, direction: str):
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


@functools.lru_cache(maxsize=128)
def efficiency_residual(family: AbstractFamily):
    """Residual of the efficiency fit: error in efficiency (fraction), zero-weight padding points."""

    def residual(eff_params, data):
        params = {"flow": data["flow_params"], "eff": eff_params}
        pred = jax.vmap(family.efficiency, in_axes=(None, None, 0, 0))(
            params, data["scales"], data["speed"], data["mass_flow"])
        return (pred - data["efficiency"]) * data["eff_weight"]

    return residual
