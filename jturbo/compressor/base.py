"""The contract every compressor map family honours (spec 02), on the shared :mod:`jturbo.family` one.

A family is a small immutable recipe (a frozen, hashable dataclass whose fields are options such as
``alpha="speed"``). It knows its name, which directions it supports (Model I: flow from pressure ratio,
Model II: pressure ratio from flow; spec 01 §1.6) and whether it predicts efficiency, and provides:

- ``init_params(m, scales)``: deterministic, data-driven, physically sensible initial parameters;
- pure predict functions of ``(params, scales, speed, x)`` on scalars (vmapped by :class:`CompressorFit`):
  ``pressure_ratio`` (Model II), ``mass_flow`` (Model I) and ``efficiency``;
- ``fit_procedure(m, direction)``: by default the joint fit of :func:`fit_joint` (flow parameters by
  weighted least squares of the relative error in the predicted variable, then efficiency parameters by
  least squares of the error in efficiency points); staged or ODR families override it. A family never
  contains an optimiser loop: it calls :mod:`jturbo.fitting`.

Fitting goes through ``fit(m, direction, penalty=PhysicsPenalty(weight=w))`` of :mod:`jturbo.family`
(``physics_weight=w`` is the same): an active penalty adds the physics-informed extrapolation penalties
of spec 02 §2.8 as a polish of the family's own fit (:meth:`AbstractCompressorFamily.apply_penalty`,
:mod:`jturbo.compressor.physics`); families with the penalties built into their own fit (MLS, MLP,
hybrid) override ``fit_map`` instead. Weight 0 (the default) leaves the fit untouched.

Families that keep the default joint fit may declare ``batched_refit = True``: the lab then fits all
protocol splits of a map as one vmapped solve (:mod:`jturbo.compressor.joint_batch`), same result.

Parameters are a dict ``{"flow": pytree, "eff": pytree}`` so that the two fits are separate problems.
Constraints are parameter transforms (``transforms()``), not clipping.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import jax.numpy as jnp

from jturbo.compressor import joint_batch, physics
from jturbo.compressor.fitted import (  # noqa: F401  (the fitted model, re-exported: its public home)
    PREDICT_BUCKETS,
    PREDICT_CHUNK,
    PREDICT_CHUNKS,
    CompressorFit,
    efficiency_residual,
    flow_residual,
    map_arrays,
    map_has_efficiency,
)
from jturbo.compressor.scales import Scales, scales_for
from jturbo.family import (  # noqa: F401  (re-exported for the families)
    DIRECTIONS,
    AbstractFamily,
    FamilyError,
    PhysicsPenalty,
    is_traced,
    normalise_direction,
    traced_call,
    unfitted_as_none,
)
from jturbo.maps import CompressorMap


@dataclass(frozen=True)
class AbstractCompressorFamily(AbstractFamily):
    """Base of all compressor families (see module docstring)."""

    kind = "compressor"
    directions = ("II",)
    default_direction = "II"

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

    # ---- fitting ------------------------------------------------------------------------------
    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
        """The family's own fit (default: :func:`fit_joint`)."""
        return fit_joint(self, m, direction, **options)

    def check_penalty(self, penalty: PhysicsPenalty) -> None:
        """Families without Model II raise :class:`FamilyError` (the penalties are stated on pressure ratio)."""
        if "II" not in self.directions:
            raise FamilyError(f"family '{self.name}' has no Model II (pressure ratio from flow): "
                              f"physics_weight = {penalty.weight:g} cannot be applied (the penalties of spec 02 §2.8 "
                              "are stated on pressure ratio); use physics_weight = 0")

    def apply_penalty(self, fit: CompressorFit, m: CompressorMap, penalty: PhysicsPenalty) -> CompressorFit:
        """The generic penalised polish of :func:`jturbo.compressor.physics.refine_with_physics`."""
        self.check_penalty(penalty)
        return physics.refine_with_physics(fit, m, penalty.weight)

    def fit_masked_batch(self, problems, direction: str) -> list[CompressorFit]:
        """The default joint fit of every ``(map, fit_mask)`` problem as one vmapped solve per stage
        (:func:`jturbo.compressor.joint_batch.fit_joint_batch`); only for ``batched_refit`` families,
        which keep :func:`fit_joint` as their procedure."""
        if not self.batched_refit:
            return super().fit_masked_batch(problems, direction)
        return joint_batch.fit_joint_batch(self, problems, self.check_direction(direction))


# ---- the default joint fit --------------------------------------------------------------------------
def fit_joint(family: AbstractCompressorFamily, m: CompressorMap, direction: str = "II", *,
              weights=None, max_steps: int = 300, **lsq_options) -> CompressorFit:
    """Joint fit: all flow parameters on all points, then all efficiency parameters on all points."""
    from jturbo.fitting import SolverOptions, least_squares

    direction = family.check_direction(direction)
    scales, nominal = scales_for(m)
    p0 = family.init_params(m, scales)
    tr = family.transforms(p0) or {"flow": None, "eff": None}
    data = map_arrays(m)
    data["scales"] = scales
    data["eff_params"] = p0["eff"]
    res_flow = least_squares(flow_residual(family, direction), p0["flow"], data, weights=weights,
                             transform=tr["flow"],
                             options=SolverOptions.from_keywords(max_steps=max_steps, **lsq_options))
    params = {"flow": res_flow.params, "eff": p0["eff"]}
    results = {"flow": res_flow}
    eff_fitted = bool(family.predicts_efficiency and map_has_efficiency(m))
    if eff_fitted:
        data_e = dict(data)
        data_e["flow_params"] = res_flow.params
        del data_e["eff_params"]
        res_eff = least_squares(efficiency_residual(family), p0["eff"], data_e, transform=tr["eff"],
                                options=SolverOptions.from_keywords(max_steps=max_steps, **lsq_options))
        params["eff"] = res_eff.params
        results["efficiency"] = res_eff
    fit = CompressorFit(family, params, scales, direction, results, nominal, map_name=m.meta.name,
                        efficiency_fitted=eff_fitted)
    if nominal:
        fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
    return fit

