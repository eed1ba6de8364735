"""``jturbo compare [PATH] [--families all|a,b] [--protocols all|a,b] --out DIR [--force] [--json]``.

Runs :func:`jturbo.lab.compare` on a map and writes :func:`jturbo.lab.report.write_report` into a NEW
folder ``DIR``: ``metrics.csv``, ``sanity.csv``, ``residuals.csv``, ``comparison.json``, ``report.md``
and the PNG figures. Everything is written into a temporary folder beside ``DIR`` first and renamed into
place at the end, so ``DIR`` either does not exist or is complete. An existing non-empty ``DIR`` is
refused unless ``--force`` (then it is replaced, again by a rename). Progress goes to stderr (tqdm);
``--json`` prints one JSON object on stdout::

    {"metrics": [{"family", "protocol", "output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n",
                  "status", "message", "converged", "n_fits"}, ...],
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
families' solvers again, so on 2 cores it is slower than the default.

JAX's persistent compilation cache is enabled (:func:`enable_compilation_cache`): the first run compiles
(cold), later runs load the compiled solvers from ``~/.cache/jturbo/jax`` (``$JTURBO_JAX_CACHE``
overrides the folder; ``JTURBO_JAX_CACHE=off`` disables it).
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import sys
import tempfile
import time
from pathlib import Path

from jturbo.cli._common import add_input_arguments, input_path, warn, warn_all
from jturbo.errors import JturboError

CACHE_ENV = "JTURBO_JAX_CACHE"


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jturbo" / "jax"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache (every compilation is stored, however quick).

    Folder: ``path``, else ``$JTURBO_JAX_CACHE``, else ``~/.cache/jturbo/jax`` (``$XDG_CACHE_HOME`` honoured);
    ``JTURBO_JAX_CACHE=off`` disables it. Returns the folder, or ``None`` when disabled or not writable.
    """
    import jax

    env = os.environ.get(CACHE_ENV)
    if path is None and env is not None and env.strip().lower() in ("off", "0", "no", "none", ""):
        return None
    folder = Path(path or env or default_cache_dir()).expanduser()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    try:  # JAX decides once per process whether the cache is used: make it decide again
        from jax._src import compilation_cache

        compilation_cache.reset_cache()
    except Exception:  # a JAX without it: the cache applies from the next process on
        pass
    return folder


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
    p.add_argument("--force", action="store_true", help="replace DIR if it exists and is not empty")
    p.add_argument("--json", action="store_true", help="print the metrics and sanity tables as one JSON object")
    p.add_argument("--no-figures", action="store_true", help="write the tables and report without figures")
    p.add_argument("--no-batch", action="store_true", help="fit one split after the other (no vmapped batches)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes to compare families and draw figures in (default 1: this process; "
                        "pays off only with idle cores, see jturbo.lab.parallel)")
    p.set_defaults(handler=run)


def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise JturboError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise JturboError(f"{out} exists and is not empty (pass --force to replace it)")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.exists():
        parent.mkdir(parents=True)


def _move_into_place(tmp: Path, out: Path) -> None:
    """Rename the finished temporary folder to ``out`` (replacing an existing ``out``: --force)."""
    if out.exists():
        old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old."))
        os.replace(out, old / out.name)
        try:
            os.replace(tmp, out)
        except OSError:
            os.replace(old / out.name, out)  # put the old one back
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    t0 = time.perf_counter()
    if not args.out:
        raise JturboError("compare: --out DIR is required (a new folder for the results)")
    out = Path(args.out)
    _check_out(out, args.force)
    cache = enable_compilation_cache()
    workers = args.workers
    if workers < 1:
        raise JturboError(f"--workers must be >= 1, got {workers}")
    from jturbo.lab.parallel import make_executor, warm_up

    executor = make_executor(workers) if workers > 1 else None
    # one helper process, started first (it imports while this one reads the map and starts fitting):
    # it fits families and draws figures beside this one
    helper = make_executor(1) if executor is None and (os.cpu_count() or 1) >= 2 else None
    if helper is not None:
        helper.submit(warm_up)
    tmp = None
    try:
        from jturbo.io import read_map
        from jturbo.lab.compare import compare
        from jturbo.lab.figures import family_figure_name, figure_names
        from jturbo.lab.parallel import compare_shared
        from jturbo.lab.protocols import resolve_protocols
        from jturbo.lab.report import write_report

        path = input_path(args)
        m = read_map(path, format=args.format, kind=args.kind)
        warn_all(m)
        resolve_protocols(args.protocols)  # a bad name fails before any work
        tmp = Path(tempfile.mkdtemp(dir=out.parent if str(out.parent) else ".", prefix=f".{out.name}.tmp."))
        if helper is not None:  # this process and the helper fit families side by side
            c = compare_shared(m, families=args.families, protocols=args.protocols, executor=helper,
                               progress=True, direction=args.direction, batch=not args.no_batch,
                               figure_folder=None if args.no_figures else tmp)
            drawn = set() if args.no_figures else {family_figure_name(f) for f in c.families}
        else:
            c = compare(m, families=args.families, protocols=args.protocols, direction=args.direction,
                        batch=not args.no_batch, progress=True, executor=executor)
            drawn = set()
        from tqdm import tqdm

        n_fig = 0 if args.no_figures else len(figure_names(c)) - len(drawn)
        with tqdm(total=n_fig, desc="figures", file=sys.stderr, leave=False, disable=n_fig == 0) as bar:
            write_report(c, tmp, figures=not args.no_figures, path=str(path),
                         command="jturbo " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else None,
                         progress=lambda name: bar.update(1), executor=executor or helper,
                         share_figures=helper is not None, drawn=drawn)
        os.chmod(tmp, 0o755 & ~_umask())
        _move_into_place(tmp, out)
    finally:
        for pool in (executor, helper):
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        if tmp is not None and tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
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
              "score = mean RMS orthogonal distance [% of map extent] over the extrapolation protocols; "
              "err = RMS pressure-ratio (or flow) error [%], eff = RMS efficiency error [points]):")
        print(markdown_table(short_ranking(c), 2), end="")
        for line in ranking_notes(c):
            print(line)
        print(f"wrote {out} ({time.perf_counter() - t0:.1f} s; compilation cache: {cache or 'off'})")
    return 0


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
