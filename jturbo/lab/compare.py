"""Compare model families on one map under the lab's protocols (spec 08): the lab's main job.

::

    from jturbo.lab import compare
    c = compare(m, families="all", protocols="all")
    c.metrics      # tidy DataFrame: family, protocol, output, mean_pct, std_pct, rms_pct, max_pct, n, status, ...
    c.sanity       # family, check, value, passed, message
    c.ranking()    # one row per family, best first
    c.fit("canova", "drop_lowest")   # the fitted model of one protocol (fold)

How a comparison runs. The map's :mod:`~jturbo.lab.protocols` plans say which points each fit sees.
For every family, the fits of all point protocols (``in_map``, ``drop_*`` and every ``loso`` fold) are
run together — as one vmapped batch (:mod:`jturbo.lab.batched`) when the family declares
``batched_refit`` (:mod:`jturbo.family`; none of the registered families does), else one
``family.fit(m.select(fit_mask))`` after the other; ``physics`` reuses the ``in_map`` fit (both fit
all points). Every fit is given only its fitted points, as a map of its own. A training set equal to
one fitted before in the same comparison (``drop_lowest`` is the ``loso`` fold of the lowest line,
``drop_highest`` that of the top line) is fitted once and its fit reused, as are the member fits of a
family that fits other compared families inside its own (its ``member_families()``; ``hybrid``: Canova
and MLS), see
:mod:`jturbo.compressor.memo`; the run's ``mode`` says how many. Predictions of each fit on
every map point give the pointwise errors (:mod:`jturbo.lab.judge`); each protocol is judged on its
judged points only (``loso``: every point once, by the fold that left its line out).

Direction. ``direction="auto"`` fits each family in Model II when it has it (else Model I); a family
with both directions is also judged on the other output through its inverse (e.g. Canova's closed-form
Model I). ``"I"``/``"II"`` force one; families without it are "not applicable".

Failures are data, never a crash: a family that cannot be built or fitted (also one whose fit would not
fit in this machine's memory: :func:`jturbo.resources.check_fit_memory`), a fit that raises, or a
prediction that is NaN/inf on a judged point gives rows with ``status == "failed"`` and the reason in
``message`` (also collected in :attr:`Comparison.failures`); a NaN/inf anywhere on the physics grid fails
the sanity check ``grid_finite``. A protocol the map is too small for gives ``status ==
"not_applicable"`` rows with the reason, as does an output the family has no model for.

Degenerate results. A prediction that is not a usable extrapolation — out of physical bounds, at a
singularity (pole) of the model inside the judged range, a Model I line that folds back, or an RMS error
above :data:`jturbo.lab.judge.DEGENERATE_RMS_PCT` (100 %) — gives rows with ``status == "degenerate"``
and the reasons in ``message`` (the checks and their thresholds: :mod:`jturbo.lab.judge`, "degeneracy");
its numbers stay in the table. A physics-grid check that fails because the prediction leaves physical
bounds or folds (:data:`jturbo.lab.sanity.DEGENERACY_CHECKS`) has sanity status ``degenerate``
(:func:`sanity_status`). Degenerate results are never ``ok`` in the tables, the ranking, the report or
the JSON.

Sanity scores. The numeric checks of spec 08 §8.3 come from :mod:`jturbo.lab.sanity` when that module
provides them (``sanity_scores``); the lab adds its own ``grid_finite`` (count of non-finite
predictions of pressure ratio/flow/efficiency on the physics grid; passed when 0) where that module
gives no rows (turbine maps) or raised. A failed ``non_finite``/``grid_finite`` check is a failure of
the family (listed in :attr:`Comparison.failures`, ranked last); a sanity function that raised gets a
failed ``sanity`` row with its message, and the lab's ``grid_finite`` is computed instead.

Ranking (:meth:`Comparison.ranking`, :func:`ranking_table`): ``ok`` families first, then ``degenerate``
ones, then ``FAILED`` ones (fits or predictions failed), each group ordered by the mean, over the
extrapolation protocols (``drop_lowest``, ``drop_two_lowest``, ``drop_highest``, ``loso``) that apply,
of the RMS orthogonal distance — the one error measure that is fair to Model I and Model II families
alike (spec 08 §8.2); ties by the in-map RMS orthogonal distance; families that do not apply
(``not_applicable``, e.g. without the requested direction) last and without a rank. The ranking is in
``to_json_dict()["ranking"]`` too.
"""

from __future__ import annotations

from typing import Callable

from jturbo.lab import parallel
from jturbo.lab.comparison import (  # noqa: F401  (the comparison's types, tables and ranking, re-exported)
    DIRECTIONS,
    RANK_BY,
    EXTRAPOLATION_PROTOCOLS,
    LOUD_CHECKS,
    METRIC_COLUMNS,
    METRIC_KEYS,
    RANKING_STATUSES,
    RESIDUAL_COLUMNS,
    SANITY_COLUMNS,
    SANITY_KEYS,
    SANITY_STATUSES,
    SHORT_RANKING,
    STATUSES,
    Comparison,
    CompareError,
    FamilyEntry,
    FamilyRun,
    FoldFit,
    compare_in_process,
    default_sanity,
    degeneracy_checks,
    degenerate_message,
    family_status,
    identical_flow_laws,
    lab_options,
    primary_output,
    ranking_notes,
    ranking_records,
    ranking_table,
    registered_families,
    resolve_families,
    sanity_status,
    short_ranking,
)
from jturbo.maps import AbstractMap


def compare(m: AbstractMap, families="all", protocols="all", *, direction: str = "auto", batch: bool = True,
            progress: bool = False, sanity: Callable | None | str = "default", curves: bool = True,
            bands: bool = True, rank_by: str = "score", physics_weight: float = 0.0,
            workers: int = 1, executor=None, **plan_options) -> Comparison:
    """Fit every family under every protocol on map ``m`` and judge them (see the module docstring).

    Args:
        m: a :class:`~jturbo.maps.CompressorMap` or :class:`~jturbo.maps.TurbineMap` (or a path).
        families: ``"all"`` (the registry of the map's kind), ``"a,b"``, or a list of names / family objects.
        protocols: ``"all"``, ``"a,b"`` or a list (:data:`jturbo.lab.protocols.PROTOCOLS`).
        direction: ``"auto"``, ``"I"`` or ``"II"`` (see the module docstring).
        batch: run the fits of a family that declares ``batched_refit`` as one vmapped solve
            (:mod:`jturbo.lab.batched`); False: one fit after the other.
        progress: show a ``tqdm`` progress bar on stderr.
        sanity: ``sanity(fit, map, grid) -> [{"check", "value", "passed", "message"?}, ...]`` adding
            sanity scores; ``"default"`` uses :func:`default_sanity`; ``None`` only the lab's own check.
        curves: compute the numbers the figures draw (:mod:`jturbo.lab.curves`) right after each family.
        bands: judge the 90 % prediction bands of every fold fit (:mod:`jturbo.lab.calibration`: metrics
            rows ``coverage_90``, ``band_width``, ``interval_score`` with the number in ``value``).
        rank_by: ``"score"`` (mean RMS orthogonal distance) or ``"interval"`` (mean interval score of the
            bands) orders the ranking.
        physics_weight: fit every family with the physics penalties of spec 02 §2.8 at this weight
            (0: the plain fits; recorded in ``settings``).
        workers: > 1 runs one family per task in that many spawned processes (:mod:`jturbo.lab.parallel`);
            the result is the same. (``jturbo compare`` instead shares the families between this
            process and one helper process: :func:`jturbo.lab.parallel.compare_shared`.)
        executor: a process pool to use instead (e.g. shared with :func:`jturbo.lab.report.write_report`).
        **plan_options: passed to :func:`jturbo.lab.protocols.plan` (``min_fit_lines``, grid options).
    """
    if executor is not None or workers > 1:
        options = dict(direction=direction, batch=batch, sanity=sanity, curves=curves, bands=bands,
                       rank_by=rank_by, physics_weight=physics_weight, **plan_options)
        if executor is not None:
            return parallel.compare_parallel(m, families, protocols, executor=executor, progress=progress, **options)
        with parallel.make_executor(workers) as ex:
            return parallel.compare_parallel(m, families, protocols, executor=ex, progress=progress, **options)
    return compare_in_process(m, families, protocols, direction=direction, batch=batch, progress=progress,
                              sanity=sanity, curves=curves, bands=bands, rank_by=rank_by,
                              physics_weight=physics_weight, **plan_options)
