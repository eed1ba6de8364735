"""Batch fitting: one jit-compiled, vmapped solve over a leading batch axis; ragged data in buckets.

``fit_batch(residual, params0_batched, data_batched)`` fits the same residual to B problems at once
in one compiled program (:func:`jturbo.fitting.kernel.batch_kernel`): a pure function of arrays with
static shapes, every input and output carrying the batch axis first. :class:`BatchSolver` exposes
that function (``kernel``) and the argument preparation separately, so that a caller can place the
batch axis on several devices (``jax.sharding``) or split it across processes and hand the pieces
back to :meth:`BatchSolver.finish`.

Loop strategy (measured in ``benchmarks/batch_fit.py``, numbers in docs/fitting.md). A vmapped
``lax.while_loop`` keeps all B lanes stepping (finished ones frozen by masks) until the slowest
terminates; a fixed iteration budget with convergence masks (``options=SolverOptions(method_options={"loop": "fixed",
"budget": K})``) runs exactly K steps and at best (K = the slowest lane's count, unknown in advance)
matches the while loop. Both waste the steps of finished lanes: on the benchmark the slowest lane
needs 26 steps, the mean is 10.3. The default for Levenberg-Marquardt batches larger than
``queue_width`` (64) is therefore a *work queue*: W lanes step together and every finished lane is
refilled at once with the next pending problem, which roughly halves the CPU time of the benchmark
with bit-identical results. ``method_options={"queue_width": 0}`` selects the plain vmapped while loop.

Ragged datasets. Every distinct shape is a new compilation, so datasets with different numbers of
points are padded to a few fixed bucket sizes (:mod:`jturbo.padding`: :func:`bucket_size`,
:func:`pad_to_bucket`) by
repeating their last point (so the residual stays finite) and masked with zero weights; the number of
residuals used for statistics (``n_residuals``, ``dof``) counts the nonzero weights only.
:func:`fit_ragged` does all of this and returns one :class:`FitResult` per dataset, in order.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import jax
import numpy as np

from jturbo.fitting.api import prepare_weights
from jturbo.fitting.kernel import SolverSpec, Tolerances, as_array_tree, batch_kernel, compiled, run
from jturbo.fitting.options import SolverOptions, resolve_options
from jturbo.padding import DEFAULT_BUCKETS, bucket_size, leading_size
from jturbo.padding import pad_tree as pad_to_bucket
from jturbo.fitting.problem import FitInputError, _is_numeric_leaf, as_float_tree, build_param_space
from jturbo.fitting.result import FitResult

class BatchSolver:
    """A compiled batched solve for one residual function and parameter structure.

    Args:
        residual: ``residual(params, data) -> 1-D array`` (per problem).
        params_template: one problem's params pytree (shapes/structure; values unused).
        data_in_axes: ``vmap`` axes of the data (0: batched; None: shared by every lane).
        has_weights / weights_in_axes: whether weights are given and batched (0) or shared (None).
        transform, free, options: as in ``least_squares`` (``options``: :class:`SolverOptions`; its
            method, covariance and method_options define the compiled solve, its tolerances and
            max_steps are the defaults of :meth:`prepare`). The old keywords ``method``,
            ``covariance``, ``solver_options`` are deprecated (this release only).
    """

    def __init__(
        self,
        residual: Callable,
        params_template: Any,
        *,
        transform=None,
        free=None,
        options: SolverOptions | None = None,
        has_weights: bool = False,
        data_in_axes: Any = 0,
        weights_in_axes: Any = 0,
        **deprecated,
    ):
        self.options = resolve_options(options, deprecated, "BatchSolver")
        self.space = build_param_space(params_template, transform, free)
        self.spec = SolverSpec.from_options(residual, self.space, self.options, has_weights)
        self.data_in_axes = data_in_axes
        self.weights_in_axes = weights_in_axes if has_weights else None
        self.in_axes = (0, data_in_axes, self.weights_in_axes, None, None)

    def kernel(self, p0, data, weights, bounds, tols):
        """The pure batched solve: dict of arrays with a leading batch axis (see ``RAW_FIELDS``);
        :func:`jturbo.fitting.kernel.batch_kernel` (work queue for LM, else vmapped solves)."""
        return batch_kernel(self.spec, self.in_axes, p0, data, weights, bounds, tols)

    def flatten_params(self, params0_batched):
        """(B, n_total) float64 array of initial vectors."""
        num = [x for x in jax.tree_util.tree_leaves(params0_batched) if _is_numeric_leaf(x)]
        if not num:
            raise FitInputError("params0_batched has no numeric leaves")
        B = leading_size(num, "params0_batched")
        flat = [np.reshape(np.asarray(x, np.float64), (B, -1)) for x in num]
        p0 = np.concatenate(flat, axis=1)
        if p0.shape[1] != self.space.n_total:
            raise FitInputError(
                f"params0_batched: {p0.shape[1]} numbers per problem, the template has {self.space.n_total}"
            )
        return p0

    def prepare(self, params0_batched, data, weights=None, options: SolverOptions | None = None):
        """The argument tuple of :meth:`kernel` (validated); the tolerances and max_steps of ``options``
        (None: those the solver was built with; its static fields are not used here)."""
        opts = self.options if options is None else options.with_defaults(**{
            k: getattr(self.options, k) for k in ("max_steps", "rtol", "atol", "gtol")})
        p0 = self.flatten_params(params0_batched)
        self.space.check_domain(np.asarray(p0), "params0_batched")
        B = p0.shape[0]
        data = as_array_tree(data)
        if self.data_in_axes == 0:
            nd = leading_size(data, "data_batched")
            if nd != B:
                raise FitInputError(f"data_batched has batch size {nd}, params0_batched {B}")
        w = prepare_weights(weights)
        if (w is not None) != self.spec.has_weights:
            raise FitInputError("weights given/not given inconsistently with the BatchSolver (has_weights)")
        if w is not None and self.weights_in_axes == 0 and w.shape[0] != B:
            raise FitInputError(f"weights have batch size {w.shape[0]}, params0_batched {B}")
        bounds = tuple(np.asarray(b, np.float64) for b in self.space.bounds)
        return (p0, data, w, bounds, Tolerances.of(opts))

    def compiled(self, args):
        """(executable, compile_s, cache_hit) for these argument shapes (cached)."""
        return compiled(self.spec, args, in_axes=self.in_axes)

    def finish(self, raw: dict, timings: dict, extra: dict | None = None) -> FitResult:
        """Batched :class:`FitResult` from the kernel's (numpy) output."""
        return FitResult.from_raw(raw, self.space, self.spec.method, timings, extra)

    def __call__(self, params0_batched, data, weights=None, options: SolverOptions | None = None) -> FitResult:
        args = self.prepare(params0_batched, data, weights, options)
        exe, compile_s, hit = self.compiled(args)
        raw, run_s = run(exe, args)
        B = args[0].shape[0]
        return self.finish(raw, {"compile_s": compile_s, "run_s": run_s, "cache_hit": hit, "fits_per_s": B / run_s})


def fit_batch(
    residual: Callable,
    params0_batched: Any,
    data_batched: Any,
    *,
    weights=None,
    data_in_axes: Any = 0,
    transform=None,
    free=None,
    options: SolverOptions | None = None,
    **deprecated,
) -> FitResult:
    """Fit B problems in one jit-compiled vmapped solve; returns a batched FitResult (``result[i]``).

    ``params0_batched``: params pytree whose numeric leaves have a leading axis B. ``data_batched``:
    data pytree with leading axis B (or shared: ``data_in_axes=None``). ``weights``: (B, m) or, shared,
    (m,). Other arguments as in :func:`jturbo.fitting.least_squares` (``options``: :class:`SolverOptions`;
    the old solver keywords are deprecated, this release only).
    """
    opts = resolve_options(options, deprecated, "fit_batch")
    num = [x for x in jax.tree_util.tree_leaves(params0_batched) if _is_numeric_leaf(x)]
    if not num or any(np.ndim(x) == 0 for x in num):
        raise FitInputError("params0_batched: every numeric leaf needs a leading batch axis")
    template = jax.tree_util.tree_map(
        lambda x: np.asarray(x, np.float64)[0] if _is_numeric_leaf(x) else x, params0_batched)
    w_axes = None if weights is None or np.ndim(weights) == 1 else 0
    solver = BatchSolver(
        residual, template, transform=transform, free=free, options=opts, has_weights=weights is not None,
        data_in_axes=data_in_axes, weights_in_axes=w_axes,
    )
    result = solver(params0_batched, data_batched, weights)
    if opts.throw:
        result.raise_if_failed()
    return result


# ----------------------------------------------------------------------------- ragged data


def fit_ragged(
    residual: Callable,
    params0: Any,
    datasets: Sequence[Any],
    *,
    buckets: Sequence[int] = DEFAULT_BUCKETS,
    residuals_per_point: int = 1,
    layout: str = "stacked",
    **fit_kwargs,
) -> list[FitResult]:
    """Fit one params pytree per dataset (ragged point counts), one batched solve per bucket size.

    ``params0``: a single initial guess (used for every dataset) or a list of them. Each dataset is a
    pytree whose leaves have a leading *points* axis. The residual must return
    ``residuals_per_point`` values per point, arranged ``"stacked"`` ([all points' first residuals,
    then all second residuals ...]) or ``"interleaved"`` (point by point).
    """
    if layout not in ("stacked", "interleaved"):
        raise FitInputError(f"layout must be 'stacked' or 'interleaved', got {layout!r}")
    if "weights" in fit_kwargs:
        raise FitInputError("fit_ragged builds the masks itself; put per-point weights into the residual")
    n_sets = len(datasets)
    p0_list = list(params0) if isinstance(params0, (list, tuple)) and len(params0) == n_sets and n_sets > 1 else [params0] * n_sets
    sizes = [leading_size(d, f"datasets[{i}]") for i, d in enumerate(datasets)]
    groups: dict[int, list[int]] = {}
    for i, n in enumerate(sizes):
        groups.setdefault(bucket_size(n, buckets), []).append(i)
    out: list[FitResult | None] = [None] * n_sets
    for size, idx in groups.items():
        padded, masks = zip(*(pad_to_bucket(datasets[i], size) for i in idx))
        data_b = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *padded)
        masks = np.stack(masks)
        w = np.tile(masks, (1, residuals_per_point)) if layout == "stacked" else np.repeat(masks, residuals_per_point, axis=1)
        p0_b = jax.tree_util.tree_map(
            lambda *xs: np.stack([np.asarray(x, float) for x in xs]) if _is_numeric_leaf(xs[0]) else xs[0],
            *[as_float_tree(p0_list[i]) for i in idx],
        )
        res = fit_batch(residual, p0_b, data_b, weights=w, **fit_kwargs)
        for j, i in enumerate(idx):
            r = res[j]
            r.timings["bucket"] = size
            out[i] = r
    return out  # type: ignore[return-value]
