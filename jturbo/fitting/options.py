"""``SolverOptions``: the solver settings of every fitting entry point, as one frozen, hashable value.

``least_squares``, ``fit_batch``, ``fit_ragged``, ``multistart``, ``odr``, :class:`BatchSolver` and the
scale-out layers take ``options=SolverOptions(...)`` (like an optimistix solver instance) instead of the
eight keywords they used to repeat:

=================  ===========================  ==========================================================
field              default (``None``)           meaning
=================  ===========================  ==========================================================
``method``         ``"lm"``                     ``"lm"`` (Levenberg-Marquardt), ``"gauss_newton"``,
                                                ``"adam"``, ``"lbfgs"`` (``odr``: always ``"lm"``)
``max_steps``      200                          iteration limit (int >= 0)
``rtol``           1e-10                        relative step / cost tolerance (spec: tests of
                                                :mod:`jturbo.fitting.levenberg_marquardt`)
``atol``           1e-12                        absolute step tolerance
``gtol``           1e-10                        scaled-gradient tolerance
``throw``          False                        raise :class:`jturbo.errors.FitError` when the fit failed
``covariance``     ``"auto"``                   covariance / rank / conditioning (auto: lm, gauss_newton)
``method_options`` ``()``                       static options of the method, a mapping or (name, value)
                                                pairs, e.g. ``{"loop": "fixed", "budget": 40}``
=================  ===========================  ==========================================================

A field left ``None`` means "the default of whoever solves": the fitting entry points fill it from the
table (:meth:`SolverOptions.resolved`); a model family's fit stage fills it with its own tuned value
(e.g. 300 steps) first (:meth:`SolverOptions.with_defaults`), so ``SolverOptions(rtol=1e-12)`` passed to
a family changes the tolerance of every stage and keeps each stage's step limit.

Static and dynamic parts. The value is hashable and compares by value, so it can be a static argument of
``jax.jit`` and part of the compiled-solver cache key; inside the fitting engine only ``method``,
``covariance`` and ``method_options`` select the compiled program, while ``max_steps`` and the
tolerances are passed to it as arrays (:class:`jturbo.fitting.kernel.Tolerances`): changing them does not
recompile.

The old keywords. ``least_squares(..., max_steps=50, rtol=1e-8)`` and the like still work in this release
and emit a :class:`DeprecationWarning` naming the ``SolverOptions`` to use (:func:`resolve_options`); they
will be removed in the next release. The library itself passes only ``options=``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from jturbo.errors import FitInputError

METHODS = ("lm", "gauss_newton", "adam", "lbfgs")

#: the value of every field when neither the caller nor a family stage set it
DEFAULTS = {"method": "lm", "max_steps": 200, "rtol": 1e-10, "atol": 1e-12, "gtol": 1e-10, "throw": False,
            "covariance": "auto", "method_options": ()}

#: the keywords the entry points took before ``options=`` (``solver_options`` is ``method_options`` now)
LEGACY_KEYWORDS = ("method", "max_steps", "rtol", "atol", "gtol", "throw", "covariance", "solver_options")


def _method_options(value) -> tuple:
    """``value`` (None, a mapping or (name, value) pairs) as sorted, hashable (name, value) pairs."""
    if value is None:
        return ()
    items = value.items() if isinstance(value, Mapping) else value
    try:
        pairs = tuple(sorted((str(k), v) for k, v in items))
        hash(pairs)
    except (TypeError, ValueError):
        raise FitInputError(f"method_options must be a mapping of names to hashable values, got {value!r}") from None
    return pairs


@dataclass(frozen=True)
class SolverOptions:
    """Solver settings of a fit (see the module docstring's table; ``None`` = the solver's default)."""

    method: str | None = None
    max_steps: int | None = None
    rtol: float | None = None
    atol: float | None = None
    gtol: float | None = None
    throw: bool | None = None
    covariance: bool | str | None = None
    method_options: Any = ()

    def __post_init__(self):
        object.__setattr__(self, "method_options", _method_options(self.method_options))
        if self.method is not None and self.method not in METHODS:
            raise FitInputError(f"method must be one of {METHODS}, got {self.method!r}")
        for name in ("rtol", "atol", "gtol"):
            v = getattr(self, name)
            if v is None:
                continue
            try:
                ok = bool(np.isfinite(v) and v >= 0)
            except TypeError:
                ok = False
            if not ok:
                raise FitInputError(f"{name} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.max_steps is not None:
            try:
                ok = int(self.max_steps) == self.max_steps and self.max_steps >= 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise FitInputError(f"max_steps must be an integer >= 0, got {self.max_steps!r}")
            object.__setattr__(self, "max_steps", int(self.max_steps))
        if self.covariance not in (None, True, False, "auto"):
            raise FitInputError(f"covariance must be True, False or 'auto', got {self.covariance!r}")
        if self.throw is not None:
            object.__setattr__(self, "throw", bool(self.throw))

    # ---- building -----------------------------------------------------------------------------------
    @classmethod
    def from_keywords(cls, **keywords) -> "SolverOptions":
        """The options of the old keyword names (:data:`LEGACY_KEYWORDS`; ``solver_options`` ->
        ``method_options``); for code whose own keyword interface carries solver settings (a family's
        ``fit(m, max_steps=...)``). An unknown name raises :class:`FitInputError`."""
        unknown = sorted(set(keywords) - set(LEGACY_KEYWORDS) - {"method_options"})
        if unknown:
            raise FitInputError(f"unknown solver option(s) {unknown}; known: {sorted(set(LEGACY_KEYWORDS))}")
        kw = dict(keywords)
        if "solver_options" in kw:
            if "method_options" in kw:
                raise FitInputError("give solver_options or method_options, not both")
            kw["method_options"] = kw.pop("solver_options")
        if kw.get("method_options") is None:
            kw.pop("method_options", None)
        return cls(**kw)

    def replace(self, **changes) -> "SolverOptions":
        """A copy with ``changes`` (field names)."""
        return dataclasses.replace(self, **changes)

    def with_defaults(self, **defaults) -> "SolverOptions":
        """A copy in which every field that is ``None`` here takes the value in ``defaults`` (a fit stage's
        own tuned values); fields set here win."""
        unknown = sorted(set(defaults) - set(DEFAULTS))
        if unknown:
            raise FitInputError(f"unknown solver option(s) {unknown}; known: {sorted(DEFAULTS)}")
        fill = {k: v for k, v in defaults.items() if getattr(self, k) is None}
        if "method_options" in defaults and not self.method_options:
            fill["method_options"] = defaults["method_options"]
        return dataclasses.replace(self, **fill) if fill else self

    def resolved(self) -> "SolverOptions":
        """Every ``None`` field filled from :data:`DEFAULTS` (what the fitting engine runs with)."""
        return self.with_defaults(**{k: v for k, v in DEFAULTS.items() if k != "method_options"})

    def keywords(self) -> dict:
        """The fields that are set (not ``None``, non-empty ``method_options``), as the old keyword names
        (``method_options`` -> ``solver_options``): what a family fit that takes keyword options gets."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name != "method_options" and getattr(self, f.name) is not None}
        if self.method_options:
            out["solver_options"] = dict(self.method_options)
        return out

    @property
    def method_options_dict(self) -> dict:
        return dict(self.method_options)


def resolve_options(options: SolverOptions | None, legacy: dict, where: str, *, stacklevel: int = 3) -> SolverOptions:
    """The resolved options of a call to ``where``: ``options``, or, from the deprecated keywords in
    ``legacy`` (one release; a :class:`DeprecationWarning` names the replacement), the same settings.
    Giving both raises :class:`FitInputError`; a keyword that was never an option raises ``TypeError``
    as Python does for an unknown keyword argument."""
    if options is not None and not isinstance(options, SolverOptions):
        raise FitInputError(f"{where}: options must be a jturbo.fitting.SolverOptions, got {type(options).__name__}")
    if not legacy:
        return (options or SolverOptions()).resolved()
    unknown = sorted(set(legacy) - set(LEGACY_KEYWORDS))
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword argument(s) {', '.join(map(repr, unknown))}")
    if options is not None:
        raise FitInputError(f"{where}: give options=SolverOptions(...) or the deprecated keywords "
                            f"{sorted(legacy)}, not both")
    converted = SolverOptions.from_keywords(**legacy)
    shown = ", ".join(f"{k}={v!r}" for k, v in sorted(converted.keywords().items())).replace("solver_options=",
                                                                                              "method_options=")
    warnings.warn(f"{where}: the keyword(s) {', '.join(sorted(legacy))} are deprecated and will be removed in the "
                  f"next release; pass options=SolverOptions({shown})", DeprecationWarning, stacklevel=stacklevel)
    return converted.resolved()
