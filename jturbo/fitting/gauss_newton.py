"""Gauss-Newton with a backtracking (Armijo) line search, in pure JAX, vmappable.

Step: the Gauss-Newton direction h solves J^T J h = -J^T r (Jacobi-scaled Cholesky, as in
:mod:`jturbo.fitting.levenberg_marquardt` but without damping). The step length t is halved from 1
until F(x + t h) <= F(x) + 1e-4 * t * g.h (at most ``max_halvings`` times). Gauss-Newton converges
quadratically on small-residual problems and needs no damping parameter, but has no safeguard against
a singular J^T J: a non-finite direction terminates the solve with ``singular``. Termination tests and
codes are those of the LM solver (gtol / rtol / step / max_steps / nonfinite).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax.numpy as jnp
from jax import lax

from jturbo.fitting import termination as T
from jturbo.fitting.levenberg_marquardt import DenseOps, _scaled_gradient, cholesky_solve_damped, is_converged, run_loop

_ARMIJO = 1e-4


class GNOptions(NamedTuple):
    max_steps: Any = 200
    rtol: Any = 1e-10
    atol: Any = 1e-12
    gtol: Any = 1e-10
    max_halvings: int = 30
    loop: str = "while"
    unroll: int = 1
    budget: int | None = None


class GNState(NamedTuple):
    x: Any
    normal: Any
    g: Any
    cost: Any
    n_steps: Any
    grad_scaled: Any
    termination_code: Any
    converged: Any


def gn_solve(fun: Callable, x0, args=None, options: GNOptions = GNOptions()) -> GNState:
    """Minimise 0.5 |fun(x, args)|^2 by damped (line-search) Gauss-Newton."""
    ops = DenseOps(fun)
    x0 = jnp.asarray(x0, jnp.float64)
    cost0, N0 = ops.linearize(x0, args)
    finite0 = jnp.isfinite(cost0) & ops.all_finite(N0)
    gs0 = _scaled_gradient(ops, N0, N0.g, cost0)
    code0 = jnp.where(
        ~finite0, T.NONFINITE, jnp.where(gs0 <= options.gtol, T.GTOL, jnp.where(options.max_steps <= 0, T.MAX_STEPS, T.RUNNING))
    ).astype(jnp.int32)
    init = GNState(x0, N0, N0.g, cost0, jnp.asarray(0, jnp.int32), gs0, code0, is_converged(code0))

    def cost_at(x):
        r = fun(x, args)
        return 0.5 * jnp.dot(r, r)

    def step(s: GNState) -> GNState:
        d = jnp.diagonal(s.normal.A)
        sc = jnp.sqrt(jnp.where(d > 0, d, 1.0))
        h = cholesky_solve_damped(s.normal.A / (sc[:, None] * sc[None, :]), -s.g / sc, 0.0) / sc
        h_ok = jnp.all(jnp.isfinite(h))
        h = jnp.where(h_ok, h, 0.0)
        slope = jnp.dot(s.g, h)

        def ls_cond(c):
            t, f, k = c
            bad = ~jnp.isfinite(f) | (f > s.cost + _ARMIJO * t * slope)
            return bad & (k < options.max_halvings)

        def ls_body(c):
            t, _, k = c
            t = 0.5 * t
            return t, cost_at(s.x + t * h), k + 1

        t, f_t, _ = lax.while_loop(ls_cond, ls_body, (jnp.asarray(1.0), cost_at(s.x + h), jnp.asarray(0)))
        ok = h_ok & jnp.isfinite(f_t) & (f_t <= s.cost + _ARMIJO * t * slope)
        x_new = jnp.where(ok, s.x + t * h, s.x)
        cost_new, N_new = ops.linearize(x_new, args)
        n_steps = s.n_steps + 1
        gs = _scaled_gradient(ops, N_new, N_new.g, cost_new)
        dx = x_new - s.x
        conv_g = gs <= options.gtol
        conv_r = ok & (s.cost - cost_new <= options.rtol * s.cost)
        conv_x = ok & jnp.all(jnp.abs(dx) <= options.atol + options.rtol * jnp.abs(s.x))
        code = jnp.where(
            ~h_ok,
            T.SINGULAR,
            jnp.where(
                conv_g,
                T.GTOL,
                jnp.where(
                    conv_r,
                    T.RTOL,
                    jnp.where(
                        conv_x | ~ok,
                        jnp.where(ok | jnp.isfinite(f_t), T.STEP, T.NONFINITE),
                        jnp.where(n_steps >= options.max_steps, T.MAX_STEPS, T.RUNNING),
                    ),
                ),
            ),
        ).astype(jnp.int32)
        # a line search that cannot decrease the cost along a finite GN direction (a descent
        # direction) in max_halvings halvings is round-off stagnation: reported as "step"; if every
        # trial point was non-finite the solver is stuck on the edge of the model's domain
        return GNState(x_new, N_new, N_new.g, cost_new, n_steps, gs, code, is_converged(code))

    return run_loop(step, init, options)
