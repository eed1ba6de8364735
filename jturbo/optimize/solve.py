"""Entry points: validate the inputs, scale, run the SQP kernel (jit-compiled, optionally vmapped).

* :func:`solve` -- one instance: ``solve(problem, u0, params)``.
* :func:`solve_batch` -- many instances in one vmapped, jit-compiled call: starts with a leading
  instance axis, params either None (shared) or with the same leading axis.
* :func:`make_solver` -- the pure function ``(u0, params) -> SolveResult`` (no validation), for callers
  that jit/vmap/compose it themselves.

Validation (before anything is compiled) raises :class:`~jturbo.optimize.errors.OptimizeInputError`
naming the component (flat index and pytree path) and, in a batch, the instance: bounds with
lower > upper, bounds or scales whose structure/size differs from the start, non-positive or
non-finite scales, a start outside the bounds, a non-scalar or non-finite objective at the start,
constraint values that are not 1-D or not finite at the start, constraint scales of the wrong length.
Compiled solvers are cached per (problem, start structure, options).
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jturbo.optimize.errors import OptimizeInputError
from jturbo.optimize.problem import Problem
from jturbo.optimize.result import SolveResult
from jturbo.optimize.sqp import CONVERGED, SQPOptions, sqp_flat


def _component_names(u_example) -> list[str]:
    names = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(u_example)[0]:
        key = jax.tree_util.keystr(path) or "u"
        size = int(np.size(leaf))
        if np.ndim(leaf) == 0:
            names.append(key)
        else:
            names.extend(f"{key}[{i}]" for i in range(size))
    return names


def _flat_like(value, u_example, default: float, what: str) -> np.ndarray:
    """``value`` (None, a scalar or a pytree like u) as a flat float64 vector like ravel_pytree(u)."""
    flat_u, _ = ravel_pytree(u_example)
    n = flat_u.size
    if value is None:
        return np.full(n, default, dtype=np.float64)
    if np.ndim(value) == 0 and not isinstance(value, (dict, list, tuple)):
        return np.full(n, float(value), dtype=np.float64)
    s_val = jax.tree_util.tree_structure(value)
    s_u = jax.tree_util.tree_structure(u_example)
    if s_val != s_u:
        raise OptimizeInputError(f"{what} has the structure {s_val}, the start has {s_u} (expected the same pytree)")
    leaves_v = jax.tree_util.tree_leaves(value)
    leaves_u = jax.tree_util.tree_leaves(u_example)
    out = []
    for lv, lu, name in zip(leaves_v, leaves_u, range(len(leaves_u))):
        try:
            out.append(np.broadcast_to(np.asarray(lv, dtype=np.float64), np.shape(lu)).ravel())
        except ValueError:
            raise OptimizeInputError(
                f"{what}: leaf {name} has shape {np.shape(lv)}, the start's leaf has shape {np.shape(lu)}"
            ) from None
    return np.concatenate(out) if out else np.zeros(0)


def flat_bounds(problem: Problem, u_example) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of ``problem`` as flat float64 vectors in the order of ``ravel_pytree(u_example)``."""
    return _flat_like(problem.lower, u_example, -np.inf, "lower"), _flat_like(problem.upper, u_example, np.inf, "upper")


def _row_scale(value, m: int, what: str) -> np.ndarray:
    if value is None:
        return np.ones(m)
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise OptimizeInputError(f"{what} has shape {arr.shape}, the problem has {m} such constraint rows (expected ({m},))")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        i = int(np.flatnonzero(~(np.isfinite(arr) & (arr > 0)))[0])
        raise OptimizeInputError(f"{what}[{i}] = {arr[i]} (expected a finite positive scale)")
    return arr


class _Spec:
    """Flat bounds and scales of a problem for one start structure (validated)."""

    def __init__(self, problem: Problem, u_example, params_example):
        self.names = _component_names(u_example)
        self.lo = _flat_like(problem.lower, u_example, -np.inf, "lower")
        self.hi = _flat_like(problem.upper, u_example, np.inf, "upper")
        self.cs = _flat_like(problem.control_scale, u_example, 1.0, "control_scale")
        bad = np.flatnonzero(self.lo > self.hi)
        if bad.size:
            i = int(bad[0])
            raise OptimizeInputError(
                f"infeasible bounds: lower > upper for {bad.size} component(s), first {self.names[i]} "
                f"(flat index {i}): lower = {self.lo[i]}, upper = {self.hi[i]} (expected lower <= upper)"
            )
        if np.any(np.isnan(self.lo)) or np.any(np.isnan(self.hi)):
            raise OptimizeInputError("bounds contain NaN (expected numbers, or -inf/+inf for no bound)")
        badc = np.flatnonzero(~(np.isfinite(self.cs) & (self.cs > 0)))
        if badc.size:
            i = int(badc[0])
            raise OptimizeInputError(f"control_scale of {self.names[i]} is {self.cs[i]} (expected a finite positive scale)")
        fscale = float(problem.objective_scale)
        if not (np.isfinite(fscale) and fscale > 0):
            raise OptimizeInputError(f"objective_scale = {fscale} (expected a finite positive scale)")
        self.fscale = fscale
        shapes = jax.eval_shape(
            lambda u, p: (problem.objective(u, p), problem.inequality_values(u, p), problem.equality_values(u, p)),
            u_example, params_example,
        )
        if shapes[0].shape not in ((), (1,)):
            raise OptimizeInputError(f"the objective returns shape {shapes[0].shape} (expected a scalar)")
        for s, what in ((shapes[1], "inequality"), (shapes[2], "equality")):
            if s.ndim != 1:
                raise OptimizeInputError(f"the {what} constraints return shape {s.shape} (expected a 1-D array)")
        self.mi, self.me = shapes[1].shape[0], shapes[2].shape[0]
        self.gscale = _row_scale(problem.inequality_scale, self.mi, "inequality_scale")
        self.hscale = _row_scale(problem.equality_scale, self.me, "equality_scale")


def _check_starts(problem: Problem, spec: _Spec, flat_starts: np.ndarray, f0, g0, h0, batched: bool) -> None:
    """Start inside the bounds, objective and constraints finite at the start (rows = instances)."""
    where = (lambda b: f"instance {b}: ") if batched else (lambda b: "")
    if flat_starts.shape[-1] != spec.lo.size:
        raise OptimizeInputError(f"the start has {flat_starts.shape[-1]} components, the bounds {spec.lo.size}")
    out = (flat_starts < spec.lo) | (flat_starts > spec.hi) | ~np.isfinite(flat_starts)
    if out.any():
        b, i = (int(v) for v in np.argwhere(out)[0])
        raise OptimizeInputError(
            f"{where(b)}the start is outside the bounds at {spec.names[i]} (flat index {i}): "
            f"{flat_starts[b, i]} not in [{spec.lo[i]}, {spec.hi[i]}] (expected a finite start inside the bounds)"
        )
    f0 = np.asarray(f0).reshape(flat_starts.shape[0], -1)
    badf = np.flatnonzero(~np.all(np.isfinite(f0), axis=1))
    if badf.size:
        b = int(badf[0])
        raise OptimizeInputError(f"{where(b)}the objective is not finite at the start ({f0[b].ravel()[0]})")
    for vals, what in ((g0, "inequality"), (h0, "equality")):
        vals = np.asarray(vals).reshape(flat_starts.shape[0], -1)
        bad = np.argwhere(~np.isfinite(vals))
        if bad.size:
            b, j = (int(v) for v in bad[0])
            raise OptimizeInputError(f"{where(b)}{what} constraint row {j} is not finite at the start ({vals[b, j]})")


def make_solver(problem: Problem, u_example, params_example=None, options: SQPOptions = SQPOptions()):
    """The pure solver ``(u0, params) -> SolveResult`` (no validation; jit/vmap it as you like)."""
    spec = _Spec(problem, u_example, params_example)
    return _build(problem, spec, u_example, options)


def _build(problem: Problem, spec: _Spec, u_example, options: SQPOptions):
    _, unravel = ravel_pytree(u_example)
    lo_s = jnp.asarray(spec.lo / spec.cs)
    hi_s = jnp.asarray(spec.hi / spec.cs)
    cs = jnp.asarray(spec.cs)
    fscale = spec.fscale
    gscale, hscale = jnp.asarray(spec.gscale), jnp.asarray(spec.hscale)

    def to_u(x):
        return unravel(x * cs)

    def f(x, p):
        return jnp.reshape(problem.objective(to_u(x), p), ()) / fscale

    def g(x, p):
        return problem.inequality_values(to_u(x), p) / gscale

    def h(x, p):
        return problem.equality_values(to_u(x), p) / hscale

    def run(u0, params) -> SolveResult:
        x0 = ravel_pytree(u0)[0] / cs
        st = sqp_flat(f, g, h, lo_s, hi_s, x0, params, options)
        atol = options.active_tol
        act_lo = jnp.isfinite(lo_s) & (st.x - lo_s <= atol)
        act_hi = jnp.isfinite(hi_s) & (hi_s - st.x <= atol)
        kkt = jnp.maximum(st.stationarity, jnp.maximum(st.feasibility, st.complementarity))
        return SolveResult(
            solution=to_u(st.x),
            objective=st.f * fscale,
            inequality=st.g * gscale,
            equality=st.h * hscale,
            multipliers_inequality=st.lam * fscale / gscale,
            multipliers_equality=st.nu * fscale / hscale,
            multipliers_lower=unravel(st.z_lo * fscale / cs),
            multipliers_upper=unravel(st.z_hi * fscale / cs),
            active_inequality=st.g >= -atol,
            active_lower=jax.tree_util.tree_map(lambda a: a > 0.5, unravel(act_lo.astype(cs.dtype))),
            active_upper=jax.tree_util.tree_map(lambda a: a > 0.5, unravel(act_hi.astype(cs.dtype))),
            stationarity=st.stationarity,
            feasibility=st.feasibility,
            complementarity=st.complementarity,
            kkt_residual=kkt,
            converged=st.reason == CONVERGED,
            reason=st.reason,
            iterations=st.k,
            evaluations=st.n_fev,
            gradient_evaluations=st.n_gev,
            qp_failures=st.qp_failures,
            history_objective=st.hist_f * fscale,
            history_violation=st.hist_viol,
            history_kkt=st.hist_kkt,
        )

    return run


def _structure_key(u_example):
    leaves, treedef = jax.tree_util.tree_flatten(u_example)
    return treedef, tuple((np.shape(l), np.result_type(l).str) for l in leaves)


@functools.lru_cache(maxsize=64)
def _compiled(problem: Problem, structure, params_structure, options: SQPOptions, batched: bool, params_batched: bool):
    treedef, leaf_info = structure
    u_example = jax.tree_util.tree_unflatten(treedef, [np.zeros(s, dtype=d) for s, d in leaf_info])
    p_example = params_structure[2]
    spec = _Spec(problem, u_example, p_example)
    run = _build(problem, spec, u_example, options)

    def at_start(u, p):
        return problem.objective(u, p), problem.inequality_values(u, p), problem.equality_values(u, p)

    if batched:
        axes = (0, 0 if params_batched else None)
        run, at_start = jax.vmap(run, in_axes=axes), jax.vmap(at_start, in_axes=axes)
    return spec, jax.jit(run), jax.jit(at_start)


def _params_structure(params):
    # hashable key: tree structure + leaf shapes/dtypes; the example itself rides along (not in the key)
    leaves, treedef = jax.tree_util.tree_flatten(params)
    key = (treedef, tuple((np.shape(l), np.result_type(l).str) for l in leaves))
    return _Hashed(key, params)


class _Hashed(tuple):
    """(treedef, leaf info, example): hashed and compared on the first two entries only."""

    def __new__(cls, key, example):
        return super().__new__(cls, (key[0], key[1], jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct(np.shape(a), np.result_type(a)), example)))

    def __hash__(self):
        return hash((self[0], self[1]))

    def __eq__(self, other):
        return isinstance(other, _Hashed) and self[0] == other[0] and self[1] == other[1]


def solve(problem: Problem, u0, params=None, options: SQPOptions = SQPOptions()) -> SolveResult:
    """Solve one instance from the start ``u0`` (a pytree of floats inside the bounds)."""
    u0 = jax.tree_util.tree_map(lambda a: np.asarray(a, dtype=np.float64), u0)
    spec, run, at_start = _compiled(problem, _structure_key(u0), _params_structure(params), options, False, False)
    flat = np.asarray(ravel_pytree(u0)[0])[None, :]
    _check_starts(problem, spec, flat, *at_start(u0, params), False)
    return run(u0, params)


def solve_batch(problem: Problem, u0s, params=None, options: SQPOptions = SQPOptions()) -> SolveResult:
    """Solve many instances in one vmapped call: ``u0s`` (and ``params`` unless None) have a leading axis."""
    u0s = jax.tree_util.tree_map(lambda a: np.asarray(a, dtype=np.float64), u0s)
    leaves = jax.tree_util.tree_leaves(u0s)
    if not leaves or any(np.ndim(l) == 0 for l in leaves):
        raise OptimizeInputError("solve_batch: every leaf of the starts needs a leading instance axis")
    nb = np.shape(leaves[0])[0]
    for l in leaves:
        if np.shape(l)[0] != nb:
            raise OptimizeInputError(f"solve_batch: start leaves have {np.shape(l)[0]} and {nb} instances (expected the same)")
    params_batched = params is not None
    if params_batched:
        for l in jax.tree_util.tree_leaves(params):
            if np.ndim(l) == 0 or np.shape(l)[0] != nb:
                raise OptimizeInputError(
                    f"solve_batch: a params leaf has shape {np.shape(l)} (expected a leading axis of {nb} instances)"
                )
    u_one = jax.tree_util.tree_map(lambda a: a[0], u0s)
    p_one = None if params is None else jax.tree_util.tree_map(lambda a: np.asarray(a)[0], params)
    spec, run, at_start = _compiled(problem, _structure_key(u_one), _params_structure(p_one), options, True, params_batched)
    flat = np.concatenate([np.reshape(l, (nb, -1)) for l in leaves], axis=1)  # the order of ravel_pytree
    _check_starts(problem, spec, flat, *at_start(u0s, params), True)
    return run(u0s, params)
