"""Steady state of an MVEM by root solve, differentiable by implicit differentiation.

``steady_state(model, params, u)`` solves ``f(y, u) = 0`` (the scaled right-hand side of
:mod:`jturbo.mvem.model`) with optimistix' Newton method on the full Jacobian. The start point is the
state after a short integration (``warmup_s`` seconds of the ODE from ``y_guess``, under
``stop_gradient``), which puts Newton inside the basin of the operating point. Gradients with respect
to ``u`` and ``params`` come from the implicit function theorem (optimistix' ``ImplicitAdjoint``):
``dy*/du = -(df/dy)^-1 df/du`` at the root, independent of the start point.

A point where Newton did not converge (``converged`` False) returns NaN states: never a silent
non-steady value.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optimistix as optx

from jturbo.mvem.model import ConstantInputs, Model, SolverOptions, named_outputs, rhs, simulate


class SteadyOptions(NamedTuple):
    rtol: float = 1e-11
    atol: float = 1e-12
    max_steps: int = 60
    warmup_s: float = 8.0
    ode: SolverOptions = SolverOptions(rtol=1e-6, atol=1e-8)  # Kvaerno5 + Newton stage solves


def steady_state(model: Model, params, u, y_guess, options: SteadyOptions = SteadyOptions()):
    """(scaled steady state y*, converged flag) for constant inputs ``u`` (see module docstring)."""
    y_start = y_guess
    if options.warmup_s > 0:
        ys, _ = simulate(model, jax.lax.stop_gradient(params), y_guess, ConstantInputs(jax.lax.stop_gradient(u)),
                         jnp.array([0.0, options.warmup_s]), options.ode)
        y_start = jnp.where(jnp.all(jnp.isfinite(ys[-1])), ys[-1], y_guess)
    y_start = jax.lax.stop_gradient(y_start)

    def fn(y, args):
        p, uu = args
        return rhs(model, p, y, uu)

    sol = optx.root_find(fn, optx.Newton(rtol=options.rtol, atol=options.atol), y_start, args=(params, u),
                         max_steps=options.max_steps, throw=False)
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(sol.value))
    return jnp.where(ok, sol.value, jnp.nan), ok


def steady_outputs(model: Model, params, u, y_guess, options: SteadyOptions = SteadyOptions()):
    """The model's named outputs at the steady state, plus ``converged`` and the scaled state ``y``."""
    y, ok = steady_state(model, params, u, y_guess, options)
    out = named_outputs(model, params, y, u)
    out["converged"] = ok
    out["y"] = y
    return out


@functools.lru_cache(maxsize=128)
def compiled_steady(model: Model, options: SteadyOptions = SteadyOptions()):
    """jit(vmap over input vectors) of :func:`steady_outputs`: ``(params, us (B, n_u), y_guess) -> dict``."""
    one = lambda params, u, y0: steady_outputs(model, params, u, y0, options)  # noqa: E731
    return jax.jit(jax.vmap(one, in_axes=(None, 0, None)))


@functools.lru_cache(maxsize=128)
def compiled_steady_point(model: Model, options: SteadyOptions = SteadyOptions()):
    """jit of :func:`steady_outputs` for one input vector: ``(params, u (n_u,), y_guess) -> dict``.

    One compiled program serves any number of points (a Python loop over a grid), so callers with grids of
    different sizes (the CLI, tests) share it; per point it costs one warm-up integration and a Newton solve.
    """
    return jax.jit(lambda params, u, y0: steady_outputs(model, params, u, y0, options))
