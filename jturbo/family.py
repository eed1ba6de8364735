"""The one contract of every model family (compressor and turbine), its registry and its fitted result.

A *family* is a small immutable recipe: a frozen, hashable dataclass whose fields are options (e.g.
``alpha="speed"``). Compressor families (:class:`jturbo.compressor.base.AbstractCompressorFamily`) and
turbine families (:class:`jturbo.turbine.base.AbstractTurbineFamily`) both derive from
:class:`AbstractFamily`, which DECLARES every hook the rest of jturbo (the API, the lab, the CLI) may ask a
family for, each with its default, so that nothing is found by ``getattr`` probing:

========================  ==========================================================================
hook                      default / meaning
========================  ==========================================================================
``name``, ``kind``        registry name; ``"compressor"`` or ``"turbine"`` (set by the kind's base)
``directions``            Model I (flow from pressure / expansion ratio) and/or Model II (pressure
                          ratio from flow), spec 01 §1.6; ``default_direction`` is used when a fit
                          names none
``predicts_efficiency``   True
``description``           one line for ``jturbo families`` and the reports
``fit_procedure``         the family's own fit (abstract in the kind's base, which gives its default)
``fit_map``               ``fit_procedure``, then :meth:`apply_penalty` when the penalty is active
                          (:meth:`check_penalty` first, before the work); families with penalties
                          built into their own fit override ``fit_map``
``default_penalty``       ``PhysicsPenalty(0)``: the penalty when the caller gives none
``batched_refit``         False; True: :meth:`fit_masked_batch` fits many ``(map, fit_mask)`` problems in
                          one vmapped solve, with the same result as one fit after the other
``member_families``       ``()``: families this one fits inside its own fit (the lab fits them first,
                          in the same process, so that their fits are reused)
``flags_extrapolation``   False; True: :meth:`extrapolating` says where a prediction leaves the data
``relative_cost``         1.0: warm run time in a comparison relative to the cheap grey boxes (the lab
                          hands out the costliest work first)
``lab_options``           ``{}``: options the lab builds the family with when it is named
``fit_memory_bytes``      None: no estimate of the fit's peak memory (:mod:`jturbo.resources`)
========================  ==========================================================================

Fitting. :meth:`AbstractFamily.fit` is the one entry point, ``fit(m, direction, penalty=...)``: it resolves
the physics penalty (spec 02 §2.8) — a :class:`PhysicsPenalty` value passed the same way to every family;
``physics_weight=w`` is accepted as the short form of ``penalty=PhysicsPenalty(weight=w)`` — checks the
direction and calls :meth:`AbstractFamily.fit_map`. Nothing rewraps or patches a family's methods.

Why a frozen dataclass and not an ``eqx.Module``: a family is a *static* recipe. It is hashed and compared
(``==``) as a key of compiled programs and of reused fits (:mod:`jturbo.compressor.memo`), passed by name
to worker processes and pickled; its option fields (strings, ints, member families) must never become
traced pytree leaves, which is what an ``eqx.Module``'s fields are. Parameters, the only arrays, live in
the fit result, not in the family.

The fit result (:class:`FamilyFit`) is shared by :class:`jturbo.compressor.base.CompressorFit` and
:class:`jturbo.turbine.base.TurbineFit`: convergence, whether efficiency was fitted, and the plain-data
:meth:`FamilyFit.summary` (the ``params.json`` / ``--json`` object). :class:`Registry` is the one registry
helper: ``name -> "module:Class"``, the module imported on first use.
"""

from __future__ import annotations

import abc
import importlib
import inspect
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.errors import JturboError

DIRECTIONS = ("I", "II")


class FamilyError(JturboError, ValueError):
    """A family was asked for something it cannot do (e.g. a direction it has no inverse for)."""


# ---- the physics penalty ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PhysicsPenalty:
    """The physics-informed extrapolation penalties of spec 02 §2.8, as a value passed to ``fit``.

    ``weight`` [-] multiplies the penalty residuals on the virtual points outside the map (0: the plain
    fit, bit-identical to a fit without a penalty). How a family applies it: its own penalised fit (MLS,
    MLP, hybrid: :meth:`AbstractFamily.fit_map`), else the generic penalised polish of the compressor
    families (:mod:`jturbo.compressor.physics`); turbine families have none.
    """

    weight: float = 0.0

    def __post_init__(self):
        try:
            w = float(self.weight)
        except (TypeError, ValueError):
            raise FamilyError(f"physics_weight must be a number >= 0, got {self.weight!r}") from None
        if not (np.isfinite(w) and w >= 0.0):
            raise FamilyError(f"physics_weight must be a finite number >= 0, got {self.weight!r}")
        object.__setattr__(self, "weight", w)

    @property
    def active(self) -> bool:
        return self.weight > 0.0

    @classmethod
    def of(cls, value) -> "PhysicsPenalty | None":
        """``value`` as a penalty: None stays None, a number is the weight, a penalty is itself."""
        if value is None or isinstance(value, PhysicsPenalty):
            return value
        return cls(weight=value)


NO_PENALTY = PhysicsPenalty(0.0)


def normalise_direction(direction) -> str:
    """``"I"`` or ``"II"`` from ``"I"``, ``"1"``, ``"Model II"``, 2, ... (spec 01 §1.6)."""
    d = str(direction).upper().replace("MODEL", "").strip()
    if d in ("1", "I"):
        return "I"
    if d in ("2", "II"):
        return "II"
    raise FamilyError(f"unknown direction '{direction}' (expected 'I' or 'II')")


# ---- the contract -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AbstractFamily(abc.ABC):
    """Base of every model family: the hooks of the module docstring, each with its default."""

    name: ClassVar[str]
    kind: ClassVar[str] = ""
    directions: ClassVar[tuple[str, ...]] = ("II",)
    default_direction: ClassVar[str] = "II"
    predicts_efficiency: ClassVar[bool] = True
    description: ClassVar[str] = ""
    batched_refit: ClassVar[bool] = False
    flags_extrapolation: ClassVar[bool] = False
    relative_cost: ClassVar[float] = 1.0
    lab_options: ClassVar[Mapping[str, Any]] = MappingProxyType({})
    memory_reason: ClassVar[str] = ""

    # ---- fitting --------------------------------------------------------------------------------------
    def fit(self, m, direction: str | None = None, *, penalty: PhysicsPenalty | float | None = None,
            physics_weight: float | None = None, solver=None, **options):
        """Fit the family to map ``m`` in ``direction`` (default :attr:`default_direction`) with the physics
        ``penalty`` (default :meth:`default_penalty`; ``physics_weight=w`` is the same as
        ``penalty=PhysicsPenalty(weight=w)``); ``options`` go to the family's fit (e.g. ``max_steps``).

        ``solver``: a :class:`jturbo.fitting.SolverOptions` for every least-squares stage of the fit; its
        fields that are set (:meth:`~jturbo.fitting.SolverOptions.keywords`) reach the stages as the
        keyword options of the same names, and fields left ``None`` keep each stage's own tuned value (e.g.
        ``SolverOptions(rtol=1e-12)`` tightens every stage and keeps their step limits)."""
        penalty = self.resolve_penalty(penalty, physics_weight)
        direction = self.check_direction(self.default_direction if direction is None else direction)
        if solver is not None:
            options = self.merge_solver_options(solver, options)
        return self.fit_map(m, direction, penalty, **options)

    def merge_solver_options(self, solver, options: dict) -> dict:
        """``options`` with the set fields of ``solver`` (a :class:`jturbo.fitting.SolverOptions`) added
        as keyword options; a setting given both ways, or a solver setting this family's fit does not
        forward to its solver, raises :class:`FamilyError`."""
        if not callable(getattr(type(solver), "keywords", None)) or not hasattr(type(solver), "with_defaults"):
            raise FamilyError(f"{self.name}: solver must be a jturbo.fitting.SolverOptions, got {type(solver).__name__}")
        extra = solver.keywords()
        both = sorted(set(extra) & set(options))
        if both:
            raise FamilyError(f"{self.name}: {', '.join(both)} given both in solver= and as keyword options")
        named, var_kw = self.fit_options()
        refused = [k for k in extra if k not in named and not var_kw]
        if refused:
            raise FamilyError(f"{self.name}: its fit takes no solver options {refused} (its fit options: "
                              f"{', '.join(named) or 'none'})")
        return {**options, **extra}

    def fit_map(self, m, direction: str, penalty: PhysicsPenalty, **options):
        """The fit for a checked direction and a resolved penalty: :meth:`fit_procedure`, then
        :meth:`apply_penalty` when the penalty is active. Override for a fit with built-in penalties."""
        if not penalty.active:
            return self.fit_procedure(m, direction, **options)
        self.check_penalty(penalty)  # before the work
        return self.apply_penalty(self.fit_procedure(m, direction, **options), m, penalty)

    @abc.abstractmethod
    def fit_procedure(self, m, direction: str, **options):
        """The family's own fit without physics penalties (the kind's base gives the default)."""

    def check_penalty(self, penalty: PhysicsPenalty) -> None:
        """Raise :class:`FamilyError` when this family cannot apply the active ``penalty`` (default: this
        kind of family has no generic penalty)."""
        raise FamilyError(f"{self.kind} family '{self.name}' has no physics penalties (spec 02 §2.8 states "
                          f"them for compressor maps): physics_weight = {penalty.weight:g} cannot be applied")

    def apply_penalty(self, fit, m, penalty: PhysicsPenalty):
        """The fit refined with an active ``penalty`` (after :meth:`check_penalty` accepted it)."""
        self.check_penalty(penalty)
        return fit

    def default_penalty(self) -> PhysicsPenalty:
        """The penalty of a fit that is given none (families with a ``physics_weight`` option: that one)."""
        return NO_PENALTY

    def resolve_penalty(self, penalty=None, physics_weight=None) -> PhysicsPenalty:
        """The penalty a fit runs with (see :meth:`fit`)."""
        if penalty is not None and physics_weight is not None:
            raise FamilyError(f"{self.name}: give penalty= or physics_weight=, not both")
        resolved = PhysicsPenalty.of(penalty if penalty is not None else physics_weight)
        return self.default_penalty() if resolved is None else resolved

    def check_direction(self, direction) -> str:
        direction = normalise_direction(direction)
        if direction not in self.directions:
            supported = ", ".join(f"Model {d}" for d in self.directions)
            raise FamilyError(f"family '{self.name}' supports {supported} only, not Model {direction}")
        return direction

    def fit_options(self) -> tuple[list[str], bool]:
        """``(keyword options, takes solver options)`` of this family's fit: the keyword parameters of its
        own penalised :meth:`fit_map` when it has one, else of :meth:`fit_procedure`, and whether that
        takes ``**options`` (forwarded to the solver). Used by :func:`jturbo.api.check_options`."""
        own_map = type(self).fit_map is not AbstractFamily.fit_map
        hook = type(self).fit_map if own_map else type(self).fit_procedure
        skip = 4 if own_map else 3  # self, m, direction (, penalty)
        named, var_kw = [], False
        for i, (name, prm) in enumerate(inspect.signature(hook).parameters.items()):
            if prm.kind is prm.VAR_KEYWORD:
                var_kw = True
            elif i >= skip and prm.kind in (prm.KEYWORD_ONLY, prm.POSITIONAL_OR_KEYWORD):
                named.append(name)
        return named, var_kw

    # ---- the lab's hooks ------------------------------------------------------------------------------
    def fit_masked_batch(self, problems, direction: str) -> list:
        """Fits of ``(map, fit_mask)`` problems in one vmapped solve (``batched_refit`` families only)."""
        raise FamilyError(f"family '{self.name}' has no batched refit (batched_refit is False)")

    def member_families(self) -> tuple:
        """Families this one fits inside its own fit (default: none)."""
        return ()

    def extrapolating(self, params, scales, *point):
        """True where a prediction extrapolates (pure, scalars); ``flags_extrapolation`` families only."""
        raise FamilyError(f"family '{self.name}' does not say where it extrapolates")

    def fit_memory_bytes(self, n_points: int, n_lines: int) -> float | None:
        """Estimated peak memory of a fit [bytes] (:mod:`jturbo.resources`); None: no estimate."""
        return None


# ---- the registry -----------------------------------------------------------------------------------------
class Registry:
    """Family name -> ``"module:Class"`` of one kind of map, the module imported on first use.

    Adding a family is one module plus one line in the kind's table (``jturbo/<kind>/registry.py``);
    :meth:`with_families` gives a registry with extra lines (tests, plug-ins) without changing this one.
    """

    def __init__(self, kind: str, base: type, families: Mapping[str, str]):
        self.kind, self.base, self._families = kind, base, dict(families)

    def family_names(self) -> list[str]:
        return list(self._families)

    def family_class(self, name: str) -> type:
        try:
            target = self._families[name]
        except (KeyError, TypeError):
            raise FamilyError(f"unknown {self.kind} family '{name}'; known: {', '.join(self._families)}") from None
        module, cls = target.split(":")
        return getattr(importlib.import_module(module), cls)

    def get_family(self, name, **options):
        """The family registered as ``name`` (options are the family's dataclass fields); a family
        instance of this kind is returned as it is."""
        if isinstance(name, self.base):
            return name
        return self.family_class(name)(**options)

    def with_families(self, extra: Mapping[str, str]) -> "Registry":
        return Registry(self.kind, self.base, {**self._families, **extra})


# ---- the fit result ---------------------------------------------------------------------------------------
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


def _tolist(tree):
    return jax.tree_util.tree_map(lambda a: np.asarray(a).tolist(), tree)


@dataclass
class FamilyFit:
    """What a compressor and a turbine fit share: the leading fields ``family``, ``params``
    (``{"flow": ..., "eff": ...}``) and ``scales``, the record fields of :class:`FitRecord` (``results``:
    the :class:`jturbo.fitting.FitResult` of each stage, ``nominal``, ``notes``, ``map_name``,
    ``param_std``: None = those of ``results``, ``efficiency_fitted``: None = the family's
    ``predicts_efficiency``), a ``direction``, and the methods below.

    The field order of a kind's fit is its constructor's positional order, so it is assembled from these
    pieces by the bases' order (a dataclass collects the fields of its bases last-base-first):
    ``CompressorFit(FitRecord, DirectedFit)`` is (family, params, scales, direction, results, nominal,
    notes, map_name, param_std, efficiency_fitted); ``TurbineFit(FitRecord, FamilyFit)`` is (family,
    params, scales, results, ..., efficiency_fitted) followed by its own fields (``extra``,
    ``direction="I"``)."""

    family: AbstractFamily
    params: dict
    scales: Any

    # results, efficiency_fitted, param_std, notes, nominal: FitRecord's; direction: the kind's

    @property
    def has_efficiency(self) -> bool:
        if self.efficiency_fitted is None:
            return bool(self.family.predicts_efficiency)
        return bool(self.efficiency_fitted and self.family.predicts_efficiency)

    @property
    def converged(self) -> bool:
        return all(bool(np.all(r.converged)) for r in self.results.values())

    def require_efficiency(self) -> None:
        """Raise :class:`FamilyError` (saying why) when this fit has no efficiency model."""
        if not self.has_efficiency:
            why = ("the family does not predict efficiency" if not self.family.predicts_efficiency
                   else "the map it was fitted to has no efficiency data")
            raise FamilyError(f"this '{self.family.name}' fit has no efficiency model: {why}")

    def summary(self) -> dict:
        """Plain-data summary; efficiency parameters the fit did not determine (``has_efficiency``
        False) are ``None``, with their standard errors (:func:`unfitted_as_none`)."""
        std = (_tolist(self.param_std) if self.param_std is not None
               else {k: _tolist(r.param_std) for k, r in self.results.items()})
        return {
            "family": self.family.name,
            "direction": self.direction,
            "converged": self.converged,
            "efficiency_fitted": self.has_efficiency,
            "params": unfitted_as_none(_tolist(self.params), self.has_efficiency),
            "param_std": unfitted_as_none(std, self.has_efficiency),
            "nominal_scales": list(self.nominal),
            "notes": list(self.notes),
        }


@dataclass
class DirectedFit(FamilyFit):
    """A fit whose direction is its fourth positional field (the compressor fits)."""

    direction: str


@dataclass
class FitRecord:
    """The record fields every fit result carries after its leading ones (see :class:`FamilyFit`)."""

    results: dict = field(default_factory=dict)
    nominal: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)
    map_name: str | None = None
    param_std: dict | None = None
    efficiency_fitted: bool | None = None


# ---- traced predictions -------------------------------------------------------------------------------------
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
