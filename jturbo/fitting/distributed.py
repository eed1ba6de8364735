"""``fit_batch_distributed``: one entry point for batch fits on one device, several local devices,
several processes on one host, or a Dask cluster (docs/scaling.md says when each pays off).

Every backend runs the same compiled per-lane kernel as :func:`jturbo.fitting.fit_batch` and returns
the same batched :class:`FitResult` (lane results identical to ``fit_batch``; tested to 1e-12).
"""

from __future__ import annotations

from typing import Any, Callable

from jturbo.fitting.batch import fit_batch
from jturbo.fitting.problem import FitInputError
from jturbo.fitting.result import FitResult

BACKENDS = ("local", "sharded", "processes", "dask")


def fit_batch_distributed(
    residual: Callable,
    params0_batched: Any,
    data_batched: Any,
    *,
    backend: str = "local",
    n_workers: int | None = None,
    client=None,
    pool=None,
    devices=None,
    cache_dir: str | None = None,
    **lsq_kwargs,
) -> FitResult:
    """Fit B problems (leading batch axis of params0 and data) on the chosen backend.

    Args:
        residual: ``residual(params, data) -> 1-D array``. For "processes" and "dask" it must be a
            module-level function importable by the workers (docs/scaling.md, "The residual contract").
        params0_batched, data_batched: as for :func:`jturbo.fitting.fit_batch`.
        backend: ``"local"`` (``fit_batch`` in this process), ``"sharded"`` (the batch split over
            local devices with ``jax.sharding``; :mod:`jturbo.fitting.sharding`), ``"processes"`` (a
            spawn process pool on this host; :mod:`jturbo.fitting.pool`), ``"dask"`` (Dask
            distributed; :mod:`jturbo.fitting.cluster`).
        n_workers: "sharded": number of devices (default all); "processes": pool size (default 2)
            unless ``pool`` is given; "dask": number of shards (default one per Dask worker).
        client: "dask" only: scheduler address, ``dask.distributed.Client`` or cluster object.
        pool: "processes" only: an open :class:`jturbo.fitting.pool.FitPool` to reuse.
        devices: "sharded" only: explicit device list (overrides ``n_workers``).
        cache_dir: "processes"/"dask": JAX persistent compilation cache directory of the workers.
        lsq_kwargs: ``weights``, ``data_in_axes``, ``transform``, ``free``, ``options``
            (:class:`jturbo.fitting.SolverOptions`; the old solver keywords are deprecated).

    Returns:
        Batched :class:`FitResult`; ``timings["backend"]`` names the backend.
    """
    if backend not in BACKENDS:
        raise FitInputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    misplaced = [name for name, value, ok in (
        ("client", client, ("dask",)), ("pool", pool, ("processes",)), ("devices", devices, ("sharded",)),
        ("cache_dir", cache_dir, ("processes", "dask")),
    ) if value is not None and backend not in ok]
    if misplaced:
        raise FitInputError(f"argument(s) {misplaced} do not apply to backend {backend!r}")
    if backend == "local":
        if n_workers not in (None, 1):
            raise FitInputError(f"backend 'local' runs in this process; n_workers={n_workers!r} does not apply")
        result = fit_batch(residual, params0_batched, data_batched, **lsq_kwargs)
        result.timings["backend"] = "local"
        return result
    if backend == "sharded":
        from jturbo.fitting.sharding import fit_batch_sharded

        return fit_batch_sharded(residual, params0_batched, data_batched,
                                 devices=devices if devices is not None else n_workers, **lsq_kwargs)
    if backend == "processes":
        from jturbo.fitting.pool import fit_batch_processes

        if pool is not None and n_workers is not None and n_workers != pool.n_workers:
            raise FitInputError(f"n_workers={n_workers} differs from the given pool's {pool.n_workers} workers")
        return fit_batch_processes(residual, params0_batched, data_batched, n_workers=n_workers or 2, pool=pool,
                                   cache_dir=cache_dir, **lsq_kwargs)
    from jturbo.fitting.cluster import fit_batch_dask

    return fit_batch_dask(residual, params0_batched, data_batched, client=client, n_shards=n_workers,
                          cache_dir=cache_dir, **lsq_kwargs)
