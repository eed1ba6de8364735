"""Splitting a batch of fits into shards and putting the pieces back together (scale-out helpers).

The scale-out layers (:mod:`jturbo.fitting.sharding`: devices, :mod:`jturbo.fitting.pool`: processes,
:mod:`jturbo.fitting.cluster`: Dask) all run the same pure batched kernel as
:func:`jturbo.fitting.fit_batch` (:meth:`BatchSolver.kernel`) on pieces of the leading batch axis.
Each lane of a vmapped solve is independent of the others (terminated lanes are frozen), so a lane's
result does not depend on which shard it ran in; the pieces are concatenated lane by lane and turned
into one batched :class:`FitResult` by :meth:`BatchSolver.finish`, exactly as ``fit_batch`` does.

Padding. Shards have equal sizes (one compiled shape for every worker/device, so a compiled solve is
reused); the batch is padded with *dummy problems*, copies of the last real problem (finite by
construction, and no slower than a real lane), whose results are dropped before merging.

This module also runs a shard inside a worker process (:func:`solve_shard`), enables JAX's persistent
compilation cache there (:func:`configure_worker`) and enforces the contract on residual functions
that must travel to other processes (:func:`check_importable`).
"""

from __future__ import annotations

import functools
import importlib
import os
import pickle
import sys
import time
import types
from typing import Callable

import jax
import numpy as np

from jturbo import _config  # noqa: F401  (float64 on, also in a worker that imports only this module)
from jturbo.errors import JturboError
from jturbo.fitting.batch import BatchSolver
from jturbo.fitting.kernel import _shape_key, run
from jturbo.fitting.options import LEGACY_KEYWORDS, SolverOptions, resolve_options
from jturbo.padding import pad_to
from jturbo.program_memory import release_if_near_limit
from jturbo.fitting.problem import FitInputError, _is_numeric_leaf
from jturbo.runtime import cache_location, enable_cache


class BackendUnavailableError(JturboError, ImportError):
    """A scale-out backend needs a package that is not installed (e.g. ``jturbo[cluster]``)."""


class ShardError(JturboError, RuntimeError):
    """A shard of a distributed batch fit failed in its worker (the message names the shard)."""


#: keyword arguments of ``fit_batch`` that define the problem (the parameter space)
PROBLEM_KWARGS = ("transform", "free")


def split_kwargs(lsq_kwargs: dict, where: str = "fit_batch") -> tuple[dict, SolverOptions]:
    """``(solver kwargs, options)`` from ``fit_batch``-style keyword arguments: the keywords of
    :func:`make_solver` (``transform``, ``free``, ``options``) and the resolved
    :class:`jturbo.fitting.SolverOptions` (from ``options=``, or from the deprecated solver keywords:
    DeprecationWarning)."""
    kw = dict(lsq_kwargs)
    options = kw.pop("options", None)
    problem = {k: kw.pop(k) for k in PROBLEM_KWARGS if k in kw}
    legacy = {k: kw.pop(k) for k in LEGACY_KEYWORDS if k in kw}
    if kw:
        raise FitInputError(
            f"unknown keyword argument(s) {sorted(kw)} for a batch fit; known: "
            f"{sorted(PROBLEM_KWARGS + ('options', 'weights', 'data_in_axes'))}"
        )
    opts = resolve_options(options, legacy, where, stacklevel=4)
    return dict(problem, options=opts), opts


def float_numpy(tree):
    """Numeric leaves -> float64 numpy arrays (picklable, no device transfer); other leaves untouched."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64) if _is_numeric_leaf(x) else x, tree)


def template_of(params0_batched):
    """One problem's params pytree (lane 0) from a batched one (every numeric leaf has axis 0)."""
    tree = float_numpy(params0_batched)
    num = [x for x in jax.tree_util.tree_leaves(tree) if _is_numeric_leaf(x)]
    if not num or any(np.ndim(x) == 0 for x in num):
        raise FitInputError("params0_batched: every numeric leaf needs a leading batch axis")
    return jax.tree_util.tree_map(lambda x: x[0] if _is_numeric_leaf(x) else x, tree)


def make_solver(residual: Callable, params0_batched, *, weights=None, data_in_axes=0, **solver_kw) -> BatchSolver:
    """The :class:`BatchSolver` that ``fit_batch`` builds for these arguments (same compiled kernel)."""
    w_axes = None if weights is None or np.ndim(weights) == 1 else 0
    return BatchSolver(
        residual, template_of(params0_batched), has_weights=weights is not None, data_in_axes=data_in_axes,
        weights_in_axes=w_axes, **solver_kw,
    )


# ----------------------------------------------------------------------------- lanes and shards


def _map_batched(fn, tree, in_axes):
    """Apply ``fn`` to the leaves of ``tree`` whose vmap axis (prefix tree ``in_axes``) is 0."""
    if in_axes is None:
        return tree
    if in_axes == 0 and not isinstance(in_axes, bool):
        return jax.tree_util.tree_map(fn, tree)
    if isinstance(in_axes, int):
        raise FitInputError(f"data_in_axes: only 0 (batched) or None (shared) are supported here, got {in_axes!r}")
    try:
        return jax.tree_util.tree_map(
            lambda ax, sub: _map_batched(fn, sub, ax), in_axes, tree, is_leaf=lambda x: x is None
        )
    except (ValueError, TypeError) as exc:
        raise FitInputError(f"data_in_axes must be 0, None or a tree prefix of the data: {exc}") from None


def pad_args(args: tuple, in_axes: tuple, size: int) -> tuple:
    """Kernel arguments with the batch axis padded to ``size`` by repeating the last problem."""

    return tuple(_map_batched(lambda x: pad_to(x, size), a, ax) for a, ax in zip(args, in_axes))


def slice_args(args: tuple, in_axes: tuple, start: int, stop: int) -> tuple:
    """Lanes [start, stop) of the kernel arguments (numpy); shared arguments are kept whole."""
    return tuple(_map_batched(lambda x: np.asarray(x)[start:stop], a, ax) for a, ax in zip(args, in_axes))


def to_numpy(tree):
    """Numeric leaves -> numpy arrays (for pickling to workers); other leaves (static parts of a
    params pytree, e.g. activation functions) untouched."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x) if _is_numeric_leaf(x) else x, tree)


def shard_bounds(n: int, n_shards: int) -> list[tuple[int, int]]:
    """Equal-size shard ranges [(start, stop)] over n lanes; each shard holds ceil(n / n_shards) lanes
    (the last ones are shorter or empty and get padded); empty shards are dropped."""
    if n_shards < 1:
        raise FitInputError(f"the number of shards must be >= 1, got {n_shards}")
    size = -(-n // n_shards)
    return [(s, min(s + size, n)) for s in range(0, n, size)]


def merge_raw(pieces: list[dict]) -> dict:
    """Concatenate raw kernel outputs (dicts of arrays with a leading batch axis) lane by lane."""
    return {k: np.concatenate([np.asarray(p[k]) for p in pieces], axis=0) for k in pieces[0]}


def take_raw(raw: dict, n: int) -> dict:
    """The first n lanes of a raw kernel output (drops the dummy problems)."""
    return {k: np.asarray(v)[:n] for k, v in raw.items()}


# ----------------------------------------------------------------------------- residual contract


def check_importable(fn: Callable, what: str = "residual", *, by_value_main: bool = False) -> None:
    """Raise :class:`FitInputError` unless ``fn`` can be sent to another process *by reference*.

    A worker process receives the residual as its module path and name and imports it there, so it
    must be a function defined at the top level of an importable module (or of the ``__main__``
    script, which ``spawn`` re-imports, when that script is a file). Lambdas, functions defined inside
    other functions, methods bound to local objects and functions of an interactive session are
    rejected. ``by_value_main``: allow ``__main__`` functions without a file (Dask's cloudpickle ships
    them by value).
    """
    base = fn.func if isinstance(fn, functools.partial) else fn
    if isinstance(base, types.FunctionType):
        qual, mod = base.__qualname__, base.__module__
        hint = (
            "; define it with `def` at the top level of a module that the workers can import "
            "(see docs/scaling.md, 'The residual contract')"
        )
        if "<lambda>" in qual:
            raise FitInputError(f"{what} is a lambda ({mod}.{qual}): worker processes cannot import it{hint}")
        if "<locals>" in qual:
            raise FitInputError(
                f"{what} {mod}.{qual} is defined inside another function: worker processes cannot import it{hint}"
            )
        if mod == "__main__":
            main = sys.modules.get("__main__")
            if getattr(main, "__file__", None) is None and not by_value_main:
                raise FitInputError(
                    f"{what} {qual} is defined in an interactive session (__main__ has no file): "
                    f"spawned workers cannot import it{hint}"
                )
        else:
            try:
                obj = importlib.import_module(mod)
                for part in qual.split("."):
                    obj = getattr(obj, part)
            except (ImportError, AttributeError):
                raise FitInputError(f"{what} {mod}.{qual} cannot be imported by its name{hint}") from None
            if obj is not base:
                raise FitInputError(
                    f"{what} {mod}.{qual} is not the object found under that name (redefined or decorated?){hint}"
                )
    try:
        pickle.dumps(fn)
    except Exception as exc:  # noqa: BLE001  (pickle raises many types)
        raise FitInputError(f"{what} {fn!r} cannot be pickled for the worker processes: {exc}") from None


# ----------------------------------------------------------------------------- worker side

_WORKER = {"configured": False, "cache_dir": None, "events": {}, "residuals": {}}
_RESIDUALS_KEPT = 32
_CACHE_EVENTS = {
    "/jax/compilation_cache/cache_hits": "hits",
    "/jax/compilation_cache/cache_misses": "misses",
    "/jax/compilation_cache/compile_requests_use_cache": "requests",
}


def _listener(event: str, **kwargs) -> None:
    name = _CACHE_EVENTS.get(event)
    if name is not None:
        _WORKER["events"][name] = _WORKER["events"].get(name, 0) + 1


def default_cache_dir() -> str:
    """The cache folder of :func:`jturbo.runtime.cache_location` (``$JTURBO_CACHE_DIR``, the older
    ``$JTURBO_JAX_CACHE_DIR``, a folder already given to JAX, else ``~/.cache/jturbo/jax``); ``""`` when
    the cache is disabled (``JTURBO_NO_CACHE=1``)."""
    folder, _ = cache_location()
    return "" if folder is None else str(folder)


def configure_worker(cache_dir: str | None, min_compile_time_s: float = 0.0) -> dict:
    """Prepare this (worker) process: float64 (``jturbo._config``) and JAX's persistent compilation cache.

    Idempotent. ``cache_dir=None`` uses :func:`default_cache_dir`; ``cache_dir=""`` leaves the cache
    off; the cache is set up by :func:`jturbo.runtime.enable_cache` (a folder that cannot be written:
    one warning, cache off). Must run before the process compiles anything (JAX decides once, at its
    first compilation, whether the cache is used). Every compiled executable whose compilation took at
    least ``min_compile_time_s`` is written (JAX's default, 1 s, would skip small solves).
    """
    if _WORKER["configured"]:
        return worker_info()
    if cache_dir is None:
        cache_dir = default_cache_dir()
    if cache_dir:
        if enable_cache(cache_dir) is None:
            cache_dir = ""
        else:
            if min_compile_time_s:
                jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
            jax.monitoring.register_event_listener(_listener)
    _WORKER.update(configured=True, cache_dir=cache_dir or None)
    return worker_info()


def worker_info() -> dict:
    """pid, JAX version, devices and persistent-cache counters of this process."""
    return {
        "pid": os.getpid(),
        "jax": jax.__version__,
        "devices": [str(d) for d in jax.devices()],
        "x64": bool(jax.config.jax_enable_x64),
        "cache_dir": _WORKER["cache_dir"],
        "cache_events": dict(_WORKER["events"]),
    }


def job_residual(job: dict) -> Callable:
    """The job's residual; a pickled one (``residual_bytes``, Dask) is unpickled once per process.

    The compiled-solver cache is keyed by the residual's identity. A function shipped by value
    (cloudpickle: ``__main__``, notebooks) would be a new object in every task, hence retraced and
    reloaded every time; keeping one object per distinct payload restores the in-memory cache hits.
    """
    payload = job.get("residual_bytes")
    if payload is None:
        return job["residual"]
    kept = _WORKER["residuals"]
    fn = kept.get(payload)
    if fn is None:
        fn = pickle.loads(payload)
        kept[payload] = fn
        while len(kept) > _RESIDUALS_KEPT:
            kept.pop(next(iter(kept)))
    return fn


def solve_shard(job: dict) -> dict:
    """Run one shard in this process (the task of a pool worker or a Dask worker).

    ``job``: residual, params0 (batched numpy tree), data, weights, data_in_axes, solver_kw,
    n_real (lanes to keep), compile_only, cache_dir. Returns raw kernel output (first n_real lanes),
    timings and the worker's persistent-cache verdict: ``"memory"`` (already compiled in this
    process), ``"hit"`` (loaded from the disk cache), ``"miss"`` (compiled and written) or ``"off"``.
    """
    configure_worker(job.get("cache_dir"), job.get("min_compile_time_s", 0.0))
    release_if_near_limit()  # a pool worker lives for many shards (jturbo.program_memory)
    t0 = time.perf_counter()
    solver = make_solver(
        job_residual(job), job["params0"], weights=job["weights"], data_in_axes=job["data_in_axes"], **job["solver_kw"]
    )
    args = solver.prepare(job["params0"], job["data"], job["weights"])
    before = dict(_WORKER["events"])
    exe, compile_s, in_memory = solver.compiled(args)
    after = _WORKER["events"]
    if in_memory:
        verdict = "memory"
    elif after.get("hits", 0) > before.get("hits", 0):
        verdict = "hit"
    elif after.get("requests", 0) > before.get("requests", 0):
        verdict = "miss"
    else:
        verdict = "off"
    out = {"pid": os.getpid(), "compile_s": compile_s, "persistent_cache": verdict, "n": int(job["n_real"])}
    if job.get("compile_only"):
        out.update(raw=None, run_s=0.0)
    else:
        raw, run_s = run(exe, args)
        out.update(raw=take_raw(raw, job["n_real"]), run_s=run_s)
    out["task_s"] = time.perf_counter() - t0
    return out


def make_jobs(residual, args: tuple, solver: BatchSolver, n_shards: int, solver_kw: dict, params0_batched, cache_dir, min_compile_time_s: float = 0.0) -> list[dict]:
    """One job per shard (equal sizes, last shard padded with copies of the last problem)."""
    p0, data, w = args[0], args[1], args[2]
    B = int(np.shape(p0)[0])
    bounds = shard_bounds(B, n_shards)
    size = bounds[0][1] - bounds[0][0]
    p0_np = float_numpy(params0_batched)
    data_np, w_np = to_numpy(data), (None if w is None else np.asarray(w))
    jobs = []
    for start, stop in bounds:
        pj = _slice_pad_params(p0_np, start, stop, size)
        (dj,) = pad_args(slice_args((data_np,), (solver.data_in_axes,), start, stop), (solver.data_in_axes,), size)
        wj = None
        if w_np is not None:
            wj = w_np if solver.weights_in_axes is None else pad_args((w_np[start:stop],), (0,), size)[0]
        jobs.append({
            "residual": residual, "params0": pj, "data": dj, "weights": wj, "data_in_axes": solver.data_in_axes,
            "solver_kw": solver_kw, "n_real": stop - start, "compile_only": False,
            "cache_dir": cache_dir, "min_compile_time_s": min_compile_time_s, "shard": (start, stop),
        })
    return jobs


def _slice_pad_params(p0_np, start, stop, size):
    def f(x):
        if not _is_numeric_leaf(x):
            return x
        return pad_to(np.asarray(x)[start:stop], size)

    return jax.tree_util.tree_map(f, p0_np)


def job_shape_key(solver: BatchSolver, job: dict):
    """Hashable key of the compiled solve a job needs (solver spec and shard shapes)."""
    numeric = [np.asarray(x) for x in jax.tree_util.tree_leaves(job["params0"]) if _is_numeric_leaf(x)]
    shapes = _shape_key((numeric, job["data"], job["weights"]))
    return (solver.spec.key, solver.in_axes, shapes)


def assemble(solver: BatchSolver, outs: list[dict], timings: dict):
    """Batched FitResult from the ordered shard outputs of :func:`solve_shard`."""
    raw = merge_raw([o["raw"] for o in outs])
    shards = [{k: o[k] for k in ("pid", "n", "compile_s", "run_s", "task_s", "persistent_cache")} for o in outs]
    t = dict(timings)
    t.setdefault("compile_s", max(o["compile_s"] for o in outs))
    t["shards"] = shards
    return solver.finish(raw, t)
