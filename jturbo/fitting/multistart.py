"""Multistart: N deterministic initialisations solved as ONE vmapped batch; best fit + spread of costs.

Starts (``numpy.random.default_rng(seed)``, so a seed always gives the same starts); start 0 is always
``params0`` itself. Only free elements are varied.

* ``scale`` (default 0.3): perturbations of params0, per free element with e ~ N(0, 1):
  Identity p + scale * |p| * e (scale * e if p = 0); Positive lo + (p - lo) * exp(scale * e);
  Interval p + scale * (hi - lo) * e / 2, clipped 0.1 % inside the interval.
* ``bounds=(lo, hi)``: uniform draws in [lo, hi] (scalars or pytree prefixes of params0, e.g.
  ``({"k": 0.0}, {"k": 10.0})``; clipped inside Positive/Interval domains).

The summary reports every final cost, convergence, the fraction of starts that converged, and the
*success fraction*: converged starts whose cost is within ``success_rtol`` (relative) of the best.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import jax
import numpy as np

from jturbo.errors import FitError
from jturbo.fitting.batch import BatchSolver
from jturbo.fitting.options import SolverOptions, resolve_options
from jturbo.fitting.problem import FitInputError, _is_numeric_leaf, as_float_tree, broadcast_to_leaves
from jturbo.fitting.result import FitResult, _jsonable, unflatten_numpy


@dataclass
class MultistartSummary:
    costs: np.ndarray
    converged: np.ndarray
    best_index: int
    success_fraction: float
    converged_fraction: float
    starts: Any
    batch: FitResult

    @property
    def spread(self) -> dict:
        c = self.costs[np.isfinite(self.costs)]
        if c.size == 0:
            return {"min": np.nan, "median": np.nan, "max": np.nan, "std": np.nan}
        return {"min": float(c.min()), "median": float(np.median(c)), "max": float(c.max()), "std": float(c.std())}

    def to_dict(self) -> dict:
        return _jsonable({
            "costs": self.costs, "converged": self.converged, "best_index": self.best_index,
            "success_fraction": self.success_fraction, "converged_fraction": self.converged_fraction,
            "spread": self.spread, "timings": self.batch.timings,
        })

    def __str__(self) -> str:
        s = self.spread
        return (f"multistart: {len(self.costs)} starts, best #{self.best_index} cost {s['min']:.6g}, "
                f"median {s['median']:.6g}, max {s['max']:.6g}; converged {self.converged_fraction:.0%}, "
                f"success {self.success_fraction:.0%}")


def _leafwise(value, params0, what):
    """Flat float vector (n_total) from a scalar or pytree prefix of params0."""
    full = as_float_tree(params0)
    per_leaf = broadcast_to_leaves(value, full, what, lambda x: isinstance(x, (int, float, np.number, np.ndarray, jax.Array)))
    out = []
    for leaf, v in zip(jax.tree_util.tree_leaves(full), per_leaf):
        if not _is_numeric_leaf(leaf):
            continue
        if v is None:
            raise FitInputError(f"{what}: no value for a parameter of shape {np.shape(leaf)}")
        out.append(np.broadcast_to(np.asarray(v, float), np.shape(leaf)).ravel())
    return np.concatenate(out)


def make_starts(space, p0: np.ndarray, n_starts: int, seed: int, scale: float | None, bounds) -> np.ndarray:
    """(n_starts, n_total) initial vectors (row 0 = p0)."""
    if n_starts < 1:
        raise FitInputError(f"n_starts must be >= 1, got {n_starts}")
    rng = np.random.default_rng(seed)
    free = np.asarray(space.free_idx, int)
    n = free.size
    P = np.tile(p0, (n_starts, 1))
    pos_lo, int_lo, int_hi = (np.asarray(b, float) for b in space.bounds)
    lo_dom = np.full(n, -np.inf)
    hi_dom = np.full(n, np.inf)
    lo_dom[list(space.transform.pos_idx)] = pos_lo
    lo_dom[list(space.transform.int_idx)] = int_lo
    hi_dom[list(space.transform.int_idx)] = int_hi
    x = p0[free]
    if bounds is not None:
        lo, hi = bounds[0], bounds[1]
        lo_f, hi_f = lo[free], hi[free]
        if not np.all(np.isfinite(lo_f) & np.isfinite(hi_f) & (hi_f >= lo_f)):
            raise FitInputError("multistart bounds must be finite with lo <= hi for every free parameter")
        draws = lo_f + (hi_f - lo_f) * rng.random((n_starts, n))
    else:
        e = rng.standard_normal((n_starts, n))
        draws = x + scale * np.where(x != 0, np.abs(x), 1.0) * e
        pos = list(space.transform.pos_idx)
        if pos:
            draws[:, pos] = pos_lo + (x[pos] - pos_lo) * np.exp(scale * e[:, pos])
        itv = list(space.transform.int_idx)
        if itv:
            draws[:, itv] = x[itv] + scale * 0.5 * (int_hi - int_lo) * e[:, itv]
    # keep strictly inside transform domains
    width = np.where(np.isfinite(hi_dom - lo_dom), hi_dom - lo_dom, np.abs(lo_dom) + 1.0)
    margin = 1e-3 * np.where(np.isfinite(width), width, 1.0)
    draws = np.clip(draws, np.where(np.isfinite(lo_dom), lo_dom + margin, -np.inf),
                    np.where(np.isfinite(hi_dom), hi_dom - margin, np.inf))
    P[:, free] = draws
    P[0] = p0
    return P


def multistart(
    residual: Callable,
    params0: Any,
    data: Any = None,
    *,
    n_starts: int,
    seed: int = 0,
    scale: float = 0.3,
    bounds: tuple | None = None,
    success_rtol: float = 1e-6,
    weights=None,
    transform=None,
    free=None,
    options: SolverOptions | None = None,
    **deprecated,
) -> tuple[FitResult, MultistartSummary]:
    """Solve from ``n_starts`` deterministic starts in one vmapped batch; return (best, summary).

    ``options``: :class:`jturbo.fitting.SolverOptions` (the old solver keywords are deprecated, this
    release only); ``throw`` raises when no start converged."""
    opts = resolve_options(options, deprecated, "multistart")
    solver = BatchSolver(
        residual, params0, transform=transform, free=free, options=opts, has_weights=weights is not None,
        data_in_axes=None, weights_in_axes=None,
    )
    space = solver.space
    p0 = space.flatten_np(params0)
    space.check_domain(p0)
    b = None
    if bounds is not None:
        if len(bounds) != 2:
            raise FitInputError("bounds must be a pair (lo, hi)")
        b = (_leafwise(bounds[0], params0, "bounds[0]"), _leafwise(bounds[1], params0, "bounds[1]"))
    P = make_starts(space, p0, int(n_starts), int(seed), float(scale), b)
    starts = unflatten_numpy(space, P)
    batch = solver(starts, data, weights)
    costs = np.asarray(batch.cost, float)
    conv = np.asarray(batch.converged, bool)
    finite = np.isfinite(costs)
    pool = conv & finite if np.any(conv & finite) else finite
    if not np.any(pool):
        best_index = 0
    else:
        best_index = int(np.flatnonzero(pool)[np.argmin(costs[pool])])
    best_cost = costs[best_index]
    ok = conv & finite & (costs <= best_cost + success_rtol * abs(best_cost) + 1e-300)
    summary = MultistartSummary(
        costs=costs, converged=conv, best_index=best_index, success_fraction=float(ok.mean()),
        converged_fraction=float(conv.mean()), starts=starts, batch=batch,
    )
    best = batch[best_index]
    best.extra["multistart"] = {"best_index": best_index, "n_starts": int(n_starts), "success_fraction": summary.success_fraction}
    if opts.throw and not best.converged:
        raise FitError(f"multistart: no start converged; best #{best_index}: {best.termination}: {best.message}")
    return best, summary
