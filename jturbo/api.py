"""The user-level API: ``jturbo.fit(map_or_path, family=..., direction=...)`` and in-map error metrics.

::

    import jturbo
    fit = jturbo.fit("gt35v_compressor.csv", family="canova", direction="II")
    fit.predict_pressure_ratio(speed, mass_flow)      # also predict_mass_flow / predict_efficiency
    fit.speed_line(20000.0)                           # a whole (extrapolated) speed line
    jturbo.api.in_map_metrics(fit, m)                 # errors on the map's own points

:func:`fit` dispatches on the map kind to that kind's family registry (``jturbo.<kind>.registry``:
``jturbo.compressor.registry``, ``jturbo.turbine.registry``; a kind without a registry gets a clear error).
Keyword options are split: the family's own options
(its dataclass fields, e.g. ``fit_margin=0.02`` or ``smooth="none"``) build the family, the rest
(e.g. ``max_steps``) go to its ``fit``.
"""

from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path

import numpy as np

from jturbo.errors import JturboError
from jturbo.maps import AbstractMap
from jturbo.metrics import error_stats
from jturbo.resources import check_fit_memory
from jturbo.program_memory import release_if_near_limit
from jturbo.runtime import enable_cache

#: default family and direction of each map kind
DEFAULT_FAMILY = {"compressor": "canova", "turbine": "canova_turbine"}
DEFAULT_DIRECTION = {"compressor": "II", "turbine": "I"}


def load_map(m):
    """A map object as it is, or read from a path (:func:`jturbo.io.read_map`)."""
    if isinstance(m, AbstractMap):
        return m
    if isinstance(m, (str, Path)):
        from jturbo.io import read_map

        return read_map(m)
    raise JturboError(f"expected a CompressorMap/TurbineMap or a path to a map file, got {type(m).__name__}")


def registry_for(kind: str):
    """The family registry module of a map kind (``jturbo.compressor.registry``, ...)."""
    name = f"jturbo.{kind}.registry"
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name in (name, f"jturbo.{kind}"):
            raise JturboError(f"no model families for {kind} maps are available yet ({name} does not exist); "
                              "fit a compressor map, or wait for the turbine families") from None
        raise


def family_for(kind: str, family, options: dict):
    """(family instance, remaining options) — the family's dataclass fields are taken from ``options``."""
    reg = registry_for(kind)
    if not isinstance(family, str):
        return reg.get_family(family), options
    cls_options = {}
    probe = reg.get_family(family)
    fields = {f.name for f in dataclasses.fields(probe)} if dataclasses.is_dataclass(probe) else set()
    rest = {}
    for k, v in options.items():
        (cls_options if k in fields else rest)[k] = v
    return (reg.get_family(family, **cls_options) if cls_options else probe), rest


#: keyword options of :func:`jturbo.fitting.least_squares` that a family's ``fit`` forwards to its solver
#: when it takes ``**options`` (the tolerances and the iteration cap; weights, transforms, free masks and
#: the method are the family's own business)
SOLVER_OPTIONS = ("max_steps", "rtol", "atol", "gtol")


def fit_option_names(fam, kind: str) -> tuple[list[str], list[str]]:
    """``(family options, fit options)`` a :func:`fit` call accepts for family instance ``fam``: the
    family's dataclass fields, and the keyword parameters of its ``fit`` (plus ``physics_weight`` for
    compressor families and, where ``fit`` takes ``**options``, the solver's :data:`SOLVER_OPTIONS`)."""
    fields = [f.name for f in dataclasses.fields(fam)] if dataclasses.is_dataclass(fam) else []
    named, var_kw = fam.fit_options()  # the contract's (jturbo.family.AbstractFamily.fit_options)
    extra = (["physics_weight", "penalty"] if kind == "compressor" else []) + (list(SOLVER_OPTIONS) + ["solver"] if var_kw else [])
    fit_opts = list(dict.fromkeys(named + extra))
    return fields, [k for k in fit_opts if k not in fields]


def check_options(fam, kind: str, options: dict) -> None:
    """A :class:`JturboError` naming every option of ``options`` that neither the family nor its fit knows,
    and the valid ones (instead of a raw ``TypeError`` from deep inside a fit, or an option silently
    ignored)."""
    fields, fit_opts = fit_option_names(fam, kind)
    unknown = [k for k in options if k not in fields and k not in fit_opts]
    if unknown:
        import difflib

        valid = fields + fit_opts
        def hint(k):
            close = difflib.get_close_matches(k, valid, 1)
            return f"'{k}' (did you mean '{close[0]}'?)" if close else f"'{k}'"

        hints = [hint(k) for k in unknown]
        raise JturboError(f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(hints)} for the "
                          f"{kind} family '{fam.name}'; family options: {', '.join(fields) or 'none'}; "
                          f"fit options: {', '.join(fit_opts) or 'none'}")


def fit(m, family: str | None = None, direction: str | None = None, **options):
    """Fit a model family to a map (object or path); returns the family's fit result (``CompressorFit``).

    Args:
        m: a :class:`~jturbo.maps.CompressorMap` (or, later, ``TurbineMap``) or a path to a map file.
        family: registry name (``jturbo families`` lists them) or a family instance; default per kind
            (:data:`DEFAULT_FAMILY`).
        direction: ``"II"`` (pressure ratio from flow) or ``"I"`` (flow from pressure ratio); default per
            kind (:data:`DEFAULT_DIRECTION`: II for compressors, I for turbines), or the family's only
            direction when it lacks that one (e.g. ``mlp_model1``: I).
        **options: family options (dataclass fields) and fit options (e.g. ``max_steps``;
            ``physics_weight`` for compressor maps: the physics penalties of
            :mod:`jturbo.compressor.physics`, 0 = the plain fit). An option neither knows raises a
            :class:`~jturbo.errors.JturboError` that lists the valid ones (:func:`check_options`).

    The first call switches JAX's persistent compilation cache on (:func:`jturbo.runtime.enable_cache`:
    ``~/.cache/jturbo/jax`` unless ``$JTURBO_CACHE_DIR`` or a folder already given to JAX says otherwise;
    ``JTURBO_NO_CACHE=1``: off), so the next process loads the compiled solver instead of compiling it.
    """
    enable_cache()
    release_if_near_limit()  # a long-lived session must not reach the memory-map limit (jturbo.program_memory)
    m = load_map(m)
    family = DEFAULT_FAMILY.get(m.kind) if family is None else family
    if options.get("physics_weight") and m.kind != "compressor":
        raise JturboError(f"physics_weight applies to compressor maps (spec 02 §2.8), not to a {m.kind} map")
    fam, rest = family_for(m.kind, family, options)
    check_options(fam, m.kind, rest)
    check_fit_memory(fam, m)  # before the work: a fit that cannot fit in memory says so (jturbo.resources)
    if direction is None:
        direction = DEFAULT_DIRECTION.get(m.kind, "II")
        dirs = tuple(getattr(fam, "directions", ()) or ())
        if dirs and direction not in dirs:  # e.g. a Model-I-only family: its only direction
            direction = dirs[0]
    return fam.fit(m, direction, **rest)


def in_map_metrics(result, m) -> list[dict]:
    """Error statistics of a fit on the map's own points (:func:`jturbo.metrics.error_stats`).

    One entry per output, ``{"output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n"}``:
    ``pressure_ratio`` (Model II compressor fits) or ``mass_flow`` (Model I fits, and turbine fits: flow
    from expansion ratio) as relative errors in %, and ``efficiency`` as absolute errors in percentage
    points (points with a measured efficiency > 0, when the fit predicts efficiency). Raises a
    :class:`~jturbo.errors.JturboError` subclass if a prediction is not finite.
    """
    m = load_map(m)
    speed, flow, ratio = (np.asarray(a, float) for a in (m.speed, m.mass_flow, m.ratio))
    if m.kind == "turbine":
        vane = np.zeros(m.n_points) if m.vane_position is None else np.asarray(m.vane_position, float)
        pred_flow = result.predict_mass_flow(speed, ratio, vane)
        pred_eff = (lambda ok: result.predict_efficiency(speed[ok], ratio[ok], vane[ok]))
        out = [{"output": "mass_flow", **error_stats(pred_flow, flow, kind="relative")}]
    else:
        pred_eff = (lambda ok: result.predict_efficiency(speed[ok], flow[ok]))
        if result.direction == "II":
            out = [{"output": "pressure_ratio",
                    **error_stats(result.predict_pressure_ratio(speed, flow), ratio, kind="relative")}]
        else:
            out = [{"output": "mass_flow",
                    **error_stats(result.predict_mass_flow(speed, ratio), flow, kind="relative")}]
    if getattr(result, "has_efficiency", False) and m.efficiency is not None:
        ok = np.asarray(m.efficiency) > 0
        if np.any(ok):
            out.append({"output": "efficiency",
                        **error_stats(pred_eff(ok), np.asarray(m.efficiency, float)[ok], kind="absolute")})
    return out
