"""Scale-out layer (b): a batch of fits spread over processes on one host (a *spawn* process pool).

The pool is jturbo's one process pool (:func:`jturbo.processes.spawn_executor`, shared with the lab):
each worker is one fresh Python/JAX process (no forked JAX runtime state, the only safe way to run JAX
in children) that ignores SIGINT, exits when this process dies and enables JAX's persistent
compilation cache in a directory shared by all workers; its own initializer
(:func:`jturbo.fitting.shards.configure_worker`) imports jturbo (float64) and counts cache events. The batch is cut
into equal shards (the last padded with copies of the last problem), so every worker needs the same
compiled solve; with ``compile_first=True`` (default) one worker compiles it and writes it to the
cache before the shards are sent out, and the other workers load it from disk instead of
recompiling. A pool kept open across calls also keeps each worker's in-memory compiled-solver cache.

The residual contract: the residual travels to the workers *by reference* (module and name) and is
imported there, so it must be a function defined with ``def`` at the top level of an importable
module (or of the ``__main__`` script file, guarded by ``if __name__ == "__main__":`` as ``spawn``
requires). Lambdas, nested functions and functions typed into an interactive session are rejected
with :class:`jturbo.fitting.FitInputError` before any process starts. Parameters, data and weights
must be picklable (numpy arrays are).

Each shard runs :func:`jturbo.fitting.fit_batch`'s kernel (:class:`BatchSolver`); lanes are
independent, so the merged result equals the single-process ``fit_batch`` result.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable

from jturbo.fitting.problem import FitInputError
from jturbo.fitting.result import FitResult
from jturbo.processes import spawn_executor
from jturbo.fitting.shards import (
    ShardError,
    assemble,
    check_importable,
    configure_worker,
    default_cache_dir,
    job_shape_key,
    make_jobs,
    make_solver,
    solve_shard,
    split_kwargs,
    worker_info,
)


def worker_info_after(delay_s: float) -> dict:
    """:func:`worker_info` after a short sleep (lets a pool's start-up reach every worker)."""
    time.sleep(delay_s)
    return worker_info()


class FitPool:
    """A pool of spawned JAX worker processes for batch fits (a context manager).

    Args:
        n_workers: number of worker processes (one JAX process each).
        cache_dir: JAX persistent compilation cache directory shared by the workers (None:
            :func:`jturbo.fitting.shards.default_cache_dir`; ``""``: no persistent cache).
        min_compile_time_s: compilations at least this long are written to the cache (default 0:
            all; JAX's own default of 1 s would skip small solves).
        compile_first: compile each new solve in one worker before dispatching the shards, so
            the other workers load it from the persistent cache instead of compiling it too.
    """

    def __init__(self, n_workers: int = 2, *, cache_dir: str | None = None, min_compile_time_s: float = 0.0,
                 compile_first: bool = True):
        if int(n_workers) != n_workers or n_workers < 1:
            raise FitInputError(f"n_workers must be an integer >= 1, got {n_workers!r}")
        self.n_workers = int(n_workers)
        self.cache_dir = default_cache_dir() if cache_dir is None else cache_dir
        self.min_compile_time_s = float(min_compile_time_s)
        self.compile_first = bool(compile_first)
        self._compiled: set = set()
        self._executor: ProcessPoolExecutor | None = spawn_executor(
            self.n_workers, cache_dir=self.cache_dir, initializer=configure_worker,
            initargs=(self.cache_dir, self.min_compile_time_s))
        self.startup_s: float | None = None

    # ------------------------------------------------------------------ lifecycle

    def __enter__(self) -> "FitPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Shut the worker processes down (waits for running shards)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def _submit(self, fn, *args):
        if self._executor is None:
            raise FitInputError("this FitPool is closed")
        return self._executor.submit(fn, *args)

    def start(self, timeout_s: float = 120.0) -> list[dict]:
        """Start every worker now (each imports JAX: seconds) and return their :func:`worker_info`.

        Optional: workers otherwise start on the first fit. Waits until every worker has answered
        (or ``timeout_s``); sets :attr:`startup_s`.
        """
        t0 = time.perf_counter()
        infos: dict[int, dict] = {}
        try:
            while len(infos) < self.n_workers:
                futures = [self._submit(worker_info_after, 0.05) for _ in range(self.n_workers)]
                for f in futures:
                    info = f.result(timeout=max(1.0, timeout_s - (time.perf_counter() - t0)))
                    infos[info["pid"]] = info
                if time.perf_counter() - t0 > timeout_s:
                    raise TimeoutError
        except BrokenProcessPool as exc:
            raise ShardError(f"the worker processes failed to start: {exc}") from exc
        except TimeoutError:
            raise ShardError(
                f"only {len(infos)} of {self.n_workers} worker processes answered within {timeout_s} s"
            ) from None
        self.startup_s = time.perf_counter() - t0
        return list(infos.values())

    # ------------------------------------------------------------------ fitting

    def fit_batch(
        self,
        residual: Callable,
        params0_batched: Any,
        data_batched: Any,
        *,
        n_shards: int | None = None,
        compile_first: bool | None = None,
        weights=None,
        data_in_axes: Any = 0,
        **lsq_kwargs,
    ) -> FitResult:
        """:func:`jturbo.fitting.fit_batch` with the batch cut into ``n_shards`` (default: one per
        worker) shards fitted by the workers; same result. ``compile_first``: None = the pool's
        setting. ``timings`` gain ``backend``,
        ``n_workers``, ``n_shards``, ``compile_first_s``, ``wall_s`` and ``shards`` (per shard: pid,
        n, compile_s, run_s, task_s, persistent_cache = "memory" | "hit" | "miss" | "off")."""
        check_importable(residual)
        solver_kw, opts = split_kwargs(lsq_kwargs, "FitPool.fit_batch")
        t0 = time.perf_counter()
        solver = make_solver(residual, params0_batched, weights=weights, data_in_axes=data_in_axes, **solver_kw)
        args = solver.prepare(params0_batched, data_batched, weights)
        jobs = make_jobs(residual, args, solver, n_shards or self.n_workers, solver_kw, params0_batched,
                         self.cache_dir, self.min_compile_time_s)
        key = job_shape_key(solver, jobs[0])
        first = None
        if compile_first is None:
            compile_first = self.compile_first
        if compile_first and key not in self._compiled:
            first = self._run([dict(jobs[0], compile_only=True)])[0]
        t1 = time.perf_counter()
        outs = self._run(jobs)
        t2 = time.perf_counter()
        self._compiled.add(key)
        B = int(args[0].shape[0])
        timings = {
            "backend": "processes", "n_workers": self.n_workers, "n_shards": len(jobs),
            "compile_first_s": 0.0 if first is None else first["compile_s"],
            "compile_first_cache": None if first is None else first["persistent_cache"],
            "run_s": t2 - t1, "fits_per_s": B / (t2 - t1), "wall_s": t2 - t0, "cache_dir": self.cache_dir or None,
        }
        timings["compile_s"] = timings["compile_first_s"] + max(o["compile_s"] for o in outs)
        result = assemble(solver, outs, timings)
        if opts.throw:
            result.raise_if_failed()
        return result

    def _run(self, jobs: list[dict]) -> list[dict]:
        futures = [self._submit(solve_shard, job) for job in jobs]
        outs = []
        for job, fut in zip(jobs, futures):
            try:
                outs.append(fut.result())
            except BrokenProcessPool as exc:
                raise ShardError(
                    f"a worker process died while fitting lanes {job['shard'][0]}..{job['shard'][1] - 1} "
                    f"(this FitPool is now unusable; open a new one): {exc}"
                ) from exc
            except Exception as exc:
                raise ShardError(
                    f"shard of lanes {job['shard'][0]}..{job['shard'][1] - 1} failed in its worker: "
                    f"{type(exc).__name__}: {exc}"
                ) from exc
        return outs


def fit_batch_processes(
    residual: Callable,
    params0_batched: Any,
    data_batched: Any,
    *,
    n_workers: int = 2,
    pool: FitPool | None = None,
    cache_dir: str | None = None,
    **kwargs,
) -> FitResult:
    """Batch fit on a spawn process pool: ``pool`` if given (kept open), else a temporary
    :class:`FitPool` of ``n_workers`` (its start-up time is in ``timings["startup_s"]``).
    ``kwargs``: as for :meth:`FitPool.fit_batch` (``n_shards``, ``compile_first``, ``weights``,
    ``data_in_axes`` and the ``fit_batch`` keywords)."""
    if pool is not None:
        if cache_dir is not None:
            raise FitInputError("cache_dir is set by the FitPool; do not pass it together with pool=")
        return pool.fit_batch(residual, params0_batched, data_batched, **kwargs)
    check_importable(residual)  # before starting processes
    with FitPool(n_workers, cache_dir=cache_dir) as p:
        p.start()
        result = p.fit_batch(residual, params0_batched, data_batched, **kwargs)
        result.timings["startup_s"] = p.startup_s
        return result
