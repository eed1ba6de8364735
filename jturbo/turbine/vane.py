"""How a turbine family's coefficients depend on the VGT vane (rack) position xi (spec 03 §3.1, (2.47)).

A coefficient c(xi) is ``w(xi) @ C``: a basis row ``w`` (B,) times a coefficient table ``C`` (B, ...).

- ``"interp"`` (the source, thesis (2.47) and Figure 2.24): one row of ``C`` per measured vane position
  (B = V); ``w`` are the hat functions of piecewise-linear interpolation, so at a measured position the
  coefficients are exactly that position's and between two positions they are interpolated linearly.
  Outside the measured range the nearest position's coefficients are used (constant extrapolation,
  as ``jnp.interp``). C0 in xi (kinks at the measured positions).
- ``"poly"`` (the smooth alternative): c(xi) = sum_j C_j t^j, a polynomial of degree
  ``min(degree, V - 1)`` in the normalised position t = (xi - centre) / half-range in [-1, 1], fitted
  jointly over all vane positions. C-infinity in xi.

For a fixed-geometry map (V = 1) both give B = 1 and w = [1].
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

MODES = ("interp", "poly")


def basis_size(mode: str, n_vanes: int, degree: int) -> int:
    """Number of coefficient rows B for ``n_vanes`` measured positions."""
    check_mode(mode)
    if mode == "interp":
        return int(n_vanes)
    return int(min(degree, n_vanes - 1)) + 1


def check_mode(mode: str) -> str:
    if mode not in MODES:
        raise ValueError(f"unknown vane model '{mode}' (expected one of: {', '.join(MODES)})")
    return mode


def normalised_position(vanes, vane):
    """t = (xi - centre) / half-range of the measured positions (0 for a single position)."""
    vanes = jnp.asarray(vanes)
    lo, hi = jnp.min(vanes), jnp.max(vanes)
    half = 0.5 * (hi - lo)
    return jnp.where(half > 0, (vane - 0.5 * (lo + hi)) / jnp.where(half > 0, half, 1.0), 0.0)


def basis(mode: str, degree: int, vanes, vane):
    """Basis row w(xi) (B,) for one vane position ``vane`` (scalar, pure JAX)."""
    vanes = jnp.asarray(vanes, float)
    n = vanes.shape[0]
    if mode == "interp":
        if n == 1:
            return jnp.ones(1)
        eye = jnp.eye(n)
        return jax.vmap(lambda fp: jnp.interp(vane, vanes, fp))(eye)
    b = basis_size(mode, n, degree)
    t = normalised_position(vanes, vane)
    return t ** jnp.arange(b)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _rows(mode, degree, vanes, vane_points):
    return jax.vmap(lambda v: basis(mode, degree, vanes, v))(vane_points)


def basis_rows(mode: str, degree: int, vanes, vane_points) -> np.ndarray:
    """Basis rows (n, B) for many points (numpy; used to set up linear fits)."""
    return np.asarray(_rows(mode, int(degree), jnp.asarray(vanes, float), jnp.asarray(vane_points, float)))
