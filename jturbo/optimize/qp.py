"""Dense convex quadratic programs by a primal-dual interior-point method (Mehrotra predictor-corrector).

Solves the SQP subproblem of :mod:`jturbo.optimize.sqp`

    min_d  1/2 d^T B d + c^T d     s.t.   A d <= b   (m_i rows),   E d = e   (m_e rows)

with B symmetric positive definite (a damped BFGS matrix). With slacks s >= 0 (A d + s = b) and
multipliers z >= 0 (inequalities), y (equalities) the KKT conditions are

    r_d = B d + c + A^T z + E^T y = 0,   r_e = E d - e = 0,   r_p = A d + s - b = 0,   S z = mu 1 -> 0.

Each iteration eliminates ds = -r_p - A dd and dz = (-r_c + Z r_p + Z A dd) / s and solves the
(n + m_e) system

    [ B + A^T diag(z/s) A   E^T ] [dd]   [ -r_d - A^T ((-r_c + z r_p)/s) ]
    [ E                     0   ] [dy] = [ -r_e                          ]

twice (affine predictor with r_c = s z; corrector with r_c = s z + ds_aff dz_aff - sigma mu,
sigma = (mu_aff/mu)^3), then steps 0.995 of the way to the boundary of s, z >= 0. Start: d = 0, y = 0,
z = 1, s = max(b, 1) (infeasible starts are fine). Stop when max(|r_d|, |r_e|, |r_p|, mu) <= tol
(absolute: the SQP works in scaled units of order one) or after ``max_iter`` iterations (``ok`` False),
or when an iterate is not finite (the condensed matrix grows like z/s at active rows and its solve
loses digits once mu is below ~1e-11); the best iterate seen (lowest residual) is returned, so the
result is always finite and, in float64, accurate to about 1e-10.
A row that is always satisfied (an infinite bound) is passed as A_i = 0, b_i = 1: its multiplier goes to 0.

Polish: the interior point's active set (z_i > s_i) is then solved exactly as an equality-constrained
QP (one linear solve); see :func:`_polish`.

Pure JAX (lax.while_loop), jit- and vmap-able; a tiny -1e-13 I on the equality block guards
redundant equality rows.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class QPSolution(NamedTuple):
    d: jax.Array  #: the step (n,)
    z: jax.Array  #: inequality multipliers (m_i,), >= 0
    y: jax.Array  #: equality multipliers (m_e,)
    ok: jax.Array  #: converged to tol within max_iter
    iterations: jax.Array
    residual: jax.Array  #: max(|r_d|, |r_e|, |r_p|, mu) at the end


def _max_step(v, dv):
    """Largest alpha in (0, 1] with v + alpha dv >= 0 (v > 0)."""
    ratio = jnp.where(dv < 0, -v / jnp.where(dv < 0, dv, -1.0), jnp.inf)
    return jnp.minimum(1.0, jnp.min(ratio, initial=jnp.inf))


def solve_qp(B, c, A, b, E, e, *, tol: float = 1e-10, max_iter: int = 60) -> QPSolution:
    """Solve the convex QP above; see the module docstring. Shapes: B (n,n), A (m_i,n), E (m_e,n)."""
    n = B.shape[0]
    mi = A.shape[0]
    me = E.shape[0]
    dtype = B.dtype
    reg = jnp.zeros((me, me), dtype).at[jnp.diag_indices(me)].set(-1e-13) if me else jnp.zeros((0, 0), dtype)

    def residuals(d, s, z, y):
        r_d = B @ d + c + A.T @ z + E.T @ y
        r_e = E @ d - e
        r_p = A @ d + s - b
        return r_d, r_e, r_p

    def newton(d, s, z, y, r_d, r_e, r_p, r_c):
        w = z / s
        K = B + (A.T * w) @ A
        rhs1 = -r_d - A.T @ ((-r_c + z * r_p) / s)
        M = jnp.block([[K, E.T], [E, reg]])
        sol = jnp.linalg.solve(M, jnp.concatenate([rhs1, -r_e]))
        dd, dy = sol[:n], sol[n:]
        ds = -r_p - A @ dd
        dz = (-r_c - z * ds) / s
        return dd, ds, dz, dy

    def measure(d, s, z, y):
        r_d, r_e, r_p = residuals(d, s, z, y)
        mu = jnp.dot(s, z) / mi
        res = jnp.maximum(
            jnp.maximum(jnp.max(jnp.abs(r_d), initial=0.0), jnp.max(jnp.abs(r_e), initial=0.0)),
            jnp.maximum(jnp.max(jnp.abs(r_p), initial=0.0), mu),
        )
        return r_d, r_e, r_p, mu, res

    def cond(state):
        d, s, z, y, k, res, best = state
        return (best[3] > tol) & (k < max_iter) & jnp.isfinite(res)

    def body(state):
        d, s, z, y, k, _, best = state
        r_d, r_e, r_p, mu, _ = measure(d, s, z, y)
        # predictor
        dd, ds, dz, dy = newton(d, s, z, y, r_d, r_e, r_p, s * z)
        a_aff = jnp.minimum(_max_step(s, ds), _max_step(z, dz))
        mu_aff = jnp.dot(s + a_aff * ds, z + a_aff * dz) / mi
        sigma = jnp.where(mu > 0, (mu_aff / jnp.where(mu > 0, mu, 1.0)) ** 3, 0.0)
        # corrector
        r_c = s * z + ds * dz - sigma * mu
        dd, ds, dz, dy = newton(d, s, z, y, r_d, r_e, r_p, r_c)
        alpha = 0.995 * jnp.minimum(_max_step(s, ds), _max_step(z, dz))
        alpha = jnp.minimum(alpha, 1.0)
        d, s, z, y = d + alpha * dd, s + alpha * ds, z + alpha * dz, y + alpha * dy
        res = measure(d, s, z, y)[-1]
        better = jnp.isfinite(res) & (res < best[3])
        best = jax.tree_util.tree_map(lambda new, old: jnp.where(better, new, old), (d, z, y, res), best)
        return d, s, z, y, k + 1, res, best

    d0 = jnp.zeros(n, dtype)
    s0 = jnp.maximum(b, 1.0)
    z0 = jnp.ones(mi, dtype)
    y0 = jnp.zeros(me, dtype)
    res0 = measure(d0, s0, z0, y0)[-1]
    best0 = (d0, z0, y0, res0)
    *_, k, _, best = jax.lax.while_loop(cond, body, (d0, s0, z0, y0, jnp.asarray(0), res0, best0))
    d, z, y, res = best
    d, z, y, res = _polish(B, c, A, b, E, e, d, z, y, res, reg, b - A @ d)
    return QPSolution(d, z, y, res <= tol, k, res)


def _polish(B, c, A, b, E, e, d, z, y, res, reg, s):
    """Re-solve with the interior point's active set (z_i > s_i) as equalities, one linear solve:

        B d + c + A_act^T z_act + E^T y = 0,   A_act d = b_act,   E d = e,   z_inactive = 0.

    Accepted when finite, z >= 0, the inactive rows hold (A d <= b + 1e-9 (1 + |b|)) and its KKT
    residual is not worse; this removes the interior point's ~1e-11 offset from active bounds, which
    otherwise is of the size of the SQP's last decreases and stalls its line search.
    """
    n, mi, me = B.shape[0], A.shape[0], E.shape[0]
    act = (z > jnp.maximum(s, 0.0)).astype(B.dtype)
    M = jnp.block([
        [B, A.T * act[None, :], E.T],
        [A * act[:, None], -jnp.diag(1.0 - act), jnp.zeros((mi, me), B.dtype)],
        [E, jnp.zeros((me, mi), B.dtype), reg],
    ])
    sol = jnp.linalg.solve(M, jnp.concatenate([-c, act * b, e]))
    d_p, z_p, y_p = sol[:n], sol[n : n + mi], sol[n + mi :]
    r_d = B @ d_p + c + A.T @ z_p + E.T @ y_p
    slack = b - A @ d_p
    res_p = jnp.maximum(
        jnp.maximum(jnp.max(jnp.abs(r_d), initial=0.0), jnp.max(jnp.abs(E @ d_p - e), initial=0.0)),
        jnp.maximum(jnp.max(jnp.maximum(-slack, 0.0), initial=0.0), jnp.max(jnp.abs(z_p * slack), initial=0.0)),
    )
    ok = (
        jnp.all(jnp.isfinite(sol))
        & jnp.all(z_p >= -1e-12)
        & jnp.all(slack >= -1e-9 * (1.0 + jnp.abs(b)))
        & (res_p <= jnp.maximum(res, 1e-12))
    )
    z_p = jnp.maximum(z_p, 0.0)
    pick = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
    return pick(d_p, d), pick(z_p, z), pick(y_p, y), pick(res_p, res)
