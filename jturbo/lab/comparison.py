"""The one-process engine of :func:`jturbo.lab.compare.compare` (spec 08): the comparison's data types,
how the families are resolved, fitted and judged, the sanity rows and the ranking.

:mod:`jturbo.lab.compare` is the entry point (and its docstring the description of how a comparison
runs); :mod:`jturbo.lab.parallel` runs this engine in worker processes. Both import this module, which
imports neither.
"""


from __future__ import annotations

import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from jturbo.errors import JturboError
from jturbo.family import AbstractFamily
from jturbo.interrupts import reraise_if_interrupted
from jturbo.lab import judge
from jturbo.lab.protocols import POINT_PROTOCOLS, Plan, Split, plans as make_plans, resolve_protocols
from jturbo.maps import AbstractMap
from jturbo.program_memory import release_if_near_limit
from jturbo.resources import InsufficientMemoryError, check_fit_memory

METRIC_KEYS = ("family", "protocol", "output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n")
#: ``value``: the number of the band-calibration rows (:mod:`jturbo.lab.calibration`; NaN in the others)
METRIC_COLUMNS = METRIC_KEYS + ("status", "message", "converged", "n_fits", "value")
SANITY_KEYS = ("family", "check", "value", "passed")
SANITY_COLUMNS = SANITY_KEYS + ("status", "message")
RESIDUAL_COLUMNS = ("family", "protocol", "fold", "point", "line", "speed", "flow", "ratio", "output", "error")
EXTRAPOLATION_PROTOCOLS = ("drop_lowest", "drop_two_lowest", "drop_highest", "loso")
STATUSES = ("ok", "degenerate", "failed", "not_applicable")
#: statuses of a sanity row (see the module docstring)
SANITY_STATUSES = ("ok", "violated", "degenerate", "failed", "not_applicable")
DIRECTIONS = ("auto", "I", "II")
#: what the ranking orders by (:func:`ranking_table`)
RANK_BY = ("score", "interval")


class CompareError(JturboError, ValueError):
    """Bad arguments to :func:`compare` (unknown family, direction, ...)."""


# ---- families ---------------------------------------------------------------------------------------
@dataclass
class FamilyEntry:
    """A family to compare: its name and the family object, or the error that prevented building it."""

    name: str
    family: object | None
    error: str | None = None
    by_name: bool = False  # built from the registry by name (so a worker process can build it too)
    options: dict = field(default_factory=dict)  # the lab_options it was built with (by name only)


def lab_options(kind: str, name: str) -> dict:
    """The options the lab builds the registry family ``name`` with (its contract's ``lab_options``,
    :mod:`jturbo.family`; recorded in ``Comparison.settings``; families passed as objects are used as
    they are)."""
    from jturbo.api import registry_for

    return dict(registry_for(kind).family_class(name).lab_options)


def registered_families(kind: str) -> list[str]:
    """Names in the family registry of a map kind (empty when that kind has no registry yet)."""
    from jturbo.api import registry_for

    try:
        return list(registry_for(kind).family_names())
    except JturboError:
        return []


def resolve_families(kind: str, spec="all") -> list[FamilyEntry]:
    """Families from ``"all"`` (the registry of ``kind``), ``"a,b"``, or a list of names/family objects.

    A registered family that fails to build is kept, with its error (it is reported as failing).
    """
    from jturbo.api import registry_for

    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "all"):
        names = registered_families(kind)
        if not names:
            raise CompareError(f"no model families are registered for {kind} maps")
        items: list = names
    elif isinstance(spec, str):
        items = [s.strip() for s in spec.split(",") if s.strip()]
    else:
        items = list(spec)
    if not items:
        raise CompareError("no family named (expected 'all' or a comma-separated list of family names)")
    out, seen = [], set()
    for item in items:
        if not isinstance(item, str):
            if not isinstance(item, AbstractFamily):
                raise CompareError(f"{item!r} is not a model family (expected a registered family name or an "
                                   "instance of a jturbo.family.AbstractFamily subclass)")
            name = item.name
            entry = FamilyEntry(name, item)
        else:
            name = item
            known = registered_families(kind)
            if name not in known:
                raise CompareError(f"unknown {kind} family '{name}' (registered: {', '.join(known) or 'none'})")
            try:
                opts = lab_options(kind, name)
                entry = FamilyEntry(name, registry_for(kind).get_family(name, **opts), by_name=True, options=opts)
            except Exception as e:  # a broken family module must not stop the comparison
                reraise_if_interrupted(e)
                entry = FamilyEntry(name, None, f"could not build the family: {type(e).__name__}: {e}", True)
        if name in seen:
            continue
        seen.add(name)
        out.append(entry)
    return out


def _fit_direction(family, direction: str) -> tuple[str | None, str]:
    """(direction to fit, reason when not applicable)."""
    dirs = tuple(family.directions)
    if direction == "auto":
        return ("II" if "II" in dirs else dirs[0]), ""
    if direction not in dirs:
        return None, f"the family supports Model {', '.join(dirs)} only, not Model {direction}"
    return direction, ""


# ---- results ----------------------------------------------------------------------------------------
@dataclass
class FoldFit:
    """One fit of a protocol: the split, the fitted model (``None`` if it failed), the error, timings."""

    split: Split
    fit: object | None
    error: str | None = None
    seconds: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.fit is not None and self.error is None

    @property
    def converged(self) -> bool | None:
        if self.fit is None:
            return None
        c = getattr(self.fit, "converged", None)
        return None if c is None else bool(c)


@dataclass
class FamilyRun:
    """All fits of one family on one map (by protocol), how they ran, and the family's notes."""

    name: str
    family: object | None
    direction: str | None
    folds: dict[str, list[FoldFit]] = field(default_factory=dict)
    mode: str = "loop"
    seconds: float = 0.0
    error: str | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class Comparison:
    """The outcome of :func:`compare` (plain data; see the module docstring).

    Attributes:
        map: the map compared on.
        metrics: tidy DataFrame, :data:`METRIC_COLUMNS` (one row per family x protocol x output).
        sanity: DataFrame, :data:`SANITY_COLUMNS` (one row per family x check).
        residuals: long DataFrame of every judged point's error, :data:`RESIDUAL_COLUMNS`.
        runs: ``{family name: FamilyRun}`` with the fitted models of every protocol and fold.
        plans: ``{protocol: Plan}``.
        failures: list of ``{"family", "protocol", "what", "message"}``.
        settings: the options the comparison ran with.
        timings: seconds per family (fits, judging) and in total.
        grids: ``{family: predictions on the physics grid}`` where the lab evaluated them itself.
        curves: ``{family: the numbers the figures draw}`` (:mod:`jturbo.lab.curves`).
    """

    map: AbstractMap
    metrics: pd.DataFrame
    sanity: pd.DataFrame
    residuals: pd.DataFrame
    runs: dict[str, FamilyRun]
    plans: dict[str, Plan]
    failures: list[dict]
    settings: dict
    timings: dict
    grids: dict = field(default_factory=dict)
    curves: dict = field(default_factory=dict)

    @property
    def families(self) -> list[str]:
        return list(self.runs)

    @property
    def protocols(self) -> list[str]:
        return list(self.plans)

    def fit(self, family: str, protocol: str = "in_map", fold: int = 0):
        """The fitted model of ``family`` under ``protocol`` (fold ``fold`` for ``loso``)."""
        run = self.runs[family]
        key = "in_map" if protocol == "physics" and "physics" not in run.folds else protocol
        folds = run.folds.get(key)
        if not folds:
            raise KeyError(f"no fit of '{family}' under protocol '{protocol}'")
        return folds[fold].fit

    def ranking(self, rank_by: str | None = None) -> pd.DataFrame:
        """One row per family, best first (see the module docstring for the rule; ``rank_by``: ``"score"``
        or ``"interval"``, default the comparison's ``settings["rank_by"]``)."""
        return ranking_table(self, rank_by)

    def to_json_dict(self) -> dict:
        """``{"metrics": [...], "sanity": [...], "protocols": [...], "failures": [...], "ranking": [...],
        "map": {...}}`` (``ranking``: :func:`ranking_records`); non-finite numbers become ``None`` (JSON
        ``null``)."""

        def clean(v):
            if isinstance(v, (bool, np.bool_)):
                return bool(v)
            if isinstance(v, (np.integer,)):
                return int(v)
            if isinstance(v, (float, np.floating)):
                return float(v) if np.isfinite(v) else None
            if v is None or (isinstance(v, float) and np.isnan(v)):
                return None
            return v

        def records(df, cols):
            return [{c: clean(r[c]) for c in cols} for r in df.to_dict("records")]

        return {
            "metrics": records(self.metrics, METRIC_COLUMNS),
            "sanity": records(self.sanity, SANITY_COLUMNS),
            "protocols": [p.record() for p in self.plans.values()],
            "failures": self.failures,
            "ranking": ranking_records(self),
            "map": {"name": self.map.meta.name, "source": self.map.meta.source, "kind": self.map.kind,
                    "n_points": self.map.n_points, "n_speed_lines": self.map.n_lines},
        }


# ---- running the fits ---------------------------------------------------------------------------------
def _message(e: BaseException) -> str:
    """One line saying what a failed step raised. Every place that records a failure formats it here first,
    so a signal hidden in ``e`` (:func:`jturbo.interrupts.reraise_if_interrupted`) stops the comparison
    instead of being recorded as a failed fit."""
    reraise_if_interrupted(e)
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0] if text else ''}".rstrip(": ")


def _fit_one(family, sub: AbstractMap, direction: str, physics_weight: float = 0.0):
    from jturbo.compressor.memo import fit_once

    if physics_weight > 0:  # the penalised fit (spec 02 §2.8); weight 0 is the plain fit, unchanged
        return fit_once(family, sub, direction, physics_weight=physics_weight)
    return fit_once(family, sub, direction)


def _check_fit(fit) -> str | None:
    """A fit whose parameters are not finite is a failed fit."""
    import jax

    leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(getattr(fit, "params", {}))]
    bad = [x for x in leaves if np.issubdtype(x.dtype, np.number) and not np.all(np.isfinite(x))]
    return "the fitted parameters contain NaN/inf" if bad else None


def _run_family(entry: FamilyEntry, m: AbstractMap, splits: list[tuple[str, Split]], direction: str,
                batch: bool, physics_weight: float = 0.0) -> FamilyRun:
    run = FamilyRun(entry.name, entry.family, None)
    if entry.family is None:
        run.error = entry.error
        return run
    fit_dir, why = _fit_direction(entry.family, direction)
    run.direction = fit_dir
    if fit_dir is None:
        run.error = why
        return run
    try:  # a family whose fit cannot fit in this machine's memory fails with the reason, before the work
        check_fit_memory(entry.family, m)
    except InsufficientMemoryError as e:
        run.error = str(e)
        return run
    t0 = time.perf_counter()
    fits: list[FoldFit] | None = None
    if batch and m.kind == "compressor" and len(splits) > 1 and physics_weight == 0:
        from jturbo.lab import batched

        mode = batched.batch_mode(entry.family)
        if mode is not None:
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    models = batched.fit_masked(entry.family, [(m, s.fit) for _, s in splits], fit_dir)
                dt = (time.perf_counter() - t0) / len(splits)
                fits = [FoldFit(s, f, _check_fit(f), dt) for (_, s), f in zip(splits, models)]
                run.mode = f"batched ({mode}, {len(splits)} fits in one vmapped solve)"
                run.notes += sorted({str(w.message) for w in caught})
            except Exception as e:  # fall back to one fit after the other
                run.notes.append(f"batched fit failed ({_message(e)}); fitted one by one")
                fits = None
    if fits is None:
        from jturbo.compressor import memo

        run.mode = "loop"
        fits = []
        before = memo.stats()
        reused = 0
        for _, s in splits:
            t1 = time.perf_counter()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    misses = memo.stats()["misses"]
                    f = _fit_one(entry.family, m.select(s.fit), fit_dir, physics_weight)
                    reused += memo.stats()["misses"] == misses  # no new fit: an equal training set's
                    fits.append(FoldFit(s, f, _check_fit(f), time.perf_counter() - t1))
                except Exception as e:  # a failing family is reported, never fatal
                    fits.append(FoldFit(s, None, _message(e), time.perf_counter() - t1))
            for w in caught:
                msg = str(w.message)
                if msg not in run.notes:
                    run.notes.append(msg)
        members = memo.stats()["hits"] - before["hits"] - reused
        if reused or members:
            run.mode = (f"loop ({len(splits) - reused} fits; {reused} equal training sets reused"
                        + (f"; {members} member fits reused" if members else "") + ")")
    for (protocol, _), ff in zip(splits, fits):
        run.folds.setdefault(protocol, []).append(ff)
    run.seconds = time.perf_counter() - t0
    # the notes of the fit on the most points (the in-map fit when it runs): the other folds repeat them
    main = max(fits, key=lambda ff: int(np.sum(ff.split.fit)))
    for note in getattr(main.fit, "notes", None) or []:
        if note not in run.notes:
            run.notes.append(note)
    return run


# ---- judging -------------------------------------------------------------------------------------
def degenerate_message(reasons: list[str], keep: int = 3) -> str:
    """``"degenerate: r1; r2; r3 (+ n more)"``: the message of a degenerate row."""
    more = f" (+ {len(reasons) - keep} more)" if len(reasons) > keep else ""
    return "degenerate: " + "; ".join(reasons[:keep]) + more


def _row(family, protocol, output, status, message="", stats=None, converged=None, n_fits=0) -> dict:
    stats = stats or {"mean_pct": np.nan, "std_pct": np.nan, "rms_pct": np.nan, "max_pct": np.nan, "n": 0}
    return {"family": family, "protocol": protocol, "output": output, **stats, "status": status,
            "message": message, "converged": converged, "n_fits": n_fits, "value": np.nan}


def _judge_protocol(run: FamilyRun, m: AbstractMap, protocol: str, plan: Plan, norm, cache: dict,
                    rows: list, residual_rows: list, failures: list):
    outputs = judge.supported_outputs(run.family, m.kind) if run.family is not None else {
        o: "" for o in judge.OUTPUTS}
    if m.kind == "turbine":
        outputs.pop("pressure_ratio", None)
    if not plan.applicable:
        for o in outputs:
            rows.append(_row(run.name, protocol, o, "not_applicable", plan.reason))
        return
    if run.error is not None:
        status = "not_applicable" if run.direction is None and run.family is not None else "failed"
        for o in outputs:
            rows.append(_row(run.name, protocol, o, status, run.error))
        if status == "failed":
            failures.append({"family": run.name, "protocol": protocol, "what": "family", "message": run.error})
        return
    folds = run.folds[protocol]
    bad = [ff for ff in folds if not ff.ok]
    converged = all(bool(ff.converged) for ff in folds if ff.converged is not None)
    if bad:
        msg = "; ".join(f"{ff.split.label}: {ff.error}" for ff in bad[:3])
        msg = f"fit failed ({len(bad)} of {len(folds)} fits): {msg}"
        failures.append({"family": run.name, "protocol": protocol, "what": "fit", "message": msg})
        for o in outputs:
            rows.append(_row(run.name, protocol, o, "failed", msg, converged=False, n_fits=len(folds)))
        return
    per_output: dict[str, list] = {o: [] for o in outputs}
    errors_of: dict[str, str] = {}
    degenerate_of: dict[str, list[str]] = {}
    for k, ff in enumerate(folds):
        key = id(ff.fit)
        if key not in cache:
            try:
                cache[key] = judge.pointwise_errors(ff.fit, m, norm)
            except Exception as e:
                reraise_if_interrupted(e)
                cache[key] = e
        errs = cache[key]
        if isinstance(errs, Exception):
            errors_of.setdefault("*", f"{ff.split.label}: prediction raised {_message(errs)}")
            continue
        idx = ff.split.judge_index
        try:
            deg = judge.degeneracy_checks(ff.fit, m, idx, errs)
        except Exception as e:  # never silently "ok": a prediction the checks cannot evaluate is suspect
            deg = {o: [f"{ff.split.label}: the degeneracy checks raised {_message(e)}"] for o in errs}
        for o in outputs:
            if o not in errs:
                continue
            e, valid = errs[o]
            sel = idx[valid[idx]]
            per_output[o].append((k, sel, e[sel]))
            degenerate_of.setdefault(o, []).extend(deg.get(o, []))
    speed, flow, ratio, line = (np.asarray(a) for a in (m.speed, m.flow, m.ratio, m.line))
    for o, reason in outputs.items():
        if reason:
            rows.append(_row(run.name, protocol, o, "not_applicable", reason, converged=converged,
                             n_fits=len(folds)))
            continue
        if "*" in errors_of:
            msg = errors_of["*"]
            rows.append(_row(run.name, protocol, o, "failed", msg, converged=converged, n_fits=len(folds)))
            failures.append({"family": run.name, "protocol": protocol, "what": o, "message": msg})
            continue
        parts = per_output[o]
        if not parts:
            why = ("the map has no efficiency data" if o == "efficiency" and m.efficiency is None
                   else "the fitted model does not predict it" if o == "efficiency" else "no judged points")
            rows.append(_row(run.name, protocol, o, "not_applicable", why, converged=converged, n_fits=len(folds)))
            continue
        e = np.concatenate([p[2] for p in parts])
        sel = np.concatenate([p[1] for p in parts])
        for k, s_idx, vals in parts:
            for i, v in zip(s_idx, vals):
                residual_rows.append((run.name, protocol, folds[k].split.label, int(i), int(line[i]),
                                      float(speed[i]), float(flow[i]), float(ratio[i]), o, float(v)))
        nonfinite = ~np.isfinite(e)
        if np.any(nonfinite):
            where = ", ".join(f"line {int(line[i])} point {int(i)}" for i in sel[nonfinite][:3])
            msg = (f"{int(nonfinite.sum())} of {e.size} predictions are NaN/inf (first at {where})")
            failures.append({"family": run.name, "protocol": protocol, "what": o, "message": msg})
            rows.append(_row(run.name, protocol, o, "failed", msg, judge.summarize(e[~nonfinite]) | {"n": int(e.size)},
                             converged, len(folds)))
            continue
        stats = judge.summarize(e)
        reasons = list(dict.fromkeys(degenerate_of.get(o, [])))
        if o != "efficiency" and stats["rms_pct"] > judge.DEGENERATE_RMS_PCT:
            unit = "% of the map extent" if o == "orthogonal_distance" else "%"
            reasons.insert(0, f"error: RMS {stats['rms_pct']:.3g} {unit} > {judge.DEGENERATE_RMS_PCT:g} % "
                              "(degeneracy threshold)")
        if reasons:
            rows.append(_row(run.name, protocol, o, "degenerate", degenerate_message(reasons), stats, converged,
                             len(folds)))
            continue
        rows.append(_row(run.name, protocol, o, "ok", "", stats, converged, len(folds)))


#: sanity checks whose failure means a failed fit or non-finite output: reported as failures of the
#: family (a sanity function that raised is reported in its own row, with the lab's ``grid_finite``)
LOUD_CHECKS = ("fit", "non_finite", "grid_finite")


def degeneracy_checks() -> tuple[str, ...]:
    """Sanity checks whose failure means a degenerate prediction (out of bounds, a fold), from
    :data:`jturbo.lab.sanity.DEGENERACY_CHECKS` (empty when that module is missing)."""
    try:
        from jturbo.lab.sanity import DEGENERACY_CHECKS
    except ImportError:
        return ()
    return tuple(DEGENERACY_CHECKS)


def sanity_status(check: str, passed: bool | None) -> str:
    """The status of a sanity row: ``ok`` (passed), ``not_applicable`` (``passed`` None), ``failed`` (the
    fit failed, a NaN/inf on the grid or the checks raised: :data:`LOUD_CHECKS` and ``sanity``),
    ``degenerate`` (a failed :func:`degeneracy_checks` check: the prediction left physical bounds or folds)
    or ``violated`` (any other physics check failed, e.g. crossing speed lines)."""
    if passed is None:
        return "not_applicable"
    if passed:
        return "ok"
    if check in LOUD_CHECKS or check == "sanity":
        return "failed"
    return "degenerate" if check in degeneracy_checks() else "violated"


def _sanity(run: FamilyRun, m: AbstractMap, plan: Plan | None, sanity_fn, grids: dict) -> list[dict]:
    """Sanity rows of one family: ``sanity_fn``'s checks, or (when it gives none, e.g. for turbines, or is
    ``None``) the lab's own ``grid_finite``. ``passed`` is None for a check that does not apply."""

    def row(check, value, passed, message=""):
        v = np.nan if value is None else float(value)
        passed = None if passed is None else bool(passed)
        return {"family": run.name, "check": check, "value": v, "passed": passed,
                "status": sanity_status(check, passed), "message": message}

    if plan is None:
        return []
    if not plan.applicable:
        return [row("physics", np.nan, None, f"not applicable: {plan.reason}")]
    if run.error is not None:
        return [row("fit", np.nan, False, run.error)]
    ff = run.folds["physics"][0]
    if not ff.ok:
        return [row("fit", np.nan, False, ff.error)]
    out = []
    if sanity_fn is not None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # non-finite values come back as a failed row
                for r in sanity_fn(ff.fit, m, plan.grid):
                    out.append(row(str(r["check"]), r.get("value"), r.get("passed"), str(r.get("message", ""))))
        except Exception as e:
            out.append(row("sanity", np.nan, False, f"the sanity scores raised {_message(e)}"))
    if not out or any(r["check"] == "sanity" for r in out):
        try:
            values = (judge.compressor_grid(ff.fit, plan.grid) if m.kind == "compressor"
                      else judge.turbine_grid(ff.fit, plan.grid))
            grids[run.name] = values
            bad, total = judge.grid_nonfinite(values)
            out.append(row("grid_finite", float(bad), bad == 0,
                           f"{bad} of {total} grid predictions are NaN/inf" if bad else
                           f"all {total} grid predictions finite"))
        except Exception as e:
            out.append(row("grid_finite", np.nan, False, f"evaluating the grid raised {_message(e)}"))
    return out


def default_sanity() -> Callable | None:
    """The sanity-score function of :mod:`jturbo.lab.sanity` (``sanity_scores(fit, map, grid)``), if any."""
    try:
        from jturbo.lab import sanity
    except ImportError:
        return None
    return getattr(sanity, "sanity_scores", None)


# ---- the main entry point -------------------------------------------------------------------------------
def compare_in_process(m: AbstractMap, families="all", protocols="all", *, direction: str = "auto",
                       batch: bool = True, progress: bool = False, sanity: Callable | None | str = "default",
                       curves: bool = True, bands: bool = True, rank_by: str = "score",
                       physics_weight: float = 0.0, **plan_options) -> Comparison:
    """:func:`jturbo.lab.compare.compare` in this process (the arguments are that function's)."""
    from tqdm import tqdm

    from jturbo.api import load_map
    from jturbo.compressor.memo import reuse_fits

    t_start = time.perf_counter()
    m = load_map(m)
    if direction not in DIRECTIONS:
        raise CompareError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    if rank_by not in RANK_BY:
        raise CompareError(f"rank_by must be one of {', '.join(RANK_BY)}, got {rank_by!r}")
    try:
        physics_weight = float(physics_weight)
    except (TypeError, ValueError):
        raise CompareError(f"physics_weight must be a number >= 0, got {physics_weight!r}") from None
    if not (np.isfinite(physics_weight) and physics_weight >= 0):
        raise CompareError(f"physics_weight must be a finite number >= 0, got {physics_weight!r}")
    protocol_names = resolve_protocols(protocols)
    entries = resolve_families(m.kind, families)
    sanity_fn = default_sanity() if sanity == "default" else sanity
    plan_map = make_plans(m, protocol_names, **plan_options)
    splits: list[tuple[str, Split]] = []
    for p in protocol_names:
        pl = plan_map[p]
        if pl.applicable and p in POINT_PROTOCOLS:
            splits += [(p, s) for s in pl.splits]
    if "physics" in plan_map and plan_map["physics"].applicable and "in_map" not in protocol_names:
        splits += [("physics", s) for s in plan_map["physics"].splits]
    norm = judge.Normalisation.of(m)
    rows, residual_rows, sanity_rows, failures = [], [], [], []
    runs: dict[str, FamilyRun] = {}
    grids: dict = {}
    curve_data: dict = {}
    timings: dict = {"families": {}}
    bar = tqdm(total=len(entries) * (1 + len(protocol_names)), disable=not progress, file=sys.stderr,
               desc="compare", unit="step", leave=False)
    try:
        with reuse_fits():  # equal training sets (drop_lowest = loso of the lowest line, ...) fitted once
            for entry in entries:
                release_if_near_limit()  # a long comparison must not reach the process's memory-map limit
                bar.set_postfix_str(f"{entry.name}: fitting {len(splits)} splits")
                run = _run_family(entry, m, splits, direction, batch, physics_weight)
                if "in_map" in run.folds and "physics" in plan_map:
                    run.folds["physics"] = run.folds["in_map"]
                runs[entry.name] = run
                bar.update(1)
                t_judge = time.perf_counter()
                cache: dict = {}
                for p in protocol_names:
                    bar.set_postfix_str(f"{entry.name}: {p}")
                    if p == "physics":
                        sanity_rows += _sanity(run, m, plan_map[p], sanity_fn, grids)
                    else:
                        _judge_protocol(run, m, p, plan_map[p], norm, cache, rows, residual_rows, failures)
                    bar.update(1)
                if bands:
                    from jturbo.lab.calibration import band_rows

                    bar.set_postfix_str(f"{entry.name}: bands")
                    rows += band_rows(run, m, plan_map, row=_row)
                if curves:
                    from jturbo.lab.curves import family_curves

                    curve_data[entry.name] = family_curves(run, m)
                timings["families"][entry.name] = {"fit_s": run.seconds, "judge_s": time.perf_counter() - t_judge,
                                                   "mode": run.mode, "pid": os.getpid()}
    finally:
        bar.close()
    for r in sanity_rows:
        if r["passed"] is False and r["check"] in LOUD_CHECKS:
            failures.append({"family": r["family"], "protocol": "physics", "what": r["check"],
                             "message": r["message"]})
    metrics = pd.DataFrame(rows, columns=list(METRIC_COLUMNS))
    metrics["n"] = metrics["n"].astype(int)
    sanity_df = pd.DataFrame(sanity_rows, columns=list(SANITY_COLUMNS))
    residuals = pd.DataFrame(residual_rows, columns=list(RESIDUAL_COLUMNS))
    timings["total_s"] = time.perf_counter() - t_start
    settings = {"families": [e.name for e in entries], "protocols": list(protocol_names), "direction": direction,
                "batch": batch, "bands": bool(bands), "rank_by": rank_by, "physics_weight": physics_weight,
                "normalisation": {"flow_span": norm.flow_span, "ratio_span": norm.ratio_span},
                "plan_options": dict(plan_options),
                "family_options": {e.name: dict(e.options) for e in entries if e.by_name and e.options},
                "sanity": getattr(sanity_fn, "__module__", None) if sanity_fn is not None else None}
    return Comparison(m, metrics, sanity_df, residuals, runs, plan_map, failures, settings, timings, grids,
                      curve_data)


# ---- ranking ------------------------------------------------------------------------------------------
def primary_output(kind: str) -> str:
    return "orthogonal_distance"


#: ranking statuses, best first (see :func:`ranking_table`)
RANKING_STATUSES = ("ok", "degenerate", "FAILED", "not_applicable")


def family_status(c: Comparison, fam: str) -> tuple[str, str]:
    """(ranking status, reason) of one family (see :func:`ranking_table`)."""
    run = c.runs[fam]
    fails = [f for f in c.failures if f["family"] == fam]
    if fails:
        f = fails[0]
        more = f" (+ {len(fails) - 1} more)" if len(fails) > 1 else ""
        return "FAILED", f"{f['protocol']} / {f['what']}: {f['message']}{more}"
    mt = c.metrics[c.metrics.family == fam]
    if run.error is not None and run.direction is None and run.family is not None:
        return "not_applicable", run.error
    if len(mt) and (mt.status == "not_applicable").all() and len(c.sanity[(c.sanity.family == fam)
                                                                           & (c.sanity.status != "not_applicable")]) == 0:
        return "not_applicable", str(mt.message.iloc[0])
    parts = []
    deg = mt[mt.status == "degenerate"]
    for p in dict.fromkeys(deg.protocol):
        parts.append(f"{p}: {', '.join(deg[deg.protocol == p].output)}")
    sn = c.sanity
    ds = sn[(sn.family == fam) & (sn.status == "degenerate")] if "status" in sn.columns else sn.iloc[0:0]
    if len(ds):
        parts.append(f"physics: {', '.join(ds.check)}")
    if parts:
        return "degenerate", "; ".join(parts) + " (the messages in metrics.csv / sanity.csv say why)"
    return "ok", ""


def ranking_table(c: Comparison, rank_by: str | None = None) -> pd.DataFrame:
    """One row per family, best first: ``rank, family, status, score, in_map dist``, then per point
    protocol ``<protocol> err`` (RMS of the pressure-ratio error [%] for Model II fits, of the flow error
    for Model I fits and turbines) and ``<protocol> eff`` (RMS efficiency error [points]), ``sanity``
    (checks passed / run) and ``reason`` (why the status is not ``ok``).

    Status and order: ``ok`` families first, then ``degenerate`` ones (some protocol result — a metrics
    row or a physics-grid sanity check — is degenerate: out of bounds, a singularity or fold, or an
    error above :data:`jturbo.lab.judge.DEGENERATE_RMS_PCT`), then ``FAILED`` ones (a fit raised, or a
    NaN/inf prediction), each group ordered by ``score`` (families without a score after those with one,
    ties by the in-map distance); last, without a rank number (``rank`` None), the ``not_applicable``
    families (e.g. a Model II-only family under ``direction="I"``: never fitted). ``score`` is the mean
    over the extrapolation protocols of the RMS orthogonal distance of the ``ok`` and ``degenerate``
    results (a degenerate result's number is finite; it stays in the score instead of being dropped,
    which would let a family look better by failing), ``<protocol> err``/``eff`` likewise.

    ``interval``: the mean over the extrapolation protocols of the pressure-ratio interval score of the
    90 % bands (:mod:`jturbo.lab.calibration`, % of Pi; NaN without band rows) and ``coverage``: the
    mean of their coverage. ``rank_by="interval"`` orders each status group by ``interval`` instead of
    ``score`` (default: ``c.settings["rank_by"]``, else ``"score"``)."""
    rank_by = rank_by or c.settings.get("rank_by", "score")
    if rank_by not in RANK_BY:
        raise CompareError(f"rank_by must be one of {', '.join(RANK_BY)}, got {rank_by!r}")
    mt, sn = c.metrics, c.sanity
    rows = []
    for fam in c.families:
        status, reason = family_status(c, fam)
        mf = mt[(mt.family == fam) & mt.status.isin(["ok", "degenerate"])]
        run = c.runs[fam]
        err_out = "mass_flow" if (c.map.kind == "turbine" or run.direction == "I") else "pressure_ratio"
        od = mf[mf.output == primary_output(c.map.kind)]
        extra = od[od.protocol.isin(EXTRAPOLATION_PROTOCOLS)]
        score = float(extra.rms_pct.mean()) if len(extra) else np.nan
        in_map = od[od.protocol == "in_map"].rms_pct
        bands = mt[(mt.family == fam) & (mt.status == "ok") & mt.protocol.isin(EXTRAPOLATION_PROTOCOLS)]
        iv = bands[bands.output == "interval_score"]["value"] if "value" in bands.columns else bands.iloc[0:0]
        cv = bands[bands.output.astype(str).str.match(r"^coverage_\d+$")]["value"] if "value" in bands.columns else iv
        interval = float(iv.mean()) if len(iv) else np.nan
        row = {"family": fam, "status": status, "score": score,
               "in_map dist": float(in_map.iloc[0]) if len(in_map) else np.nan,
               "interval": interval, "coverage": float(cv.mean()) if len(cv) else np.nan}
        for p in c.protocols:
            if p == "physics":
                continue
            for o, tag in ((err_out, "err"), ("efficiency", "eff")):
                v = mf[(mf.protocol == p) & (mf.output == o)].rms_pct
                row[f"{p} {tag}"] = float(v.iloc[0]) if len(v) else np.nan
        s = sn[(sn.family == fam) & sn.passed.notna()]
        row["sanity"] = f"{int((s.passed == True).sum())}/{len(s)}" if len(s) else "-"  # noqa: E712
        row["reason"] = reason
        by = interval if rank_by == "interval" else score
        key = (RANKING_STATUSES.index(status), not np.isfinite(by), by if np.isfinite(by) else 0.0,
               row["in_map dist"] if np.isfinite(row["in_map dist"]) else np.inf)
        rows.append((key, row))
    rows.sort(key=lambda kr: kr[0])
    ranked = [(None if r["status"] == "not_applicable" else i, r) for i, (_, r) in enumerate(rows, 1)]
    df = pd.DataFrame([{"rank": k, **r} for k, r in ranked])
    if len(df):
        df["rank"] = pd.Series([k for k, _ in ranked], dtype=object)
    return df


def ranking_records(c: Comparison) -> list[dict]:
    """The ranking as plain data (``--json``): ``[{"rank", "family", "status", "score", "reason"}]``, best
    first; ``rank`` and a non-finite score ``None``."""
    out = []
    for r in ranking_table(c).to_dict("records"):
        sc = r["score"]
        iv, cv = r.get("interval", np.nan), r.get("coverage", np.nan)
        out.append({"rank": None if r["rank"] is None else int(r["rank"]), "family": r["family"],
                    "status": r["status"], "score": float(sc) if np.isfinite(sc) else None, "reason": r["reason"],
                    "interval": float(iv) if np.isfinite(iv) else None,
                    "coverage": float(cv) if np.isfinite(cv) else None})
    return out


#: the columns ``jturbo compare`` prints (the report has all of them)
SHORT_RANKING = ("rank", "family", "status", "score", "in_map err", "in_map eff", "drop_lowest err",
                 "drop_lowest eff", "loso err", "sanity", "interval", "coverage")


def short_ranking(c: Comparison) -> pd.DataFrame:
    rk = ranking_table(c)
    return rk[[k for k in SHORT_RANKING if k in rk.columns]]


def identical_flow_laws(c: Comparison) -> list[str]:
    """Sentences naming families whose pressure-ratio and flow results are identical under every protocol
    (e.g. ``canova`` and ``jensen_kristensen``: one flow law, (2.40)-(2.41), fitted the same way; they
    differ in their efficiency models only)."""
    mt = c.metrics[c.metrics.output.isin(["pressure_ratio", "mass_flow", "orthogonal_distance"])
                   & c.metrics.status.isin(["ok", "degenerate"])]
    fams = [f for f in c.families if len(mt[mt.family == f])]
    key = {}
    for f in fams:
        sub = mt[mt.family == f].sort_values(["protocol", "output"])
        key[f] = (tuple(zip(sub.protocol, sub.output)), sub[["mean_pct", "rms_pct", "max_pct"]].to_numpy())
    groups, done = [], set()
    for i, a in enumerate(fams):
        if a in done:
            continue
        group = [a]
        for b in fams[i + 1:]:
            if b not in done and key[a][0] == key[b][0] and np.allclose(key[a][1], key[b][1], rtol=1e-9, atol=1e-12):
                group.append(b)
        if len(group) > 1:
            done.update(group)
            groups.append(group)
    out = []
    for g in groups:
        law = {type(c.runs[f].family).pressure_ratio for f in g if c.runs[f].family is not None}
        why = (f"they share one flow law ({next(iter(law)).__qualname__}) fitted the same way"
               if len(law) == 1 else "their flow models give the same predictions")
        out.append(f"{', '.join(f'`{f}`' for f in g)} give identical pressure-ratio, flow and distance results: "
                   f"{why}; they differ in efficiency only")
    return out


def ranking_notes(c: Comparison) -> list[str]:
    """Lines printed under the ranking: why each family that is not ``ok`` is not (its status and reason),
    and which families give identical flow-law numbers."""
    rk = ranking_table(c)
    out = [f"{r.family}: {r.status}: {r.reason}" for r in rk.itertuples(index=False) if r.status != "ok"]
    out += [s.replace("`", "") for s in identical_flow_laws(c)]
    return out
