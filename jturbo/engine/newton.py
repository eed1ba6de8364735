"""Damped Newton with a backtracking line search and implicit-function derivatives, pure JAX (issue 21).

For a square system ``f(y) = 0`` (n small, here 5):

    J_k = df/dy(y_k) (forward mode, or a given ``jac``),  d_k = -J_k^-1 f(y_k),  d_k scaled to max|d_k| <= ``max_step``
    y_{k+1} = y_k + a_k d_k,  a_k = 2^-j the first with ||f(y_k + a d_k)||^2 <= (1 - 1e-4 a) ||f(y_k)||^2
    (Armijo on the merit 1/2 ||f||^2; j <= ``max_halvings``; if none is accepted the smallest step is taken)

stopping when ``max|f| <= tol`` or after ``max_iter`` iterations (a ``lax.while_loop``; under ``vmap`` every
lane stops when it converged, the loop when the slowest has). The root is wrapped in
:func:`jax.lax.custom_root`: derivatives of the solution w.r.t. everything ``f`` closes over follow from the
implicit function theorem, ``dy/dc = -(df/dy)^-1 df/dc``, never from differentiating the iterations.

Why not optimistix here: with the engine loop inside, ``optimistix.Dogleg`` compiled in ~85 s and
``optimistix.Newton`` in ~35 s on the test machine, this solver in a fraction of that (docs/notes/engine_point.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _newton(f, y0, tol, max_iter, max_step, max_halvings, jac=None):
    def merit(y):
        r = f(y)
        return jnp.sum(jnp.where(jnp.isfinite(r), r * r, jnp.inf)), r

    def cond(state):
        y, r, k = state
        return (k < max_iter) & ~(jnp.max(jnp.abs(r)) <= tol)

    def body(state):
        y, r, k = state
        J = jax.jacfwd(f)(y) if jac is None else jac(y)
        d = -jnp.linalg.solve(J, r)
        d = jnp.where(jnp.all(jnp.isfinite(d)), d, -r)  # singular Jacobian: a plain residual step
        d = d * jnp.minimum(1.0, max_step / jnp.maximum(jnp.max(jnp.abs(d)), 1e-300))
        m0 = jnp.sum(r * r)

        def ls_cond(s):
            a, j, m, _ = s
            return (j == 0) | ((j <= max_halvings) & ~(m <= (1.0 - 1e-4 * a) * m0))

        def ls_body(s):
            a, j, _, _ = s
            a = jnp.where(j == 0, 1.0, 0.5 * a)
            m, rn = merit(y + a * d)
            return a, j + 1, m, rn

        a, _, _, r_new = jax.lax.while_loop(ls_cond, ls_body, (jnp.asarray(1.0), 0, jnp.asarray(jnp.inf), r))
        return y + a * d, r_new, k + 1

    y, r, k = jax.lax.while_loop(cond, body, (y0, f(y0), 0))
    return y


def newton_root(f, y0, *, tol=1e-12, max_iter=50, max_step=1.0, max_halvings=12, jac=None):
    """The root of ``f`` near ``y0`` (module docstring); differentiable by the implicit function theorem.
    ``jac``: a function giving df/dy at y for the iterations (default ``jax.jacfwd(f)``; a cheaper one that
    exploits structure may be passed, it must be the same Jacobian); the derivatives of the root always use
    ``jax.jacfwd`` of ``f``."""

    def solve(g, y):
        return _newton(g, y, tol, max_iter, max_step, max_halvings, jac)

    def tangent_solve(g, b):
        return jnp.linalg.solve(jax.jacfwd(g)(b), b)

    return jax.lax.custom_root(f, y0, solve, tangent_solve)
