"""Problem definition: parameter pytree <-> flat free vector, transforms, weights, Jacobian mode.

A least-squares problem is ``min_p 0.5 * sum_i (w_i r_i(p, data))^2`` (spec 02 §2.2 fits are of this
form). The user's parameters are any pytree (dict, NamedTuple, equinox Module); this module

* splits it into numeric leaves (fitted, converted to float64) and everything else (static: activation
  functions of an ``eqx.nn.MLP``, strings ...), via ``equinox.partition``;
* ravels the numeric leaves to a flat vector p (``jax.flatten_util.ravel_pytree`` order);
* selects the *free* elements (mask ``free``, leaf- or element-wise) and applies the transforms
  (:mod:`jturbo.fitting.transforms`) to them, so the solver variable is z = T^-1(p[free]);
* builds the flat weighted residual ``fun(z, args) -> w * r`` and its physical-space twin
  ``fun_phys(p_free, args)`` (used for the covariance, spec: s^2 (J^T J)^-1 in physical units);
* picks forward-mode (``jacfwd``, one JVP per parameter) when there are at least as many residuals as
  free parameters and reverse mode (``jacrev``, one VJP per residual) otherwise.

Everything that decides array *shapes* (tree structure, leaf shapes, free mask, transform kinds) is
static and hashable (:attr:`ParamSpace.key`); values (initial guess, bounds, data, weights) are
dynamic arrays, so a compiled solver is reused across them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jturbo.errors import FitInputError  # noqa: F401 (defined with the other errors; re-exported here)
from jturbo.fitting.transforms import INTERVAL, POSITIVE, FlatTransform, Identity, Transform, is_transform


# ----------------------------------------------------------------------------- pytree helpers


def _is_numeric_leaf(x) -> bool:
    if isinstance(x, bool) or isinstance(x, np.bool_):
        return False
    if isinstance(x, (int, float, np.integer, np.floating)):
        return True
    dtype = getattr(x, "dtype", None)
    return dtype is not None and hasattr(x, "shape") and np.dtype(dtype).kind in "fiu"


def as_float_tree(tree):
    """Numeric leaves -> float64 jax arrays; other leaves untouched."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64) if _is_numeric_leaf(x) else x, tree)


def _as_float_np(x):
    if isinstance(x, jax.core.Tracer):
        raise FitInputError("params0 must be concrete here (not traced); use BatchSolver.kernel inside jit")
    return np.asarray(x, np.float64)


def _path_name(path) -> str:
    parts = []
    for k in path:
        if isinstance(k, jax.tree_util.DictKey):
            parts.append(str(k.key))
        elif isinstance(k, jax.tree_util.GetAttrKey):
            parts.append(k.name)
        elif isinstance(k, jax.tree_util.SequenceKey):
            parts.append(str(k.idx))
        elif isinstance(k, jax.tree_util.FlattenedIndexKey):
            parts.append(str(k.key))
        else:
            parts.append(str(k))
    return ".".join(parts) if parts else "p"


def _fill_dicts(prefix, full, what: str):
    """Let a partial dict (``{'k1': Positive()}``) act as a prefix of a larger dict (missing = None)."""
    if isinstance(prefix, dict) and isinstance(full, dict):
        extra = set(prefix) - set(full)
        if extra:
            raise FitInputError(f"{what} has key(s) {sorted(map(str, extra))} that params0 does not have")
        return {k: _fill_dicts(prefix.get(k), full[k], what) for k in full}
    return prefix


def broadcast_to_leaves(prefix, full, what: str, leaf_test: Callable[[Any], bool]) -> list:
    """One entry of ``prefix`` per leaf of ``full`` (``prefix`` is a tree prefix of ``full``)."""
    n_leaves = len(jax.tree_util.tree_leaves(full))
    if prefix is None or leaf_test(prefix):
        return [prefix] * n_leaves
    prefix = _fill_dicts(prefix, full, what)
    out: list = []
    try:
        jax.tree_util.tree_map(
            lambda p, sub: out.extend([p] * len(jax.tree_util.tree_leaves(sub))),
            prefix,
            full,
            is_leaf=lambda x: x is None or leaf_test(x),
        )
    except (ValueError, TypeError) as exc:
        raise FitInputError(f"{what} must be a tree prefix of params0 (same structure): {exc}") from None
    if len(out) != n_leaves:
        raise FitInputError(f"{what} must be a tree prefix of params0 (got {len(out)} of {n_leaves} leaves)")
    return out


def _is_bool_like(x) -> bool:
    return isinstance(x, (bool, np.bool_)) or (isinstance(x, (np.ndarray, jax.Array)) and x.dtype == bool)


# ----------------------------------------------------------------------------- parameter space


@dataclass(frozen=True, eq=False)
class ParamSpace:
    """Static description of the parameter pytree and of the free, transformed sub-vector.

    Attributes:
        treedef: structure of the numeric part.
        shapes: shape of each numeric leaf.
        static: the non-numeric part (``equinox.partition``), re-combined on output.
        free_idx: indices of the free elements in the flat vector p.
        transform: :class:`FlatTransform` over the free sub-vector.
        bounds: (pos_lo, int_lo, int_hi) numpy arrays for the transform (dynamic arguments).
        names: a name for every element of p (``"k1"``, ``"layers.0.weight[2,1]"``).
        key: hashable summary of everything that changes compiled shapes.
    """

    treedef: Any
    shapes: tuple
    static: Any
    free_idx: tuple
    transform: FlatTransform
    bounds: tuple
    names: tuple
    transform_desc: tuple
    key: Any

    @property
    def n_total(self) -> int:
        return len(self.names)

    @property
    def n_free(self) -> int:
        return len(self.free_idx)

    @property
    def free_names(self) -> list[str]:
        return [self.names[i] for i in self.free_idx]

    @property
    def free_mask(self) -> np.ndarray:
        m = np.zeros(self.n_total, bool)
        m[list(self.free_idx)] = True
        return m

    def numeric(self, params):
        """Numeric part of a params pytree (static leaves replaced by None)."""
        return eqx.filter(as_float_tree(params), _is_numeric_leaf)

    def flatten(self, params):
        """Flat float64 vector p of a params pytree (traceable)."""
        flat, _ = ravel_pytree(self.numeric(params))
        return jnp.asarray(flat, jnp.float64).reshape(self.n_total)

    def flatten_np(self, params) -> np.ndarray:
        """Flat float64 numpy vector p of a concrete params pytree (no device transfers)."""
        leaves = [x for x in jax.tree_util.tree_leaves(params) if _is_numeric_leaf(x)]
        p = np.concatenate([np.ravel(_as_float_np(x)) for x in leaves]) if leaves else np.zeros(0)
        if p.shape != (self.n_total,):
            raise FitInputError(f"params0 has {p.size} numbers, the parameter structure {self.n_total}")
        return p

    def unflatten_numeric(self, p):
        leaves, start = [], 0
        for shape in self.shapes:
            size = int(np.prod(shape, dtype=int))
            leaves.append(p[start : start + size].reshape(shape))
            start += size
        return jax.tree_util.tree_unflatten(self.treedef, leaves)

    def unflatten(self, p):
        """Params pytree (physical units) from a flat vector p (traceable)."""
        return eqx.combine(self.unflatten_numeric(p), self.static)

    def z_from_p(self, p, bounds):
        """Solver variable z = T^-1(p[free]) (``bounds``: dynamic copy of :attr:`bounds`)."""
        return self.transform.inverse(p[np.asarray(self.free_idx, int)], bounds)

    def p_from_z(self, z, p0, bounds):
        """Full physical vector: fixed elements from p0, free ones T(z)."""
        return self.p_from_free(self.transform.forward(z, bounds), p0)

    def p_from_free(self, x_free, p0):
        if self.n_free == self.n_total:
            return x_free
        return p0.at[np.asarray(self.free_idx, int)].set(x_free)

    def check_domain(self, p: np.ndarray, where: str = "params0") -> None:
        """Raise :class:`FitInputError` if a free element of p lies outside its transform's domain."""
        p = np.asarray(p, float)
        p = p.reshape(-1, self.n_total)
        if not np.all(np.isfinite(p)):
            bad = int(np.argwhere(~np.isfinite(p))[0][-1])
            raise FitInputError(f"{where}: parameter '{self.names[bad]}' is not finite")
        pos_lo, int_lo, int_hi = (np.asarray(b) for b in self.bounds)
        free = np.asarray(self.free_idx, int)
        xf = p[:, free]
        for j, lo in zip(self.transform.pos_idx, pos_lo):
            bad = ~(xf[:, j] > lo)
            if bad.any():
                name = self.names[free[j]]
                raise FitInputError(
                    f"{where}: parameter '{name}' = {float(xf[bad, j][0])!r} violates its transform "
                    f"(expected > {float(lo)!r}, Positive)"
                )
        for j, lo, hi in zip(self.transform.int_idx, int_lo, int_hi):
            bad = ~((xf[:, j] > lo) & (xf[:, j] < hi))
            if bad.any():
                name = self.names[free[j]]
                raise FitInputError(
                    f"{where}: parameter '{name}' = {float(xf[bad, j][0])!r} violates its transform "
                    f"(expected strictly inside ({float(lo)!r}, {float(hi)!r}), Interval)"
                )


def build_param_space(params0, transform=None, free=None) -> ParamSpace:
    """Analyse ``params0`` (physical units) with its optional transform and free-mask pytrees."""
    params0 = as_float_tree(params0)
    numeric, static = eqx.partition(params0, _is_numeric_leaf)
    num_leaves, treedef = jax.tree_util.tree_flatten(numeric)
    if not num_leaves:
        raise FitInputError("params0 has no numeric (float) leaves to fit")
    shapes = tuple(tuple(np.shape(x)) for x in num_leaves)

    # names, in flat order
    names: list[str] = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(numeric)[0]:
        base = _path_name(path)
        shape = np.shape(leaf)
        if len(shape) == 0:
            names.append(base)
        else:
            for flat_i in range(int(np.prod(shape, dtype=int))):
                idx = np.unravel_index(flat_i, shape)
                names.append(f"{base}[{','.join(str(int(i)) for i in idx)}]")

    full_leaves = jax.tree_util.tree_leaves(params0)
    is_num = [_is_numeric_leaf(x) for x in full_leaves]

    # free mask, element-wise
    free_per_leaf = broadcast_to_leaves(free, params0, "free", _is_bool_like)
    free_mask: list[np.ndarray] = []
    for leaf, flag, num in zip(full_leaves, free_per_leaf, is_num):
        if not num:
            continue
        if flag is None:
            flag = True
        if not _is_bool_like(flag) and not isinstance(flag, (np.ndarray, list, tuple)):
            raise FitInputError(f"free: expected bools, got {type(flag).__name__}")
        try:
            m = np.broadcast_to(np.asarray(flag, bool), np.shape(leaf))
        except ValueError:
            raise FitInputError(
                f"free: mask of shape {np.shape(flag)} does not broadcast to a parameter of shape {np.shape(leaf)}"
            ) from None
        free_mask.append(m.ravel())
    free_flat = np.concatenate(free_mask)
    free_idx = tuple(int(i) for i in np.flatnonzero(free_flat))
    if not free_idx:
        raise FitInputError("free: every parameter is held fixed, nothing to fit")

    # transforms, element-wise over the free sub-vector
    if transform is None:
        transform = Identity()
    tr_per_leaf = broadcast_to_leaves(transform, params0, "transform", is_transform)
    codes, lo_all, hi_all, desc_all = [], [], [], []
    for leaf, tr, num in zip(full_leaves, tr_per_leaf, is_num):
        if not num:
            continue
        if tr is None:
            tr = Identity()
        if not isinstance(tr, Transform):
            raise FitInputError(f"transform: expected Identity()/Positive()/Interval(lo, hi), got {tr!r}")
        shape = np.shape(leaf)
        lo, hi = tr.bounds()
        try:
            lo = np.broadcast_to(np.asarray(lo, float), shape).ravel()
            hi = np.broadcast_to(np.asarray(hi, float), shape).ravel()
        except ValueError:
            raise FitInputError(f"transform {tr.describe()}: bounds do not broadcast to parameter shape {shape}") from None
        size = int(np.prod(shape, dtype=int))
        codes.extend([tr.code] * size)
        lo_all.extend(lo)
        hi_all.extend(hi)
        desc_all.extend([tr.describe()] * size)
    codes_f = np.asarray(codes)[list(free_idx)]
    lo_f = np.asarray(lo_all)[list(free_idx)]
    hi_f = np.asarray(hi_all)[list(free_idx)]
    pos = np.flatnonzero(codes_f == POSITIVE)
    itv = np.flatnonzero(codes_f == INTERVAL)
    flat_tr = FlatTransform(len(free_idx), tuple(int(i) for i in pos), tuple(int(i) for i in itv))
    bounds = (lo_f[pos], lo_f[itv], hi_f[itv])

    static_leaves, static_def = jax.tree_util.tree_flatten(static)
    try:
        static_key = (static_def, tuple(static_leaves))
        hash(static_key)
    except TypeError:
        static_key = (static_def, tuple(("id", id(x)) for x in static_leaves))
    key = (treedef, shapes, static_key, free_idx, flat_tr)
    return ParamSpace(
        treedef=treedef,
        shapes=shapes,
        static=static,
        free_idx=free_idx,
        transform=flat_tr,
        bounds=bounds,
        names=tuple(names),
        transform_desc=tuple(desc_all),
        key=key,
    )


# ----------------------------------------------------------------------------- flat residual


class ProblemArgs(NamedTuple):
    """Dynamic arguments of the flat residual: fixed/initial full vector, data, weights, bounds."""

    p0: Any
    data: Any
    weights: Any
    bounds: Any


def make_flat_residual(space: ParamSpace, residual: Callable, has_weights: bool):
    """Return ``(fun_z, fun_phys)``.

    ``fun_z(z, args)`` is the weighted residual ``w * r(unflatten(p_from_z(z)), data)`` in the
    solver's unconstrained free space; ``fun_phys(x_free, args)`` the same in physical free space.
    Masked points (w = 0) contribute exactly 0 even if their residual is not finite.

    The weighted residual is one ``jax.jit`` function: a solver kernel evaluates it in several places
    (start, every step, the final Jacobian; shapes via ``eval_shape``), and a nested jit is traced once
    per argument shapes and reused, where a plain function would run the model's Python code at every
    place (tracing was the largest cost of a warm ``jturbo compare``). XLA inlines it: the compiled
    program is the same.
    """

    @jax.jit
    def weighted(p, args: ProblemArgs):
        r = residual(space.unflatten(p), args.data)
        r = jnp.asarray(r)
        if r.ndim != 1:
            raise FitInputError(f"residual(params, data) must return a 1-D array, got shape {r.shape}")
        if not jnp.issubdtype(r.dtype, jnp.floating):
            raise FitInputError(f"residual(params, data) must return floats, got dtype {r.dtype}")
        r = r.astype(jnp.float64)
        if has_weights:
            w = args.weights
            if w.shape != r.shape:
                raise FitInputError(f"weights have shape {w.shape}, expected {r.shape} (one per residual)")
            r = jnp.where(w == 0, 0.0, w * r)
        return r

    def fun_z(z, args: ProblemArgs):
        return weighted(space.p_from_z(z, args.p0, args.bounds), args)

    def fun_phys(x_free, args: ProblemArgs):
        return weighted(space.p_from_free(x_free, args.p0), args)

    return fun_z, fun_phys


def value_and_jacobian(fun, x, args):
    """(r, J) with J = dr/dx (m x n), by jacfwd when m >= n and jacrev when m < n."""
    out = jax.eval_shape(fun, x, args)
    m, n = out.shape[0], x.shape[0]

    def both(y):
        r = fun(y, args)
        return r, r

    if m >= n:
        J, r = jax.jacfwd(both, has_aux=True)(x)
    else:
        J, r = jax.jacrev(both, has_aux=True)(x)
    return r, J
