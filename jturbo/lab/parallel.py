"""Run a comparison and its figures on several CPU cores, in spawned worker processes.

Why processes. A warm ``jturbo compare`` spends its time tracing the families' solvers and predictions
(Python, single-threaded; the compiled executables come from the persistent cache), running them (small
XLA:CPU programs, mostly on one core) and drawing figures (matplotlib, single-threaded): one process
uses about one core. Threads are no way out: two XLA:CPU executions at once in one process can deadlock
on 2 cores (see :mod:`jturbo.cli.compare`). Workers are spawned (JAX is not fork-safe) and enable the
parent's persistent compilation cache, so what one process compiled the others load.

Two ways to share the work; both give the same result as the one-process
:func:`jturbo.lab.compare.compare` (same fits, same rows in the same order), only the timings differ:

* :func:`compare_shared` (what ``jturbo compare`` does on 2 or more cores): THIS process and a
  one-worker pool take units of work from one queue, costliest first (:func:`work_items`), and each draws
  the map figure of what it fitted at once; the figures of all families together are then split between
  the two (:func:`render_figures` with ``share=True``).
* :func:`compare_parallel`: every unit of work is a task on a pool of N workers while this process
  waits; the figures are rendered one per task. Each worker imports JAX and matplotlib and traces its
  families' programs again, so on 2 cores this is slower than :func:`compare_shared`.

A unit of work is one family, or a family that fits other compared families inside its own fit
(``hybrid``) together with those members: compared in one process, in one call, their fits are reused
(:mod:`jturbo.compressor.memo`). Families passed as objects must be picklable and importable in the
workers for :func:`compare_parallel` (registry families are passed by name); :func:`compare_shared`
fits them in this process.

Process hygiene is the one process pool's (:mod:`jturbo.processes`, shared with the fitting's
``FitPool``): every worker ignores SIGINT, watches its parent and exits at once when the parent is gone,
loads the parent's compilation cache; :func:`jturbo.processes.stop_executor` with ``kill=True`` terminates
the workers and waits until they are gone; ``--workers`` is capped by :func:`jturbo.processes.cap_workers`
(usable cores, available memory). The lab adds a thread lock for tqdm (no named semaphore to leak) and
matplotlib's Agg backend (:func:`_lab_worker_setup`).
"""

from __future__ import annotations

import threading
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pandas as pd

from jturbo.lab.comparison import Comparison, compare_in_process, resolve_families
from jturbo.processes import (  # noqa: F401 (the pool's helpers, re-exported for the cli and the tests)
    WORKER_MEMORY_BYTES,
    cap_workers,
    spawn_executor,
    stop_executor,
    usable_cores,
)


def _lab_worker_setup():
    """The lab's part of a worker's set-up (after :func:`jturbo.processes.init_worker`): tqdm's default
    lock is a multiprocessing RLock, in a spawned worker a named semaphore registered with the resource
    tracker: a worker stopped mid-task (SIGTERM from its parent) would leave it behind and the tracker warn
    about a "leaked semaphore" after everything exited; a thread lock is all it needs. Figures draw with
    the Agg backend."""
    from tqdm import tqdm

    tqdm.set_lock(threading.RLock())
    import matplotlib

    matplotlib.use("Agg")


def make_executor(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes sharing this process' compilation cache
    (:func:`jturbo.processes.spawn_executor`: each worker ignores SIGINT, exits by itself when this process
    dies) and set up for the lab (:func:`_lab_worker_setup`)."""
    return spawn_executor(workers, initializer=_lab_worker_setup)


def _compare_one(m, family, protocols, options, figure_folder: str | None = None, dpi: float | None = None):
    """The comparison of one family (or a list of families, compared in one call); with ``figure_folder``
    their map figures are drawn there at once (a family's map figure needs nothing of the others)."""
    c = compare_in_process(m, families=list(family) if isinstance(family, (list, tuple)) else [family],
                           protocols=protocols, **options)
    if figure_folder is not None:
        from jturbo.lab import figures

        for name in c.families:
            _render(c, figures.family_figure_name(name), figure_folder, dpi or figures.DPI)
    return c


def merge(comparisons, names=None):
    """One :class:`Comparison` from single-family comparisons of the same map and protocols."""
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
    family_options = {}
    for c in cs:
        family_options.update(c.settings.get("family_options", {}))
    settings = dict(first.settings, families=list(names), family_options=family_options)
    timings["total_s"] = max(c.timings.get("total_s", 0.0) for c in cs)
    return Comparison(first.map, cat("metrics"), cat("sanity"), cat("residuals"),
                      {n: runs[n] for n in names}, first.plans, failures, settings, timings, grids, curves)


def compare_parallel(m, families="all", protocols="all", *, executor: ProcessPoolExecutor, progress=False,
                     **options):
    """:func:`jturbo.lab.compare.compare`, one unit of work per task on ``executor`` (a family, or a family
    with the members it reuses: :func:`work_items`; see the module docstring)."""
    import sys
    import time

    from tqdm import tqdm

    from jturbo.api import load_map
    from jturbo.lab.protocols import resolve_protocols

    t0 = time.perf_counter()
    m = load_map(m)
    protocols = resolve_protocols(protocols)  # bad names fail here, before any work
    entries = resolve_families(m.kind, families)
    # registry families travel by name (the worker builds them); others as objects
    items = work_items(entries)
    futures = [executor.submit(_compare_one, m, [entries[i].name if entries[i].by_name else entries[i].family
                                                 for i in g], protocols, options) for g in items]
    done = []
    with tqdm(total=len(entries), desc="compare", unit="family", file=sys.stderr, disable=not progress,
              leave=False) as bar:
        for g, f in zip(items, futures):
            done.append(f.result())
            bar.update(len(g))
    c = merge(done, [e.name for e in entries])
    c.settings["workers"] = getattr(executor, "_max_workers", None)
    c.timings["total_s"] = time.perf_counter() - t0
    return c


def relative_cost(entry) -> float:
    """The family's declared ``relative_cost`` (:mod:`jturbo.family`: warm run time in a comparison
    relative to the cheap grey boxes), used only to hand out the costliest work first in
    :func:`compare_shared` (longest-first scheduling keeps the two processes finishing together); 1 for
    a family that could not be built."""
    return 1.0 if entry.family is None else float(entry.family.relative_cost)


def work_items(entries) -> list[tuple[int, ...]]:
    """Indices of ``entries`` grouped into units of work, costliest first.

    A family that fits other families inside its own fit (``member_families()``, e.g. ``hybrid``: Canova
    and MLS) forms one unit with those of its members that are compared too, members first: compared in
    one process, in one :func:`jturbo.lab.compare.compare` call, its member fits are reused
    (:mod:`jturbo.compressor.memo`) instead of being made again in the other process."""
    claimed: set[int] = set()
    groups = []
    for i, e in enumerate(entries):
        members = () if e.family is None else e.family.member_families()
        if i in claimed or not members:
            continue
        mine = [j for j, f in enumerate(entries) if j != i and j not in claimed and f.family is not None
                and any(_same_family(f.family, g) for g in members)]
        if mine:
            groups.append(tuple(mine) + (i,))
            claimed.update(mine + [i])
    groups += [(i,) for i in range(len(entries)) if i not in claimed]

    def cost(g):
        return sum(relative_cost(entries[i]) for i in g)

    return sorted(groups, key=lambda g: -cost(g))


def _same_family(a, b) -> bool:
    try:
        return type(a) is type(b) and bool(a == b)
    except Exception:  # noqa: BLE001 - families with array fields may not compare; then they differ
        return False


def compare_shared(m, families="all", protocols="all", *, executor: ProcessPoolExecutor, progress=False,
                   figure_folder=None, dpi: float | None = None, **options):
    """:func:`jturbo.lab.compare.compare` with the families shared between THIS process and ``executor``.

    Both take the next unit of work (a family, or a family with the members it reuses:
    :func:`work_items`) from one queue, costliest first, whenever they are free, so with a one-worker
    pool two cores fit at once and neither waits for the other. A feeder thread hands the units to the
    pool and waits for them; it runs no JAX computation itself (two XLA executions in one process can
    deadlock, see :mod:`jturbo.cli.compare`). Families passed as
    objects are fitted here (they may not be importable in the worker). When the worker process dies,
    its family is fitted here. The result equals the one-process comparison (same rows, same order).

    ``figure_folder``: whoever fitted a family also draws its map figure
    (:func:`jturbo.lab.figures.family_figure_name`) into that existing folder right away, so the figures
    of one family are drawn while the other process still fits; pass the names to
    :func:`jturbo.lab.report.write_report` (``drawn=``) so that it does not draw them again.
    """
    import sys
    import time

    from tqdm import tqdm

    from jturbo.api import load_map
    from jturbo.compressor.memo import reuse_fits
    from jturbo.lab.protocols import resolve_protocols

    t0 = time.perf_counter()
    m = load_map(m)
    protocols = resolve_protocols(protocols)
    entries = resolve_families(m.kind, families)
    folder = None if figure_folder is None else str(figure_folder)
    items = work_items(entries)
    shared = deque(g for g in items if all(entries[i].by_name for i in g))
    local_only = deque(g for g in items if not all(entries[i].by_name for i in g))
    lock = threading.Lock()
    done: dict[int, object] = {}
    errors: list[BaseException] = []
    bar = tqdm(total=len(entries), desc="compare", unit="family", file=sys.stderr, disable=not progress,
               leave=False)

    def take(*queues):
        with lock:
            for q in queues:
                if q:
                    return q.popleft()
        return None

    def finish(g, c):
        with lock:
            for i in g:
                done[i] = c
            bar.update(len(g))

    def feeder():
        while not errors:
            g = take(shared)
            if g is None:
                return
            try:
                names = [entries[i].name for i in g]
                finish(g, executor.submit(_compare_one, m, names, protocols, options, folder, dpi).result())
            except BrokenProcessPool:  # the worker died: this process fits the rest
                with lock:
                    shared.appendleft(g)
                return
            except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
                errors.append(e)
                return

    thread = threading.Thread(target=feeder, name="jturbo-compare-feeder", daemon=True)
    thread.start()
    try:
        with reuse_fits():  # one scope for everything fitted here (see jturbo.compressor.memo)
            while True:
                while not errors and (g := take(local_only, shared)) is not None:
                    fams = [entries[i].name if entries[i].by_name else entries[i].family for i in g]
                    finish(g, _compare_one(m, fams, protocols, options, folder, dpi))
                thread.join()
                if errors or not shared:  # shared left over only when the worker died
                    break
    finally:
        bar.close()
    if errors:
        raise errors[0]
    parts = list({id(c): c for c in (done[i] for i in range(len(entries)))}.values())
    c = merge(parts, [e.name for e in entries])
    c.settings["workers"] = "shared"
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

    from jturbo.lab import comparison, figures  # noqa: F401

    return True


def render_figures(c, folder, names, *, executor: ProcessPoolExecutor, dpi: float, progress=None,
                   share: bool = False) -> list[Path]:
    """Render the named figures of :func:`jturbo.lab.figures.figure_names` on ``executor``.

    ``share=True``: this process renders every second figure itself while the pool renders the others
    as ONE task (the comparison is pickled once): with a one-worker pool, two cores draw at once.
    """
    if share:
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
