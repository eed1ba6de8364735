"""Run a comparison and its figures on several CPU cores: one family (or figure) per task, in spawned
worker processes.

Why processes. A warm ``jturbo compare`` spends most of its time tracing the families' solvers (Python,
single-threaded; the compiled executables come from the persistent cache) and drawing figures
(matplotlib, single-threaded). Neither shares a core inside one process, so the lab hands out one
family per task to a :class:`~concurrent.futures.ProcessPoolExecutor` (``spawn`` start method: JAX is not
fork-safe) and merges the single-family :class:`~jturbo.lab.compare.Comparison` s in the order the
families were asked for; the figures are then rendered the same way, one figure per task. Tasks are
taken by whichever worker is free (dynamic balancing). Every worker enables the same persistent
compilation cache as the parent (when the parent has one), so what one process compiled the others load.

Cost: every worker imports JAX and matplotlib and traces its families' solvers and predictions again
(the compiled executables come from the cache, the tracing does not), and each figure task receives
the pickled comparison. Measured on a shared, loaded 2-core machine, two workers were slower than one
process (README, "Performance"), so ``jturbo compare`` defaults to one process; with idle cores and
many families the pool pays off.

The result is the same as the single-process :func:`jturbo.lab.compare.compare` (same fits, same rows in
the same order); only the timings differ. Families passed as objects must be picklable and importable
in the workers (registry families are passed by name).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd


def _init_worker(cache_dir: str | None):
    import matplotlib

    matplotlib.use("Agg")
    if cache_dir:
        from jturbo.cli.compare import enable_compilation_cache

        enable_compilation_cache(cache_dir)


def current_cache_dir() -> str | None:
    """The persistent compilation cache folder of this process (None when off)."""
    import jax

    try:
        return jax.config.jax_compilation_cache_dir or None
    except AttributeError:
        return None


def make_executor(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes sharing this process' compilation cache."""
    import multiprocessing as mp

    return ProcessPoolExecutor(max_workers=int(workers), mp_context=mp.get_context("spawn"),
                               initializer=_init_worker, initargs=(current_cache_dir(),))


def _compare_one(m, family, protocols, options):
    from jturbo.lab.compare import compare

    return compare(m, families=[family], protocols=protocols, **options)


def merge(comparisons, names=None):
    """One :class:`Comparison` from single-family comparisons of the same map and protocols."""
    from jturbo.lab.compare import Comparison

    cs = list(comparisons)
    first = cs[0]
    names = names or [n for c in cs for n in c.families]
    runs, timings, failures, grids, curves = {}, {"families": {}}, [], {}, {}
    for c in cs:
        runs.update(c.runs)
        timings["families"].update(c.timings["families"])
        grids.update(c.grids)
        curves.update(c.curves)
    order = {n: i for i, n in enumerate(names)}

    def cat(attr):
        df = pd.concat([getattr(c, attr) for c in cs], ignore_index=True)
        if len(df):
            df = df.iloc[df.family.map(order).argsort(kind="stable")].reset_index(drop=True)
        return df

    for n in names:
        for c in cs:
            failures += [f for f in c.failures if f["family"] == n]
    settings = dict(first.settings, families=list(names))
    timings["total_s"] = max(c.timings.get("total_s", 0.0) for c in cs)
    return Comparison(first.map, cat("metrics"), cat("sanity"), cat("residuals"),
                      {n: runs[n] for n in names}, first.plans, failures, settings, timings, grids, curves)


def compare_parallel(m, families="all", protocols="all", *, executor: ProcessPoolExecutor, progress=False,
                     **options):
    """:func:`jturbo.lab.compare.compare`, one family per task on ``executor`` (see the module docstring)."""
    import sys
    import time

    from tqdm import tqdm

    from jturbo.api import load_map
    from jturbo.lab.compare import resolve_families
    from jturbo.lab.protocols import resolve_protocols

    t0 = time.perf_counter()
    m = load_map(m)
    protocols = resolve_protocols(protocols)  # bad names fail here, before any work
    entries = resolve_families(m.kind, families)
    # registry families travel by name (the worker builds them); others as objects
    items = [e.name if e.by_name else e.family for e in entries]
    futures = [executor.submit(_compare_one, m, item, protocols, options) for item in items]
    done = []
    with tqdm(total=len(futures), desc="compare", unit="family", file=sys.stderr, disable=not progress,
              leave=False) as bar:
        for f in futures:
            done.append(f.result())
            bar.update(1)
    c = merge(done, [e.name for e in entries])
    c.settings["workers"] = getattr(executor, "_max_workers", None)
    c.timings["total_s"] = time.perf_counter() - t0
    return c


def _render(c, name: str, folder: str, dpi: float) -> str:
    from jturbo.lab import figures
    from jturbo.plot import save_figure

    fig = figures.figure_by_name(c, name)
    save_figure(fig, Path(folder) / name, dpi=dpi, overwrite=True)
    return name


def _render_many(c, names, folder: str, dpi: float) -> list[str]:
    return [_render(c, n, folder, dpi) for n in names]


def warm_up() -> bool:
    """A no-op task that makes a fresh worker import matplotlib and the figure code (submit it early:
    the worker then starts while this process is still fitting)."""
    import matplotlib.figure  # noqa: F401

    from jturbo.lab import figures  # noqa: F401

    return True


def render_figures(c, folder, names, *, executor: ProcessPoolExecutor, dpi: float, progress=None,
                   share: bool = False) -> list[Path]:
    """Render the named figures of :func:`jturbo.lab.figures.figure_names` on ``executor``.

    ``share=True``: this process renders every second figure itself while the pool renders the others
    as ONE task (the comparison is pickled once): with a one-worker pool, two cores draw at once.
    """
    if share:
        from concurrent.futures.process import BrokenProcessPool

        remote, local = list(names[0::2]), list(names[1::2])  # names come costliest first
        try:
            future = executor.submit(_render_many, c, remote, str(folder), dpi) if remote else None
        except BrokenProcessPool:  # the helper process died (e.g. could not start): draw everything here
            future, local = None, list(names)
        for n in local:
            _render(c, n, str(folder), dpi)
            if progress is not None:
                progress(n)
        if future is not None:
            try:
                done = future.result()
            except BrokenProcessPool:
                done = [_render(c, n, str(folder), dpi) for n in remote]
            for n in done:
                if progress is not None:
                    progress(n)
        return [Path(folder) / n for n in names]
    futures = [executor.submit(_render, c, n, str(folder), dpi) for n in names]
    out = []
    for f in futures:
        name = f.result()
        out.append(Path(folder) / name)
        if progress is not None:
            progress(name)
    return out
