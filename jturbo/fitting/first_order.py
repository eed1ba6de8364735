"""First-order solvers (optax Adam and L-BFGS) for networks and very large parameter counts.

Both minimise F(z) = 0.5 |r(z)|^2 using only gradients (one reverse-mode pass per step, no m x n
Jacobian), inside a ``lax.while_loop`` (pure, vmappable), and return the same kind of state as the
Levenberg-Marquardt solver so that :class:`FitResult` is uniform.

* ``adam``: ``optax.adam(learning_rate)``. Stops on |grad F|_inf <= gtol (``gtol``), on a non-finite
  cost (``nonfinite``) or at ``max_steps`` (``max_steps``, converged False: Adam has no reliable
  convergence test of its own; give it the number of steps you mean to train for and judge the loss).
* ``lbfgs``: ``optax.lbfgs(memory_size)`` with optax's zoom line search (strong Wolfe). Stops on
  |grad F|_inf <= gtol, on a relative cost decrease 0 <= F_old - F_new <= rtol * F_old + atol^2
  (``rtol``), non-finite cost, or ``max_steps``.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax import lax

from jturbo.fitting import termination as T
from jturbo.fitting.levenberg_marquardt import is_converged


class FirstOrderOptions(NamedTuple):
    max_steps: Any = 200
    rtol: Any = 1e-10
    atol: Any = 1e-12
    gtol: Any = 1e-10
    learning_rate: float | None = None
    memory_size: int = 10


class FirstOrderState(NamedTuple):
    x: Any
    opt_state: Any
    cost: Any
    g: Any
    n_steps: Any
    grad_scaled: Any
    termination_code: Any
    converged: Any


def _loss(fun, args):
    def loss(z):
        r = fun(z, args)
        return 0.5 * jnp.dot(r, r)

    return loss


def adam_solve(fun: Callable, x0, args=None, options: FirstOrderOptions = FirstOrderOptions()) -> FirstOrderState:
    """Minimise 0.5 |fun(x, args)|^2 with optax Adam (default learning rate 1e-2)."""
    lr = 1e-2 if options.learning_rate is None else options.learning_rate
    opt = optax.adam(lr)
    loss = _loss(fun, args)
    vg = jax.value_and_grad(loss)
    x0 = jnp.asarray(x0, jnp.float64)
    f0, g0 = vg(x0)
    gmax0 = jnp.max(jnp.abs(g0))
    code0 = jnp.where(
        ~(jnp.isfinite(f0) & jnp.all(jnp.isfinite(g0))),
        T.NONFINITE,
        jnp.where(gmax0 <= options.gtol, T.GTOL, jnp.where(options.max_steps <= 0, T.MAX_STEPS, T.RUNNING)),
    ).astype(jnp.int32)
    init = FirstOrderState(x0, opt.init(x0), f0, g0, jnp.asarray(0, jnp.int32), gmax0, code0, is_converged(code0))

    def cond(s):
        return s.termination_code == T.RUNNING

    def body(s):
        updates, opt_state = opt.update(s.g, s.opt_state, s.x)
        x = optax.apply_updates(s.x, updates)
        f, g = vg(x)
        n = s.n_steps + 1
        gmax = jnp.max(jnp.abs(g))
        finite = jnp.isfinite(f) & jnp.all(jnp.isfinite(g))
        code = jnp.where(
            ~finite, T.NONFINITE, jnp.where(gmax <= options.gtol, T.GTOL, jnp.where(n >= options.max_steps, T.MAX_STEPS, T.RUNNING))
        ).astype(jnp.int32)
        # keep the last finite iterate when the cost blows up
        x = jnp.where(finite, x, s.x)
        f = jnp.where(finite, f, s.cost)
        g = jnp.where(finite, g, s.g)
        return FirstOrderState(x, opt_state, f, g, n, gmax, code, is_converged(code))

    return lax.while_loop(cond, body, init)


def lbfgs_solve(fun: Callable, x0, args=None, options: FirstOrderOptions = FirstOrderOptions()) -> FirstOrderState:
    """Minimise 0.5 |fun(x, args)|^2 with optax L-BFGS and its zoom line search."""
    opt = optax.lbfgs(learning_rate=options.learning_rate, memory_size=options.memory_size)
    loss = _loss(fun, args)
    vg_state = optax.value_and_grad_from_state(loss)
    x0 = jnp.asarray(x0, jnp.float64)
    f0, g0 = jax.value_and_grad(loss)(x0)
    gmax0 = jnp.max(jnp.abs(g0))
    code0 = jnp.where(
        ~(jnp.isfinite(f0) & jnp.all(jnp.isfinite(g0))),
        T.NONFINITE,
        jnp.where(gmax0 <= options.gtol, T.GTOL, jnp.where(options.max_steps <= 0, T.MAX_STEPS, T.RUNNING)),
    ).astype(jnp.int32)
    init = FirstOrderState(x0, opt.init(x0), f0, g0, jnp.asarray(0, jnp.int32), gmax0, code0, is_converged(code0))

    def cond(s):
        return s.termination_code == T.RUNNING

    def body(s):
        f_old, g = vg_state(s.x, state=s.opt_state)
        updates, opt_state = opt.update(g, s.opt_state, s.x, value=f_old, grad=g, value_fn=loss)
        x = optax.apply_updates(s.x, updates)
        f, g_new = vg_state(x, state=opt_state)
        n = s.n_steps + 1
        gmax = jnp.max(jnp.abs(g_new))
        finite = jnp.isfinite(f) & jnp.all(jnp.isfinite(g_new))
        dec = f_old - f
        conv_r = (dec >= 0) & (dec <= options.rtol * f_old + options.atol**2)
        code = jnp.where(
            ~finite,
            T.NONFINITE,
            jnp.where(
                gmax <= options.gtol,
                T.GTOL,
                jnp.where(conv_r, T.RTOL, jnp.where(n >= options.max_steps, T.MAX_STEPS, T.RUNNING)),
            ),
        ).astype(jnp.int32)
        x = jnp.where(finite, x, s.x)
        f = jnp.where(finite, f, s.cost)
        g_new = jnp.where(finite, g_new, s.g)
        return FirstOrderState(x, opt_state, f, g_new, n, gmax, code, is_converged(code))

    return lax.while_loop(cond, body, init)
