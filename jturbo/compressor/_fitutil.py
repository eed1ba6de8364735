"""Small fitting helpers shared by the ZSLM and ellipse families (padding, prior rows, degrees of freedom).

- Padding: point arrays are padded to a bucket size (repeating the last point, masked by zero weights),
  so that maps of similar size share one compiled solver per residual: up to 64 points (small
  turbocharger maps and every fold of them), up to 256, then x4 steps. The 64 bucket is worth its extra
  compilation: a padded point costs a full residual row, and the orthogonal-distance residual of the
  ellipse family runs a foot-point search per row (its 11 lab fits on the 51-point GT35V map: 0.9 s
  with the 64 bucket, 5-6 s padded to 256).
- Prior rows: a residual may end with ``flat(params) - centre``; their weights (dynamic data) hold a
  parameter (``HOLD_WEIGHT``) or add a weak ridge (``WEAK_PRIOR_WEIGHT``) that keeps J^T J regular.
- Degrees of freedom: the engine counts every nonzero-weight residual. Prior rows are not data, and an
  orthogonal-distance residual has two rows per point but one eliminated foot point per point; so
  :func:`with_data_dof` rescales s^2, the covariance and the standard errors to ``dof = n_data - p``,
  with the number of data ``n_data`` the caller states (n for a one-row-per-point residual, n for
  orthogonal distance: 2n rows minus n foot points) and ``p`` the free parameters not held by a prior.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jturbo.padding import bucket_size, pad_to, point_mask  # noqa: F401 (point_mask: re-exported)

POINT_BUCKETS = (64, 256, 1024, 4096, 16384, 65536)
HOLD_WEIGHT = 1e3
WEAK_PRIOR_WEIGHT = 1e-5


def pad_points(a, size: int) -> np.ndarray:
    """``a`` padded to ``size`` by repeating its last value (the padding is masked by zero weights)."""
    return pad_to(np.asarray(a, float), size)


def bucket(n: int, buckets=POINT_BUCKETS) -> int:
    """Smallest bucket size >= n (:func:`jturbo.padding.bucket_size`)."""
    return bucket_size(n, buckets)


def with_data_dof(res, n_data: int, n_held: int = 0):
    """``res`` with s^2, covariance and standard errors for ``dof = n_data - (n_params - n_held)``."""
    dof_true = int(n_data) - (int(res.n_params) - int(n_held))
    dof_engine = int(res.dof)
    if dof_true <= 0 or dof_engine <= 0:
        nan_std = _scale_tree(res.param_std, np.nan)
        return dataclasses.replace(res, covariance=None, param_std=nan_std, sigma2=float("nan"), dof=dof_true)
    f = dof_engine / dof_true
    cov = None if res.covariance is None else np.asarray(res.covariance) * f
    return dataclasses.replace(res, covariance=cov, param_std=_scale_tree(res.param_std, np.sqrt(f)),
                               sigma2=float(res.sigma2) * f, dof=dof_true)


def _scale_tree(tree, factor):
    import jax

    return jax.tree_util.tree_map(lambda a: np.asarray(a, float) * factor, tree)


def prior_rows(params: dict, weights: dict):
    """(centre, weight) flat arrays in ``ravel_pytree`` order of ``params`` and of the matching weights."""
    return ravel_np(params), ravel_np(weights)


def ravel_np(tree) -> np.ndarray:
    """The flat float vector of ``jax.flatten_util.ravel_pytree(tree)`` (same order), computed in numpy."""
    import jax

    leaves = jax.tree_util.tree_leaves(tree)
    return np.concatenate([np.ravel(np.asarray(a, float)) for a in leaves]) if leaves else np.zeros(0)
