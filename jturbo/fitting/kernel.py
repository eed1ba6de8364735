"""The pure solve kernel shared by ``least_squares``, ``fit_batch`` and ``multistart``, and its cache.

``solve_kernel(spec, p0, data, weights, bounds, tols)`` runs one whole fit (solver loop, final
residuals, covariance in physical free-parameter space, singular check) as a pure function of arrays
and returns a dict of arrays (:data:`RAW_FIELDS`). It is jitted once per (:class:`SolverSpec`,
argument shapes), optionally under ``vmap`` over a leading batch axis, and the compiled executable is
kept in a small LRU cache (:func:`compiled`), so calling a convenience function again with the same
residual function and shapes costs no compilation. The residual function is part of the key by
identity: define it once at module level (a fresh ``lambda`` per call recompiles).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jturbo.fitting import termination as T
from jturbo.fitting.covariance import cache_key_of, covariance_from_jacobian
from jturbo.fitting.first_order import FirstOrderOptions, adam_solve, lbfgs_solve
from jturbo.fitting.gauss_newton import GNOptions, gn_solve
from jturbo.fitting.levenberg_marquardt import (
    DenseOps,
    LMOptions,
    is_converged,
    lm_init,
    lm_solve,
    lm_step,
    resolve_linear_solver,
)
from jturbo.fitting.problem import FitInputError, ParamSpace, ProblemArgs, make_flat_residual, value_and_jacobian

METHODS = ("lm", "gauss_newton", "adam", "lbfgs")
LEAST_SQUARES_METHODS = ("lm", "gauss_newton")

_STATIC_OPTIONS = {
    "lm": {"tau": 1e-6, "decrease": 0.1, "loop": "while", "unroll": 1, "budget": None, "linear_solver": "auto",
           "queue_width": 64},
    "gauss_newton": {"max_halvings": 30, "loop": "while", "unroll": 1, "budget": None},
    "adam": {"learning_rate": None},
    "lbfgs": {"learning_rate": None, "memory_size": 10},
}


class Tolerances(NamedTuple):
    """Dynamic solver controls (changing them does not recompile)."""

    rtol: Any
    atol: Any
    gtol: Any
    max_steps: Any

    @staticmethod
    def make(rtol, atol, gtol, max_steps) -> "Tolerances":
        for name, v in (("rtol", rtol), ("atol", atol), ("gtol", gtol)):
            if not (np.isfinite(v) and v >= 0):
                raise FitInputError(f"{name} must be a finite number >= 0, got {v!r}")
        if int(max_steps) != max_steps or max_steps < 0:
            raise FitInputError(f"max_steps must be an integer >= 0, got {max_steps!r}")
        f = lambda v: np.asarray(v, np.float64)  # noqa: E731
        return Tolerances(f(rtol), f(atol), f(gtol), np.asarray(int(max_steps), np.int32))

    @staticmethod
    def of(options) -> "Tolerances":
        """The dynamic part of resolved :class:`jturbo.fitting.SolverOptions`."""
        return Tolerances.make(options.rtol, options.atol, options.gtol, options.max_steps)


@dataclass(frozen=True, eq=False)
class SolverSpec:
    """Everything static about a fit: residual function, parameter space, method and options."""

    residual: Callable
    space: ParamSpace
    method: str
    has_weights: bool
    covariance: bool
    options: tuple  # sorted (name, value) pairs of static solver options

    @staticmethod
    def make(residual, space, method, has_weights, covariance, solver_options) -> "SolverSpec":
        if method not in METHODS:
            raise FitInputError(f"method must be one of {METHODS}, got {method!r}")
        if not callable(residual):
            raise FitInputError(f"residual must be callable residual(params, data), got {type(residual).__name__}")
        defaults = dict(_STATIC_OPTIONS[method])
        for k, v in (solver_options or {}).items():
            if k not in defaults:
                raise FitInputError(f"solver_options: unknown option {k!r} for method {method!r} (known: {sorted(defaults)})")
            defaults[k] = v
        if covariance == "auto":
            covariance = method in LEAST_SQUARES_METHODS
        return SolverSpec(residual, space, method, bool(has_weights), bool(covariance), tuple(sorted(defaults.items())))

    @staticmethod
    def from_options(residual, space, options, has_weights) -> "SolverSpec":
        """The spec of resolved :class:`jturbo.fitting.SolverOptions` (its static part)."""
        return SolverSpec.make(residual, space, options.method, has_weights, options.covariance,
                               options.method_options_dict)

    @property
    def key(self):
        return (cache_key_of(self.residual), self.space.key, self.method, self.has_weights, self.covariance, self.options)

    def option(self, name):
        return dict(self.options)[name]


#: fields of the raw kernel output (all arrays; a leading batch axis under vmap)
RAW_FIELDS = (
    "p", "cost", "residuals", "n_eff", "n_steps", "termination_code", "converged", "covariance", "std",
    "singular_values", "weakest_direction", "rank", "condition_number", "sigma2", "dof", "grad_scaled",
)


def _solver_options(spec: SolverSpec, tols: Tolerances, cls, batched: bool = False):
    common = dict(max_steps=tols.max_steps, rtol=tols.rtol, atol=tols.atol, gtol=tols.gtol)
    opts = {k: v for k, v in spec.options if k in cls._fields}
    if "linear_solver" in opts:
        opts["linear_solver"] = resolve_linear_solver(opts["linear_solver"], spec.space.n_free, batched)
    return cls(**common, **opts)


def _solve(spec: SolverSpec, fun_z, z0, args, tols: Tolerances, batched: bool = False):
    if spec.method == "lm":
        return lm_solve(fun_z, z0, args, _solver_options(spec, tols, LMOptions, batched))
    if spec.method == "gauss_newton":
        return gn_solve(fun_z, z0, args, _solver_options(spec, tols, GNOptions))
    if spec.method == "adam":
        return adam_solve(fun_z, z0, args, _solver_options(spec, tols, FirstOrderOptions))
    return lbfgs_solve(fun_z, z0, args, _solver_options(spec, tols, FirstOrderOptions))


def _finish(spec: SolverSpec, fun_phys, st, args: ProblemArgs) -> dict:
    """Final residuals, covariance and singular check at the solver's end point (one lane)."""
    space = spec.space
    x_free = space.transform.forward(st.x, args.bounds)
    p = space.p_from_free(x_free, args.p0)
    n = space.n_free
    code = st.termination_code
    if spec.covariance:
        r, J = value_and_jacobian(fun_phys, x_free, args)
    else:
        r = fun_phys(x_free, args)
    m = r.shape[0]
    n_eff = jnp.sum(args.weights != 0) if spec.has_weights else jnp.asarray(m)
    cost = 0.5 * jnp.dot(r, r)
    if spec.covariance:
        info = covariance_from_jacobian(J, cost, n_eff)
        if spec.method in LEAST_SQUARES_METHODS:
            code = jnp.where(is_converged(code) & (info.rank < n), T.SINGULAR, code)
        cov, std, sv, rank, cond, sigma2 = (
            info.covariance, info.std, info.singular_values, info.rank, info.condition_number, info.sigma2)
        weakest = info.weakest_direction
        dof = info.dof
    else:
        nan = jnp.asarray(jnp.nan)
        cov, std, sv = jnp.full((n, n), jnp.nan), jnp.full(n, jnp.nan), jnp.full(n, jnp.nan)
        rank, cond, weakest = jnp.asarray(-1, jnp.int32), nan, jnp.zeros(n)
        dof = n_eff - n
        sigma2 = jnp.where(dof > 0, 2.0 * cost / jnp.maximum(dof, 1), jnp.nan)
    return {
        "p": p,
        "cost": cost,
        "residuals": r,
        "n_eff": n_eff.astype(jnp.int32),
        "n_steps": st.n_steps,
        "termination_code": code.astype(jnp.int32),
        "converged": is_converged(code),
        "covariance": cov,
        "std": std,
        "singular_values": sv,
        "weakest_direction": weakest,
        "rank": rank,
        "condition_number": cond,
        "sigma2": sigma2,
        "dof": jnp.asarray(dof).astype(jnp.int32),
        "grad_scaled": st.grad_scaled,
    }


def solve_kernel(spec: SolverSpec, p0, data, weights, bounds, tols: Tolerances, batched: bool = False) -> dict:
    """One complete fit as a pure function of arrays (see module docstring).

    ``batched=True`` (static) when the caller vmaps it: selects the linear solver that is fastest
    under vmap (``linear_solver="auto"``, see :func:`resolve_linear_solver`); results agree to rounding.
    """
    fun_z, fun_phys = make_flat_residual(spec.space, spec.residual, spec.has_weights)
    args = ProblemArgs(p0, data, weights, bounds)
    z0 = spec.space.z_from_p(p0, bounds)
    st = _solve(spec, fun_z, z0, args, tols, batched)
    return _finish(spec, fun_phys, st, args)


# ----------------------------------------------------------------------------- batched kernel


def _map_axes(fn, tree, axes):
    """Apply ``fn`` to the leaves of ``tree`` whose vmap axis (a prefix tree ``axes``) is 0."""
    if axes is None:
        return tree
    if isinstance(axes, int) and not isinstance(axes, bool):
        if axes != 0:
            raise FitInputError(f"batched axes must be 0 or None, got {axes!r}")
        return jax.tree_util.tree_map(fn, tree)
    return jax.tree_util.tree_map(lambda ax, sub: _map_axes(fn, sub, ax), axes, tree, is_leaf=lambda x: x is None)


def _select_axes(mask, a, b, axes):
    """Per-lane ``where(mask, a, b)`` on the batched leaves (vmap axis 0 in prefix tree ``axes``); shared
    leaves (axis None) are the same in a and b and are returned as they are."""
    if axes is None:
        return a
    if isinstance(axes, int) and not isinstance(axes, bool):
        return jax.tree_util.tree_map(lambda u, v: jnp.where(mask.reshape((-1,) + (1,) * (u.ndim - 1)), u, v), a, b)
    return jax.tree_util.tree_map(lambda ax, u, v: _select_axes(mask, u, v, ax), axes, a, b, is_leaf=lambda x: x is None)


def _queue_width(spec: SolverSpec, batch: int) -> int:
    opts = dict(spec.options)
    if spec.method != "lm" or opts.get("loop") != "while" or opts.get("unroll") != 1:
        return 0
    w = int(opts.get("queue_width", 0))
    return w if 0 < w < batch else 0


def batch_kernel(spec: SolverSpec, in_axes: tuple, p0, data, weights, bounds, tols: Tolerances) -> dict:
    """B fits at once (leading batch axis on the arguments marked 0 in ``in_axes``); pure function.

    Levenberg-Marquardt batches larger than ``queue_width`` (static option, default 64) run as a
    *work queue*: a working set of W lanes takes one vmapped LM step per loop trip, and every lane
    that terminates is refilled at once with the next pending problem (the LM state of a fresh lane
    is free to make, its first step evaluates the start). A plain vmapped ``while_loop`` instead keeps
    all B lanes stepping until the slowest terminates; the queue does the same per-lane arithmetic
    (results are identical) with ~W / B of the masked waste. Other methods, ``queue_width=0``,
    ``loop="fixed"`` or ``unroll > 1`` use ``vmap(solve_kernel)``.
    """
    B = int(p0.shape[0])
    W = _queue_width(spec, B)
    if W == 0:
        return jax.vmap(lambda *a: solve_kernel(spec, *a, batched=True), in_axes=in_axes)(p0, data, weights, bounds, tols)
    _, data_ax, w_ax, _, _ = in_axes
    space = spec.space
    fun_z, fun_phys = make_flat_residual(space, spec.residual, spec.has_weights)
    args = ProblemArgs(p0, data, weights, bounds)
    args_axes = ProblemArgs(0, data_ax, w_ax, None)
    z0 = jax.vmap(lambda p: space.z_from_p(p, bounds))(p0)
    options = _solver_options(spec, tols, LMOptions, batched=True)
    ops = DenseOps(fun_z, options.linear_solver)

    def gather(idx):
        sub = ProblemArgs(*(_map_axes(lambda a: a[idx], a, ax) for a, ax in zip(args, args_axes)))
        return jax.vmap(lambda z, a: lm_init(ops, z, a, options), in_axes=(0, args_axes))(z0[idx], sub), sub

    def lane_where(mask, a, b):
        return jax.tree_util.tree_map(lambda u, v: jnp.where(mask.reshape((-1,) + (1,) * (u.ndim - 1)), u, v), a, b)

    # the working set (W lanes) is the loop carry; only the per-problem results are stored for all B
    slots = jnp.arange(W)
    ws, wargs = gather(slots)
    out = _LaneResult(z0, jnp.zeros(B, jnp.int32), jnp.full(B, T.RUNNING, jnp.int32), jnp.zeros(B))

    def cond(c):
        return jnp.any(c[0].termination_code == T.RUNNING)

    def body(c):
        ws, wargs, slots, nxt, out = c
        running = ws.termination_code == T.RUNNING
        new = lane_where(running, jax.vmap(lambda s, a: lm_step(ops, s, a, options), in_axes=(0, args_axes))(ws, wargs), ws)
        finished = running & (new.termination_code != T.RUNNING)
        idx = jnp.where(finished, slots, B)  # out of range: dropped
        out = _LaneResult(*(o.at[idx].set(v, mode="drop") for o, v in
                            zip(out, (new.x, new.n_steps, new.termination_code, new.grad_scaled))))
        done = new.termination_code != T.RUNNING
        cand = nxt + jnp.cumsum(done) - 1
        refill = done & (cand < B)
        slots = jnp.where(refill, cand, slots)
        fresh, fresh_args = gather(jnp.minimum(slots, B - 1))
        ws = lane_where(refill, fresh, new)
        wargs = ProblemArgs(*(_select_axes(refill, f, w, ax) for f, w, ax in zip(fresh_args, wargs, args_axes)))
        return ws, wargs, slots, nxt + jnp.sum(refill), out

    *_, out = lax.while_loop(cond, body, (ws, wargs, slots, jnp.asarray(W), out))
    return jax.vmap(lambda st, a: _finish(spec, fun_phys, st, a), in_axes=(0, args_axes))(out, args)


class _LaneResult(NamedTuple):
    """What :func:`_finish` needs of a final solver state."""

    x: Any
    n_steps: Any
    termination_code: Any
    grad_scaled: Any


# ----------------------------------------------------------------------------- compile cache

_CACHE: "OrderedDict[Any, Any]" = OrderedDict()
CACHE_SIZE = 128
_STATS = {"hits": 0, "compiles": 0}


def _shape_key(tree):
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return treedef, tuple((tuple(np.shape(x)), str(x.dtype), bool(getattr(x, "weak_type", False))) for x in leaves)


def as_array_tree(tree, what: str = "data"):
    """Leaves -> arrays (jax arrays kept, everything else numpy with its dtype; python floats become
    float64); a clear error for leaves that cannot be arrays. Numpy avoids a device transfer per leaf
    on every call (the compiled executables accept numpy inputs)."""

    def conv(x):
        if isinstance(x, jax.Array):
            return x
        try:
            a = np.asarray(x)
        except (TypeError, ValueError):
            a = None
        if a is None or a.dtype.kind not in "biuf":
            raise FitInputError(f"{what}: every leaf must be an array or a number, got {type(x).__name__}")
        return a

    return jax.tree_util.tree_map(conv, tree)


def compiled(spec: SolverSpec, args: tuple, in_axes=None, fn: Callable | None = None, kind: str = "std"):
    """(executable, compile_s, cache_hit) for ``solve_kernel`` (``batch_kernel`` when ``in_axes`` is given).

    ``fn`` overrides the kernel (the ODR solver, ``kind="odr"``); it must be a pure function of
    ``args`` determined by ``(spec, kind)``.
    """
    if (fn is None) != (kind == "std"):
        raise ValueError("compiled: pass fn together with a kind other than 'std'")
    key = (spec.key, kind, in_axes, _shape_key(args))
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        _STATS["hits"] += 1
        return hit, 0.0, True
    if fn is not None:
        f = fn if in_axes is None else jax.vmap(fn, in_axes=in_axes)
    elif in_axes is None:
        f = lambda *a: solve_kernel(spec, *a)  # noqa: E731
    else:
        f = lambda *a: batch_kernel(spec, in_axes, *a)  # noqa: E731
    t0 = time.perf_counter()
    exe = jax.jit(f).lower(*args).compile()
    dt = time.perf_counter() - t0
    _CACHE[key] = exe
    _STATS["compiles"] += 1
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return exe, dt, False


def cache_info() -> dict:
    """Compiled-solver cache statistics: entries, hits, compiles."""
    return {"entries": len(_CACHE), **_STATS}


def clear_cache() -> None:
    _CACHE.clear()


def run(exe, args) -> tuple[dict, float]:
    """Execute a compiled kernel; returns (numpy raw output, run seconds)."""
    t0 = time.perf_counter()
    out = exe(*args)
    out = jax.block_until_ready(out)
    dt = time.perf_counter() - t0
    return jax.tree_util.tree_map(np.asarray, out), dt
