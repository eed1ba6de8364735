"""Scale-out layer (c): a batch of fits spread over machines with Dask distributed (``jturbo[cluster]``).

No networking of our own: the batch is cut into equal shards (the last padded with copies of the
last problem), each shard is one Dask task (:func:`jturbo.fitting.shards.solve_shard`) that runs
``fit_batch``'s compiled kernel in a Dask worker process, and the pieces are merged into one batched
:class:`FitResult` equal to the single-process ``fit_batch`` result.

Where the work runs (``client=``):

* a scheduler address, ``"tcp://head-node:8786"`` (workers started with ``dask worker ADDRESS
  --nworkers 1 --nthreads 1`` on each machine): a client is opened for the call and closed after;
* a ``dask.distributed.Client`` (kept open);
* a cluster object with a ``scheduler_address``: ``distributed.LocalCluster`` or a dask-jobqueue
  cluster, e.g. on Slurm (dask-jobqueue is *not* a dependency; :func:`slurm_cluster` imports it
  lazily)::

      from jturbo.fitting.cluster import slurm_cluster
      cluster = slurm_cluster(cores=4, processes=1, memory="8GB", walltime="01:00:00",
                              job_extra_directives=["--partition=short"])
      cluster.scale(jobs=8)            # 8 Slurm jobs = 8 Dask workers = 8 JAX processes
      result = fit_batch_distributed(residual, p0, data, backend="dask", client=cluster)

* None: the current default client (``distributed.get_client()``), else a clear error.

Each Dask worker process should run one task at a time (``--nthreads 1``, ``threads_per_worker=1``):
JAX already uses the cores of its process, and one JAX process per worker keeps the compiled-solver
cache coherent. Workers enable JAX's persistent compilation cache in ``cache_dir`` (resolved on the
worker: None means ``$JTURBO_JAX_CACHE_DIR`` or ``~/.cache/jturbo/jax_compilation_cache`` there; a
directory on a shared filesystem lets every machine reuse one compilation). jturbo must be installed
on the workers, and the residual must follow the contract of :mod:`jturbo.fitting.pool` (a
module-level function importable on the workers; functions of the ``__main__`` script or a notebook
are shipped by value by Dask's cloudpickle).
"""

from __future__ import annotations

import time
import uuid
from typing import Any, Callable

from jturbo.fitting.problem import FitInputError
from jturbo.fitting.result import FitResult
from jturbo.fitting.shards import (
    BackendUnavailableError,
    ShardError,
    assemble,
    check_importable,
    make_jobs,
    make_solver,
    solve_shard,
    split_kwargs,
)

_INSTALL_HINT = "install the optional extra: pip install 'jturbo[cluster]' (dask[distributed])"


def require_distributed():
    """The ``distributed`` module, or :class:`BackendUnavailableError` saying how to install it."""
    try:
        import distributed
    except ImportError as exc:
        raise BackendUnavailableError(
            f"the 'dask' backend needs dask.distributed, which is not installed; {_INSTALL_HINT}"
        ) from exc
    return distributed


def slurm_cluster(**kwargs):
    """A ``dask_jobqueue.SLURMCluster(**kwargs)`` (dask-jobqueue imported only here, not required)."""
    require_distributed()
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError as exc:
        raise BackendUnavailableError(
            "slurm_cluster needs dask-jobqueue, which is not installed: pip install dask-jobqueue"
        ) from exc
    return SLURMCluster(**kwargs)


def connect(client=None):
    """(Client, owned) for a scheduler address, a Client, a cluster object or None (default client).

    ``owned`` is True when the Client was opened here (the caller closes it).
    """
    distributed = require_distributed()
    if client is None:
        try:
            return distributed.get_client(), False
        except ValueError:
            raise FitInputError(
                "backend 'dask' needs client=: a scheduler address ('tcp://host:8786'), a "
                "dask.distributed.Client, or a cluster object (LocalCluster, dask_jobqueue.SLURMCluster)"
            ) from None
    if isinstance(client, distributed.Client):
        return client, False
    if isinstance(client, str):
        return distributed.Client(client), True
    if hasattr(client, "scheduler_address"):
        return distributed.Client(client), True
    raise FitInputError(
        "client must be a scheduler address, a dask.distributed.Client or a cluster object, "
        f"got {type(client).__name__}"
    )


def n_dask_workers(client, wait_s: float = 60.0) -> int:
    """Number of workers of the cluster (waits up to ``wait_s`` for the first one)."""
    n = len(client.nthreads())
    if n == 0:
        try:
            client.wait_for_workers(1, timeout=wait_s)
        except TimeoutError:
            raise ShardError(
                f"the Dask cluster at {client.scheduler.address} has no workers after {wait_s} s"
            ) from None
        n = len(client.nthreads())
    return n


def fit_batch_dask(
    residual: Callable,
    params0_batched: Any,
    data_batched: Any,
    *,
    client=None,
    n_shards: int | None = None,
    cache_dir: str | None = None,
    compile_first: bool = False,
    weights=None,
    data_in_axes: Any = 0,
    **lsq_kwargs,
) -> FitResult:
    """:func:`jturbo.fitting.fit_batch` with one Dask task per shard (same result).

    ``n_shards``: default one per Dask worker. ``compile_first``: compile the solve in one worker
    first (pays off when the workers share ``cache_dir``). ``timings`` gain ``backend``,
    ``n_workers``, ``n_shards``, ``wall_s`` and ``shards`` (per shard: pid, n, compile_s, run_s,
    task_s, persistent_cache).
    """
    require_distributed()
    import cloudpickle  # a dependency of distributed

    check_importable(residual, by_value_main=True)
    solver_kw, opts = split_kwargs(lsq_kwargs, "fit_batch_dask")
    t0 = time.perf_counter()
    solver = make_solver(residual, params0_batched, weights=weights, data_in_axes=data_in_axes, **solver_kw)
    args = solver.prepare(params0_batched, data_batched, weights)
    cl, owned = connect(client)
    try:
        n_workers = n_dask_workers(cl)
        jobs = make_jobs(None, args, solver, n_shards or n_workers, solver_kw, params0_batched, cache_dir)
        payload = cloudpickle.dumps(residual)
        for job in jobs:
            job["residual_bytes"] = payload
        tag = uuid.uuid4().hex[:8]
        first = None
        if compile_first:
            first = _gather(cl, [dict(jobs[0], compile_only=True)], f"jturbo-compile-{tag}")[0]
        t1 = time.perf_counter()
        outs = _gather(cl, jobs, f"jturbo-fit-{tag}")
        t2 = time.perf_counter()
    finally:
        if owned:
            cl.close()
    B = int(args[0].shape[0])
    timings = {
        "backend": "dask", "n_workers": n_workers, "n_shards": len(jobs),
        "compile_first_s": 0.0 if first is None else first["compile_s"],
        "run_s": t2 - t1, "fits_per_s": B / (t2 - t1), "wall_s": t2 - t0,
    }
    timings["compile_s"] = timings["compile_first_s"] + max(o["compile_s"] for o in outs)
    result = assemble(solver, outs, timings)
    if opts.throw:
        result.raise_if_failed()
    return result


def _gather(client, jobs: list[dict], tag: str) -> list[dict]:
    futures = [client.submit(solve_shard, job, pure=False, key=f"{tag}-{i}") for i, job in enumerate(jobs)]
    outs = []
    for job, fut in zip(jobs, futures):
        try:
            outs.append(fut.result())
        except Exception as exc:
            client.cancel(futures)
            raise ShardError(
                f"Dask task for lanes {job['shard'][0]}..{job['shard'][1] - 1} failed: {type(exc).__name__}: {exc}"
            ) from exc
    return outs
