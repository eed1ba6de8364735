"""Smooth guards that keep the compressor and turbine families bounded and C¹ outside their valid range (spec 02 §2.8).

All functions are pure JAX, elementwise, finite for every finite input (no NaN in values or gradients):

- :func:`soft_cap` ``(x, cap, w)``: identity for ``x <= cap - w``; above, ``cap - w + w tanh((x - cap + w)/w)``,
  which rises with unit slope and saturates at ``cap`` (never reached). Value, first and second derivative
  are continuous at the joint (tanh(0) = 0, tanh'(0) = 1, tanh''(0) = 0), so the guarded model is C².
  Used to keep the flow coefficient left of a pole (Canova/J&K, spec (2.40)) and inside a parabola's
  real range (Mueller).
- :func:`soft_floor` ``(x, floor, w)``: the mirror image, ``-soft_cap(-x, -floor, w)``.
- :func:`smoothstep5` ``(t)``: ``6t⁵ - 15t⁴ + 10t³`` on [0, 1], 0 below, 1 above (C²): the blend and
  taper weight of the MLS, hybrid and trend blends.
- :func:`soft_unit` ``(x, w)``: a smooth map of R onto (0, 1) that is the identity to within
  ``w * exp(-min(x, 1 - x)/w)``: ``w softplus(x/w) - w softplus((x - 1)/w)``. Every efficiency the
  families return passes through it, so efficiency stays in (0, 1) everywhere (spec 02 §2.8 item 5); with
  ``w = 0.005`` the change at an efficiency of 0.05..0.95 is below 1e-4 points.
"""

from __future__ import annotations

import jax.numpy as jnp

#: width of the efficiency guard :func:`soft_unit` [efficiency fraction]
EFFICIENCY_GUARD_WIDTH = 0.005


def smoothstep5(t):
    """6t⁵ - 15t⁴ + 10t³ for t in [0, 1], 0 below, 1 above (C²)."""
    t = jnp.clip(t, 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def soft_cap(x, cap, w):
    """Identity below ``cap - w``, smooth saturation to ``cap`` above (C², see module docstring)."""
    start = cap - w
    t = (x - start) / w
    # both branches are finite for every x (tanh saturates), so gradients through the where are finite
    return jnp.where(x <= start, x, start + w * jnp.tanh(jnp.maximum(t, 0.0)))


def soft_floor(x, floor, w):
    """Identity above ``floor + w``, smooth saturation to ``floor`` below (mirror of :func:`soft_cap`)."""
    return -soft_cap(-x, -floor, w)


def _softplus(u):
    return jnp.logaddexp(u, 0.0)


def soft_unit(x, w=EFFICIENCY_GUARD_WIDTH):
    """Smooth map of the real line onto (0, 1): ``w softplus(x/w) - w softplus((x-1)/w)``."""
    return w * _softplus(x / w) - w * _softplus((x - 1.0) / w)
