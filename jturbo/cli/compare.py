"""``jturbo compare [PATH] [--families all|a,b] [--protocols all|a,b] --out DIR [--force] [--json]
[--rank-by score|interval] [--physics-weight W] [--no-bands]``.

Runs :func:`jturbo.lab.compare` on a map and writes :func:`jturbo.lab.report.write_report` into a NEW
folder ``DIR``: ``metrics.csv``, ``sanity.csv``, ``residuals.csv``, ``comparison.json``, ``report.md``
and the PNG figures, through the shared result-folder writer :mod:`jturbo.io.output_folder`: ``DIR`` is
checked before any work (not the current folder or a parent of it, not a mount point, new or empty),
everything is written into a temporary folder beside it and renamed into place at the end (never
replacing a folder that appeared meanwhile: then the results are kept as ``DIR.jturbo-N`` and the
command fails saying so), so ``DIR`` either does not exist or is complete. ``--force`` replaces only a
folder jturbo wrote (its ``.jturbo-output.json`` lists the files) that holds nothing else and none of
the inputs; anything else is refused and left untouched. SIGINT/SIGTERM stop the helper processes,
remove the temporary folder and exit 130/143 (:mod:`jturbo.cli`). Progress goes to stderr (tqdm);
``--json`` prints one JSON object on stdout::

    {"metrics": [{"family", "protocol", "output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n",
                  "status", "message", "converged", "n_fits", "value"}, ...],
     "sanity":  [{"family", "check", "value", "passed", "message"}, ...],
     "protocols": [...], "failures": [...], "map": {...}, "out": DIR}

(efficiency errors in percentage points; non-finite numbers as ``null``). Without ``--json`` the
ranking table is printed.

On a machine with 2 or more cores one spawned process is started at once (it imports while this one
starts fitting); the two fit the families side by side, each taking the next family (costliest first)
when it is free, and each draws the map figure of a family it fitted right away; the figures of all
families together are then split between them (:func:`jturbo.lab.parallel.compare_shared`; the results
do not depend on it). Families are not fitted in threads: two XLA:CPU executions running at once in
one process can deadlock on 2 cores (each batched LAPACK kernel waits for work it queued on the same
2-thread intra-op pool; seen with jaxlib 0.10.2), separate processes cannot.

``--workers N`` (N >= 2) instead compares the families, and draws the figures, in a pool of N spawned
processes while this one waits (:mod:`jturbo.lab.parallel`); every worker imports JAX and traces its
families' solvers again, so on 2 cores it is slower than the default. N is capped by the usable CPU
cores and the available memory (about 0.5 GB per worker, :func:`jturbo.lab.parallel.cap_workers`), with
a warning on stderr.

JAX's persistent compilation cache is on, as for every command (:func:`jturbo.runtime.enable_cache`):
the first run compiles (cold), later runs load the compiled solvers from ``~/.cache/jturbo/jax``
(``$JTURBO_CACHE_DIR`` overrides the folder; ``JTURBO_NO_CACHE=1`` disables it). A folder that cannot
be created or written gives one warning and the cache is off (reported as ``compilation cache: off``).
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path

from jturbo.cli._common import add_input_arguments, command_line, input_path, warn, warn_all
from jturbo.errors import JturboError
from jturbo.runtime import enable_cache

#: the older name of :func:`jturbo.runtime.enable_cache`, kept for scripts and tests that import it here
enable_compilation_cache = enable_cache


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare", help="compare model families on a map (the extrapolation lab)",
        description="Fit every model family under every protocol (in_map, drop_lowest, drop_two_lowest, "
                    "drop_highest, loso, physics) and write metrics.csv, sanity.csv, report.md and figures "
                    "into a new folder DIR.")
    add_input_arguments(p)
    p.add_argument("--families", default="all", metavar="all|a,b",
                   help="families to compare (default: every registered family of the map's kind)")
    p.add_argument("--protocols", default="all", metavar="all|a,b",
                   help="protocols to run (default: all)")
    p.add_argument("--direction", choices=("auto", "I", "II"), default="auto",
                   help="fit direction (default auto: Model II where a family has it, else Model I)")
    # required, checked in run() (so that the parser alone can be built and inspected without it)
    p.add_argument("--out", default=None, metavar="DIR", help="new folder to write the results into (required)")
    p.add_argument("--force", action="store_true",
                   help="replace DIR if it is a results folder jturbo wrote (nothing else is ever replaced)")
    p.add_argument("--json", action="store_true", help="print the metrics and sanity tables as one JSON object")
    p.add_argument("--no-figures", action="store_true", help="write the tables and report without figures")
    p.add_argument("--no-batch", action="store_true", help="fit one split after the other (no vmapped batches)")
    p.add_argument("--rank-by", choices=("score", "interval"), default="score",
                   help="order the ranking by the mean RMS orthogonal distance (score) or by the mean interval "
                        "score of the 90 %% prediction bands over the extrapolation protocols (interval)")
    p.add_argument("--physics-weight", type=float, default=0.0, metavar="W",
                   help="fit every family with the physics penalties of spec 02 §2.8 at weight W (default 0: "
                        "the plain fits; recorded in the report)")
    p.add_argument("--no-bands", action="store_true",
                   help="do not judge the prediction bands (no coverage_90 / band_width / interval_score rows)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes to compare families and draw figures in (default 1: this process; "
                        "pays off only with idle cores, see jturbo.lab.parallel)")
    p.set_defaults(handler=run)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    t0 = time.perf_counter()
    if not args.out:
        raise JturboError("compare: --out DIR is required (a new folder for the results)")
    out = Path(args.out)
    workers = args.workers
    if workers < 1:
        raise JturboError(f"--workers must be >= 1, got {workers}")
    from jturbo.io.output_folder import output_folder
    from jturbo.lab.parallel import cap_workers, make_executor, usable_cores, warm_up

    workers, why = cap_workers(workers)
    if why is not None:
        warn(f"--workers {args.workers} capped to {workers} ({why})")
    path = input_path(args)
    from jturbo.lab.protocols import resolve_protocols

    resolve_protocols(args.protocols)  # a bad name fails before any work
    from jturbo.family import PhysicsPenalty

    PhysicsPenalty(args.physics_weight)  # a bad weight fails before any work
    lab_options = dict(bands=not args.no_bands, rank_by=args.rank_by, physics_weight=args.physics_weight)
    with contextlib.ExitStack() as stack:
        # exits in reverse order: the helper processes are stopped before the temporary folder goes
        tmp = stack.enter_context(output_folder(out, force=args.force, inputs=[path], command=command_line()))
        cache = enable_cache()  # already on (jturbo.cli.main): the folder, for the summary line
        executor = make_executor(workers) if workers > 1 else None
        stack.callback(_stop_on_exit, stack, executor)
        # one helper process, started first (it imports while this one reads the map and starts fitting):
        # it fits families and draws figures beside this one
        helper = make_executor(1) if executor is None and usable_cores() >= 2 else None
        stack.callback(_stop_on_exit, stack, helper)
        if helper is not None:
            helper.submit(warm_up)
        stack.push(_note_failure(stack))
        from jturbo.io import read_map
        from jturbo.lab.compare import compare
        from jturbo.lab.figures import family_figure_name, figure_names
        from jturbo.lab.parallel import compare_shared
        from jturbo.lab.report import write_report

        m = read_map(path, format=args.format, kind=args.kind)
        warn_all(m)
        if helper is not None:  # this process and the helper fit families side by side
            c = compare_shared(m, families=args.families, protocols=args.protocols, executor=helper,
                               progress=True, direction=args.direction, batch=not args.no_batch,
                               figure_folder=None if args.no_figures else tmp, **lab_options)
            drawn = set() if args.no_figures else {family_figure_name(f) for f in c.families}
        else:
            c = compare(m, families=args.families, protocols=args.protocols, direction=args.direction,
                        batch=not args.no_batch, progress=True, executor=executor, **lab_options)
            drawn = set()
        from tqdm import tqdm

        n_fig = 0 if args.no_figures else len(figure_names(c)) - len(drawn)
        with tqdm(total=n_fig, desc="figures", file=sys.stderr, leave=False, disable=n_fig == 0) as bar:
            write_report(c, tmp, figures=not args.no_figures, path=str(path), command=command_line(),
                         progress=lambda name: bar.update(1), executor=executor or helper,
                         share_figures=helper is not None, drawn=drawn)
    for f in c.failures:
        warn(f"FAILED: {f['family']} / {f['protocol']} / {f['what']}: {f['message']}")
    if args.json:
        d = c.to_json_dict()
        d["out"] = str(out)
        print(json.dumps(d))
    else:
        from jturbo.lab.compare import ranking_notes, short_ranking
        from jturbo.lab.report import markdown_table

        print(f"ranking on {m.meta.name or path} ({m.n_lines} speed lines, {m.n_points} points; "
              f"ranked by {args.rank_by}; "
              "score = mean RMS orthogonal distance [% of map extent] over the extrapolation protocols; "
              "err = RMS pressure-ratio (or flow) error [%], eff = RMS efficiency error [points]; "
              "interval = mean interval score of the 90 % pressure-ratio bands [% of Pi], coverage = their "
              "mean coverage (0.90 when calibrated)):")
        print(markdown_table(short_ranking(c), 2), end="")
        for line in ranking_notes(c):
            print(line)
        print(f"wrote {out} ({time.perf_counter() - t0:.1f} s; compilation cache: {cache or 'off'})")
    return 0


def _note_failure(stack):
    """An exit callback that records on ``stack`` whether the block is left by an exception (then the
    helper processes are killed rather than waited for)."""
    def note(exc_type, exc, tb):
        stack.failed = exc_type is not None
        return False

    return note


def _stop_on_exit(stack, pool) -> None:
    from jturbo.lab.parallel import stop_executor

    stop_executor(pool, kill=getattr(stack, "failed", True))


