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
    method: str = "lm",
    weights=None,
    transform=None,
    free=None,
    max_steps: int = 200,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    gtol: float = 1e-10,
    throw: bool = False,
    covariance: bool | str = "auto",
    solver_options: dict | None = None,
) -> FitResult:
    """Fit ``params`` so that ``residual(params, data)`` is small in the least-squares sense.

    Args:
        residual: ``residual(params, data) -> 1-D array``, pure JAX. Define it once (module level):
            it is part of the compile-cache key by identity.
        params0: initial guess pytree (dict, NamedTuple, equinox Module ...) in physical units;
            non-numeric leaves are kept as they are.
        data: any pytree of arrays, passed through to ``residual``.
        method: ``"lm"`` (Levenberg-Marquardt), ``"gauss_newton"``, ``"adam"``, ``"lbfgs"``.
        weights: optional 1-D array, one per residual: r_i -> w_i r_i (0 masks a residual).
        transform: a Transform for every leaf, or a pytree prefix of params0 of
            ``Identity()``/``Positive()``/``Interval(lo, hi)`` (None = Identity).
        free: pytree prefix of params0 of bools (leaf- or element-wise); False holds a value fixed.
        max_steps, rtol, atol, gtol: see :mod:`jturbo.fitting.levenberg_marquardt` (tests) and
            :mod:`jturbo.fitting.first_order`.
        throw: raise :class:`jturbo.errors.FitError` if the fit did not converge (incl. nonfinite /
            singular).
        covariance: compute covariance/rank/conditioning (``"auto"``: for lm and gauss_newton).
            For lm/gauss_newton a rank-deficient Jacobian at the optimum turns the result into
            ``termination="singular"``, ``converged=False``.
        solver_options: static options of the method, e.g. ``{"loop": "fixed", "budget": 40}`` or
            ``{"linear_solver": "qr"}`` (lm), ``{"learning_rate": 1e-3}`` (adam),
            ``{"memory_size": 20}`` (lbfgs).

    Returns:
        :class:`FitResult` (``timings`` has ``compile_s`` (0 on a cache hit) and ``run_s``).
    """
    space = build_param_space(params0, transform, free)
    p0 = space.flatten_np(params0)
    space.check_domain(p0)
    data = as_array_tree(data)
    w = prepare_weights(weights)
    spec = SolverSpec.make(residual, space, method, w is not None, covariance, solver_options)
    tols = Tolerances.make(rtol, atol, gtol, max_steps)
    bounds = tuple(np.asarray(b, np.float64) for b in space.bounds)
    args = (p0, data, w, bounds, tols)
    exe, compile_s, hit = compiled(spec, args)
    raw, run_s = run(exe, args)
    result = FitResult.from_raw(raw, space, method, {"compile_s": compile_s, "run_s": run_s, "cache_hit": hit})
    if throw:
        result.raise_if_failed()
    return result
