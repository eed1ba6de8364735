"""Scale-out layer (a): a batch of fits spread over the local devices with ``jax.sharding``.

The in-house batched solve (:func:`jturbo.fitting.kernel.batch_kernel`, what ``fit_batch`` runs:
LM as a work queue of ``queue_width`` lanes for large batches, else vmapped solves; a pure function
of static-shape arrays) is compiled for a one-axis :class:`jax.sharding.Mesh` of the devices, with the
leading batch axis of every batched argument (initial vectors, batched data, batched weights) split
over the mesh axis (``NamedSharding(mesh, PartitionSpec("batch"))``) and the shared arguments
(bounds, tolerances, ``data_in_axes=None`` data) replicated. Two partitioners:

* ``partitioner="shard_map"`` (default): ``jax.shard_map`` of the batch kernel; every device runs
  the kernel on its own block of lanes (its own work queue, its own loop), no communication;
* ``partitioner="jit"``: ``jax.jit`` with those ``in_shardings``/``out_shardings``, left to the SPMD
  partitioner; the loop predicate becomes an all-reduce and the work queue's gathers over the
  sharded batch axis become collectives (about 2x slower than shard_map for 3072 fits here).

The batch is padded to a multiple of the device count with dummy problems (copies of the last
problem, dropped from the result; see :mod:`jturbo.fitting.shards`). Lanes do not interact, so the
result is the one of :func:`jturbo.fitting.fit_batch` on one device (tested to 1e-12, bitwise in
practice on CPU).

Several host CPU devices (``XLA_FLAGS=--xla_force_host_platform_device_count=N`` or
``jax.config.update("jax_num_cpu_devices", N)``, set before JAX initialises its backend) need care:
in this JAX generation (0.10.x) executions that contain *custom calls* (LAPACK: SVD, Cholesky, QR,
eigh ...) running concurrently on two CPU devices of one process intermittently deadlock (both device
threads wait forever in ``CpuPjRtRawLoadedExecutable::Execute``; reproduced here with a bare
``shard_map`` of ``jnp.linalg.cholesky``, and with two single-device calls on two devices). On a
multi-device CPU mesh this module therefore

* runs the solve sharded *without* the covariance stage (in batches the LM kernel's Cholesky is
  unrolled into plain arithmetic for up to ``UNROLL_MAX_N`` (currently 12) free parameters, so the
  solve has no custom calls), then computes the covariance, rank, conditioning and singular check
  of every lane in a second, one-device vmapped program (:func:`covariance_kernel`, the same
  formulas as the kernel's own covariance stage);
* refuses (:class:`ShardingUnsafeError`, before anything runs) a sharded solve whose compiled program
  still contains a custom call (more than ``UNROLL_MAX_N`` free parameters, ``linear_solver="qr"``, a residual that
  calls linear algebra or host callbacks); use ``backend="processes"`` for those.

On GPU/TPU meshes the whole kernel, covariance included, runs sharded in one program. Do not use
this layer for optimistix/diffrax solves: they are known not to shard reliably in this JAX generation.
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections import OrderedDict
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jturbo.errors import JturboError
from jturbo.fitting import termination as T
from jturbo.fitting.batch import BatchSolver
from jturbo.fitting.covariance import covariance_from_jacobian
from jturbo.fitting.kernel import LEAST_SQUARES_METHODS, SolverSpec, _shape_key, batch_kernel
from jturbo.fitting.levenberg_marquardt import UNROLL_MAX_N, is_converged
from jturbo.fitting.problem import FitInputError, ProblemArgs, make_flat_residual, value_and_jacobian
from jturbo.fitting.result import FitResult
from jturbo.fitting.shards import _map_batched, make_solver, pad_args, split_kwargs, take_raw


class ShardingUnsafeError(JturboError, RuntimeError):
    """The sharded solve would run custom calls concurrently on several host CPU devices (deadlocks)."""

AXIS = "batch"
PARTITIONERS = ("shard_map", "jit")
_BATCHED = object()
_CACHE: "OrderedDict[Any, Any]" = OrderedDict()
CACHE_SIZE = 32
_STATS = {"hits": 0, "compiles": 0}


def local_mesh(devices: int | Sequence[Any] | None = None, axis_name: str = AXIS) -> Mesh:
    """One-axis mesh over ``devices`` (None: all local devices; an int n: the first n)."""
    all_devs = jax.local_devices()
    if devices is None:
        devs = all_devs
    elif isinstance(devices, (int, np.integer)):
        if not 1 <= int(devices) <= len(all_devs):
            raise FitInputError(
                f"asked for {int(devices)} devices, this process has {len(all_devs)} "
                f"({all_devs[0].platform}); on CPU set XLA_FLAGS=--xla_force_host_platform_device_count=N "
                "before JAX starts"
            )
        devs = all_devs[: int(devices)]
    else:
        devs = list(devices)
        if not devs:
            raise FitInputError("devices: empty device list")
    return Mesh(np.asarray(devs), (axis_name,))


def _specs(tree, in_axes, axis_name):
    marked = _map_batched(lambda x: _BATCHED, tree, in_axes)
    return jax.tree_util.tree_map(lambda x: PartitionSpec(axis_name) if x is _BATCHED else PartitionSpec(), marked)


#: raw fields that the covariance stage (:func:`covariance_kernel`) provides
COVARIANCE_FIELDS = (
    "cost", "residuals", "covariance", "std", "singular_values", "weakest_direction", "rank",
    "condition_number", "sigma2", "dof", "termination_code", "converged",
)


def covariance_kernel(spec: SolverSpec, p, data, weights, bounds, code) -> dict:
    """The covariance stage of the batch kernel (``kernel._finish`` with covariance) for one solved lane.

    ``p``: the solved full physical vector (fixed elements included), ``code``: the solver's
    termination code. Evaluates the weighted residual and its Jacobian in physical free-parameter
    space at p, then s^2 (J^T J)^-1 with rank/conditioning (:func:`covariance_from_jacobian`) and,
    for lm/gauss_newton, turns a converged but rank-deficient fit into ``singular`` -- as
    the kernel does with ``covariance=True``.
    """
    space = spec.space
    _, fun_phys = make_flat_residual(space, spec.residual, spec.has_weights)
    args = ProblemArgs(p, data, weights, bounds)
    r, J = value_and_jacobian(fun_phys, p[np.asarray(space.free_idx, int)], args)
    n_eff = jnp.sum(weights != 0) if spec.has_weights else jnp.asarray(r.shape[0])
    cost = 0.5 * jnp.dot(r, r)
    info = covariance_from_jacobian(J, cost, n_eff)
    if spec.method in LEAST_SQUARES_METHODS:
        code = jnp.where(is_converged(code) & (info.rank < space.n_free), T.SINGULAR, code)
    return {
        "cost": cost, "residuals": r, "covariance": info.covariance, "std": info.std,
        "singular_values": info.singular_values, "weakest_direction": info.weakest_direction, "rank": info.rank,
        "condition_number": info.condition_number, "sigma2": info.sigma2,
        "dof": jnp.asarray(info.dof).astype(jnp.int32), "termination_code": code.astype(jnp.int32),
        "converged": is_converged(code),
    }


def _custom_calls(exe) -> list[str]:
    try:
        text = exe.as_text()
    except Exception:  # noqa: BLE001  (no HLO text available: assume the worst)
        return ["<unknown: the compiled program could not be inspected>"]
    return sorted(set(re.findall(r'custom_call_target="([^"]+)"', text)))


def _remember(key, value):
    _CACHE[key] = value
    _STATS["compiles"] += 1
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)


class ShardedBatchSolver:
    """A :class:`BatchSolver` whose batch axis is split over the devices of a one-axis mesh."""

    def __init__(self, solver: BatchSolver, mesh: Mesh, partitioner: str = "shard_map"):
        if len(mesh.axis_names) != 1:
            raise FitInputError(f"the mesh must have one axis (the batch axis), got {mesh.axis_names}")
        if partitioner not in PARTITIONERS:
            raise FitInputError(f"partitioner must be one of {PARTITIONERS}, got {partitioner!r}")
        self.partitioner = partitioner
        self.solver = solver
        self.mesh = mesh
        self.axis = mesh.axis_names[0]
        self.n_devices = int(mesh.devices.size)
        self.platform = mesh.devices.flat[0].platform
        #: several host CPU devices: solve sharded without custom calls, covariance on one device
        self.cpu_multi = self.platform == "cpu" and self.n_devices > 1
        self.split_covariance = self.cpu_multi and solver.spec.covariance
        self.solve_spec = dataclasses.replace(solver.spec, covariance=False) if self.split_covariance else solver.spec

    def in_specs(self, args) -> tuple:
        return tuple(_specs(a, ax, self.axis) for a, ax in zip(args, self.solver.in_axes))

    def shardings(self, args) -> tuple:
        """NamedShardings of the arguments (batched axis split, the rest replicated)."""
        return jax.tree_util.tree_map(
            lambda s: NamedSharding(self.mesh, s), self.in_specs(args), is_leaf=lambda x: isinstance(x, PartitionSpec)
        )

    def place(self, args) -> tuple:
        """Put the arguments on the mesh."""
        return jax.device_put(args, self.shardings(args))

    def compiled(self, args):
        """(executable, compile_s, cache_hit) of the sharded solve for these (padded, placed) arguments.

        Raises :class:`ShardingUnsafeError` on a multi-device CPU mesh if the program has custom calls.
        """
        key = ("solve", self.partitioner, self.solve_spec.key, self.solver.in_axes, _shape_key(args), self.axis,
               tuple(d.id for d in self.mesh.devices.flat))
        hit = _CACHE.get(key)
        if hit is None:
            spec, in_axes = self.solve_spec, self.solver.in_axes
            def batched(*a):
                return batch_kernel(spec, in_axes, *a)

            out_sharding = NamedSharding(self.mesh, PartitionSpec(self.axis))
            if self.partitioner == "shard_map":
                fn = jax.jit(jax.shard_map(batched, mesh=self.mesh, in_specs=self.in_specs(args),
                                           out_specs=PartitionSpec(self.axis), check_vma=False))
            else:
                fn = jax.jit(batched, in_shardings=self.shardings(args), out_shardings=out_sharding)
            t0 = time.perf_counter()
            exe = fn.lower(*args).compile()
            dt = time.perf_counter() - t0
            calls = _custom_calls(exe) if self.cpu_multi else []
            _remember(key, (exe, calls))
            cached = False
        else:
            _CACHE.move_to_end(key)
            _STATS["hits"] += 1
            (exe, calls), dt, cached = hit, 0.0, True
        if calls:
            raise ShardingUnsafeError(
                f"the sharded solve contains custom calls {calls}; running them concurrently on "
                f"{self.n_devices} host CPU devices deadlocks in JAX {jax.__version__} (docs/scaling.md). "
                "Use backend='processes' (or 'dask'), or keep the solve free of linear-algebra calls "
                f"(at most {UNROLL_MAX_N} free parameters with the default linear solver, no jnp.linalg in "
                "the residual)."
            )
        return exe, dt, cached

    def covariance_compiled(self, args):
        """(executable, compile_s, cache_hit) of the one-device covariance stage (unpadded args)."""
        p, data, w, bounds, code = args
        in_axes = (0, self.solver.data_in_axes, self.solver.weights_in_axes, None, 0)
        key = ("covariance", self.solver.spec.key, in_axes, _shape_key(args))
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            _STATS["hits"] += 1
            return hit, 0.0, True
        spec = self.solver.spec
        fn = jax.vmap(lambda *a: covariance_kernel(spec, *a), in_axes=in_axes)
        t0 = time.perf_counter()
        exe = jax.jit(fn).lower(*args).compile()
        dt = time.perf_counter() - t0
        _remember(key, exe)
        return exe, dt, False

    def __call__(self, params0_batched, data, weights=None, options=None) -> FitResult:
        args = self.solver.prepare(params0_batched, data, weights, options)
        B = int(args[0].shape[0])
        size = -(-B // self.n_devices) * self.n_devices
        t0 = time.perf_counter()
        placed = self.place(pad_args(args, self.solver.in_axes, size))
        exe, compile_s, hit = self.compiled(placed)
        t1 = time.perf_counter()
        out = jax.block_until_ready(exe(*placed))
        used = len(out["cost"].sharding.device_set)
        raw = take_raw(jax.tree_util.tree_map(np.asarray, out), B)
        run_s = time.perf_counter() - t1
        timings = {"solve_compile_s": compile_s, "solve_run_s": run_s}
        if self.split_covariance:
            cov_args = (jnp.asarray(raw["p"]), args[1], args[2], args[3], jnp.asarray(raw["termination_code"]))
            cexe, c_compile, c_hit = self.covariance_compiled(cov_args)
            t3 = time.perf_counter()
            cov = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(cexe(*cov_args)))
            c_run = time.perf_counter() - t3
            raw.update({k: cov[k] for k in COVARIANCE_FIELDS})
            compile_s, run_s, hit = compile_s + c_compile, run_s + c_run, hit and c_hit
            timings.update(covariance_compile_s=c_compile, covariance_run_s=c_run)
        t2 = time.perf_counter()
        timings.update({
            "compile_s": compile_s, "run_s": run_s, "cache_hit": hit, "fits_per_s": B / run_s, "backend": "sharded",
            "n_devices": self.n_devices, "devices_used": used, "padded_batch": size, "partitioner": self.partitioner,
            "covariance_stage": ("one device" if self.split_covariance
                                 else "sharded" if self.solver.spec.covariance else "off"),
            "wall_s": t2 - t0,
        })
        return self.solver.finish(raw, timings)


def fit_batch_sharded(
    residual: Callable,
    params0_batched: Any,
    data_batched: Any,
    *,
    devices: int | Sequence[Any] | None = None,
    partitioner: str = "shard_map",
    weights=None,
    data_in_axes: Any = 0,
    **lsq_kwargs,
) -> FitResult:
    """:func:`jturbo.fitting.fit_batch` with the batch split over local devices (same result).

    ``devices``: None (all local devices), an int n (the first n) or a list of devices.
    ``partitioner``: ``"shard_map"`` (default) or ``"jit"`` (sharded ``jax.jit``; module docstring).
    ``lsq_kwargs``: as for ``fit_batch`` (transform, free, options). ``timings`` gain ``n_devices`` and ``padded_batch``.
    """
    solver_kw, opts = split_kwargs(lsq_kwargs, "fit_batch_sharded")
    solver = make_solver(residual, params0_batched, weights=weights, data_in_axes=data_in_axes, **solver_kw)
    sharded = ShardedBatchSolver(solver, local_mesh(devices), partitioner)
    result = sharded(params0_batched, data_batched, weights)
    if opts.throw:
        result.raise_if_failed()
    return result


def cache_info() -> dict:
    """Compiled sharded-solver cache statistics."""
    return {"entries": len(_CACHE), **_STATS}
