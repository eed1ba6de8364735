"""Parameter covariance at the optimum and the delta method.

Gauss-Newton approximation (the issue's deliverable 6): with J the Jacobian of the weighted residual
with respect to the *physical* free parameters (the chain rule through the transforms is avoided by
differentiating the physical-space residual directly, which stays well defined even when a
transformed parameter sits close to its bound),

    C = s^2 (J^T J)^-1,        s^2 = 2 F / dof = |w r|^2 / (n_eff - n_free),

computed from the thin SVD J = U S V^T as C = s^2 V S^-2 V^T. The numerical rank counts singular values
above max(m, n) * eps * s_max (numpy's ``matrix_rank`` rule); a rank below n_free means some direction
of parameter space does not change the residual at all (a parameter that does not enter the model,
or two that only enter as a combination), and the covariance is then not defined (NaN here, ``None``
in :class:`FitResult`). The condition number is s_max / s_min.

Delta method: the standard deviation of any differentiable q(p) is sqrt(diag(G C G^T)) with
G = dq/dp_free (forward-mode Jacobian at the optimum).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.errors import FitError


class CovarianceInfo(NamedTuple):
    covariance: Any
    std: Any
    singular_values: Any
    rank: Any
    condition_number: Any
    sigma2: Any
    dof: Any
    weakest_direction: Any  # right singular vector of the smallest singular value (unit, physical space)


def covariance_from_jacobian(J, cost, n_eff) -> CovarianceInfo:
    """s^2 (J^T J)^-1 with SVD rank and conditioning checks (pure JAX, vmappable).

    Args:
        J: m x n Jacobian of the weighted residual in physical free-parameter space.
        cost: 0.5 |w r|^2 at the optimum.
        n_eff: number of residuals with nonzero weight (padding excluded).
    """
    m, n = J.shape
    finite = jnp.all(jnp.isfinite(J))
    Jc = jnp.where(finite, J, 0.0)
    _, S, Vt = jnp.linalg.svd(Jc, full_matrices=False)
    k = S.shape[0]
    if k < n:
        S = jnp.concatenate([S, jnp.zeros(n - k, S.dtype)])
        Vt = jnp.concatenate([Vt, jnp.zeros((n - k, n), Vt.dtype)], axis=0)
    smax = jnp.max(S)
    tol = smax * max(m, n) * jnp.finfo(J.dtype).eps
    rank = jnp.sum(S > tol).astype(jnp.int32)
    full_rank = (rank == n) & finite & (smax > 0)
    dof = n_eff - n
    sigma2 = jnp.where(dof > 0, 2.0 * cost / jnp.maximum(dof, 1), jnp.nan)
    inv = jnp.where(S > tol, 1.0 / jnp.where(S > tol, S, 1.0) ** 2, 0.0)
    C = sigma2 * (Vt.T * inv) @ Vt
    C = jnp.where(full_rank, C, jnp.nan)
    smin = jnp.min(S)
    cond = jnp.where(smin > 0, smax / jnp.where(smin > 0, smin, 1.0), jnp.inf)
    cond = jnp.where(finite, cond, jnp.nan)
    std = jnp.sqrt(jnp.diagonal(C))
    return CovarianceInfo(C, std, S, jnp.where(finite, rank, 0), cond, sigma2, dof, Vt[-1])


def propagate(G, C):
    """Standard deviation sqrt(diag(G C G^T)) for G of shape out_shape + (n,)."""
    var = jnp.einsum("...i,ij,...j->...", G, C, G)
    return jnp.sqrt(jnp.maximum(var, 0.0))


def delta_method(fn: Callable, result) -> np.ndarray:
    """Standard deviation of ``fn(params)`` at the optimum of ``result`` (a single FitResult).

    ``fn(params) -> array`` must be a differentiable JAX function of the params pytree (physical
    units); it is jit-compiled once per (fn, parameter structure). Returns a numpy array shaped like
    ``fn``'s output. Raises :class:`FitError` when the fit
    has no covariance (rank-deficient, non-finite, or zero degrees of freedom).
    """
    if result.batch_shape:
        raise FitError("delta_method needs a single FitResult: index a batched one first (result[i])")
    if result.covariance is None:
        raise FitError(f"no covariance available for this fit ({result.termination}): {result.message}")
    space = result._space
    key = (cache_key_of(fn), space.key)
    std_fn = _DELTA_CACHE.get(key)
    if std_fn is None:
        free = np.asarray(space.free_idx, int)

        def std_of(p_full, C):
            def q(x_free):
                return jnp.asarray(fn(space.unflatten(p_full.at[free].set(x_free))), jnp.float64)

            return propagate(jax.jacfwd(q)(p_full[free]), C)

        std_fn = jax.jit(std_of)
        _DELTA_CACHE[key] = std_fn
        if len(_DELTA_CACHE) > 64:
            _DELTA_CACHE.pop(next(iter(_DELTA_CACHE)))
    return np.asarray(std_fn(np.asarray(result._p_flat, np.float64), np.asarray(result.covariance, np.float64)))


#: jitted delta-method functions per (fn, parameter structure); define fn once to reuse them
_DELTA_CACHE: dict = {}


def cache_key_of(obj):
    """``obj`` itself when it is hashable, else ``("id", id(obj))``: a key of the compile caches (a function
    is keyed by identity: define it once, at module level)."""
    try:
        hash(obj)
        return obj
    except TypeError:
        return ("id", id(obj))
