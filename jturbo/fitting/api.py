"""``least_squares``: the convenience entry point of the fitting engine (contract: docs/fitting_contract.md).

Solves min_p 0.5 * sum_i (w_i r_i(p, data))^2 with Levenberg-Marquardt (default), Gauss-Newton, Adam
or L-BFGS, and returns a :class:`FitResult` with the covariance s^2 (J^T J)^-1 in physical free-parameter
units. The solve is compiled once per (residual function, method, parameter structure/free mask/
transform kinds, data and weight shapes) and cached (:mod:`jturbo.fitting.kernel`); initial values,
data values, bounds and tolerances are dynamic.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from jturbo.fitting.kernel import SolverSpec, Tolerances, as_array_tree, compiled, run
from jturbo.fitting.options import SolverOptions, resolve_options
from jturbo.fitting.problem import FitInputError, build_param_space
from jturbo.fitting.result import FitResult


def prepare_weights(weights, what="weights"):
    if weights is None:
        return None
    w = np.asarray(weights, np.float64)
    if not np.all(np.isfinite(w)):
        raise FitInputError(f"{what} must be finite (use 0 to mask a residual)")
    return w


def least_squares(
    residual: Callable,
    params0: Any,
    data: Any = None,
    *,
    weights=None,
    transform=None,
    free=None,
    options: SolverOptions | None = None,
    **deprecated,
) -> FitResult:
    """Fit ``params`` so that ``residual(params, data)`` is small in the least-squares sense.

    Args:
        residual: ``residual(params, data) -> 1-D array``, pure JAX. Define it once (module level):
            it is part of the compile-cache key by identity.
        params0: initial guess pytree (dict, NamedTuple, equinox Module ...) in physical units;
            non-numeric leaves are kept as they are.
        data: any pytree of arrays, passed through to ``residual``.
        weights: optional 1-D array, one per residual: r_i -> w_i r_i (0 masks a residual).
        transform: a Transform for every leaf, or a pytree prefix of params0 of
            ``Identity()``/``Positive()``/``Interval(lo, hi)`` (None = Identity).
        free: pytree prefix of params0 of bools (leaf- or element-wise); False holds a value fixed.
        options: :class:`jturbo.fitting.SolverOptions` (method, max_steps, rtol, atol, gtol, throw,
            covariance, method_options; None: all defaults). ``throw``: raise
            :class:`jturbo.errors.FitError` if the fit did not converge (incl. nonfinite / singular).
            ``covariance``: compute covariance/rank/conditioning (``"auto"``: for lm and gauss_newton);
            for lm/gauss_newton a rank-deficient Jacobian at the optimum turns the result into
            ``termination="singular"``, ``converged=False``. ``method_options``: static options of the
            method, e.g. ``{"loop": "fixed", "budget": 40}`` or ``{"linear_solver": "qr"}`` (lm),
            ``{"learning_rate": 1e-3}`` (adam), ``{"memory_size": 20}`` (lbfgs).
        **deprecated: the old keywords ``method``, ``max_steps``, ``rtol``, ``atol``, ``gtol``,
            ``throw``, ``covariance``, ``solver_options`` (this release only; DeprecationWarning).

    Returns:
        :class:`FitResult` (``timings`` has ``compile_s`` (0 on a cache hit) and ``run_s``).
    """
    opts = resolve_options(options, deprecated, "least_squares")
    space = build_param_space(params0, transform, free)
    p0 = space.flatten_np(params0)
    space.check_domain(p0)
    data = as_array_tree(data)
    w = prepare_weights(weights)
    spec = SolverSpec.from_options(residual, space, opts, w is not None)
    tols = Tolerances.of(opts)
    bounds = tuple(np.asarray(b, np.float64) for b in space.bounds)
    args = (p0, data, w, bounds, tols)
    exe, compile_s, hit = compiled(spec, args)
    raw, run_s = run(exe, args)
    result = FitResult.from_raw(raw, space, opts.method, {"compile_s": compile_s, "run_s": run_s, "cache_hit": hit})
    if opts.throw:
        result.raise_if_failed()
    return result
