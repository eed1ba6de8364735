"""The result of a constrained solve, and the meaning of its reason codes.

A single solve gives scalars and arrays; a batch (:func:`jturbo.optimize.solve_batch`) the same fields
with a leading instance axis. ``history_*`` have ``max_iter + 1`` entries: entry 0 is the start,
entry k the point after iteration k; entries after ``iterations`` are NaN (never reached; use
:func:`trimmed_history`). ``history_kkt[0]`` is NaN: there are no multiplier estimates at the start.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from jturbo.optimize.sqp import CONVERGED, LINE_SEARCH_FAILED, MAX_ITERATIONS, SMALL_STEP

REASONS = {
    CONVERGED: "converged: stationarity, feasibility and complementarity <= tol (scaled units)",
    MAX_ITERATIONS: "not converged: iteration limit reached",
    LINE_SEARCH_FAILED: "not converged: the line search found no point that lowers the l1 merit "
    "(model not finite along the step, or an inconsistent QP subproblem: constraints may be infeasible)",
    SMALL_STEP: "not converged: the step became negligible before the KKT conditions held",
}


class SolveResult(NamedTuple):
    """Solution, multipliers (physical units), active set, KKT residuals (scaled units), history."""

    solution: Any  #: u*, a pytree like the start
    objective: Any  #: f(u*) (physical units)
    inequality: Any  #: g(u*) (physical units), (m_i,)
    equality: Any  #: h(u*) (physical units), (m_e,)
    multipliers_inequality: Any  #: lambda >= 0, (m_i,), physical units (d f / d g)
    multipliers_equality: Any  #: nu, (m_e,)
    multipliers_lower: Any  #: z_lo >= 0, pytree like u
    multipliers_upper: Any  #: z_hi >= 0, pytree like u
    active_inequality: Any  #: bool (m_i,): g_i (scaled) >= -active_tol
    active_lower: Any  #: bool pytree like u: (u - lower)/scale <= active_tol
    active_upper: Any  #: bool pytree like u
    stationarity: Any  #: |grad L|_inf, scaled
    feasibility: Any  #: max(g_+, |h|), scaled
    complementarity: Any  #: max |lambda_i g_i|, bound products, scaled
    kkt_residual: Any  #: max of the three
    converged: Any  #: bool
    reason: Any  #: int code, see REASONS
    iterations: Any
    evaluations: Any  #: model value evaluations (line search trials + one per accepted point)
    gradient_evaluations: Any  #: gradient (and constraint Jacobian) evaluations
    qp_failures: Any  #: QP subproblems that stopped before their tolerance
    history_objective: Any  #: (max_iter + 1,), physical units
    history_violation: Any  #: (max_iter + 1,), scaled max violation
    history_kkt: Any  #: (max_iter + 1,), scaled KKT residual


def reason_text(result: SolveResult) -> str | list[str]:
    """The reason(s) in words: one string for a single solve, a list for a batch."""
    codes = np.asarray(result.reason)
    if codes.ndim == 0:
        return REASONS[int(codes)]
    return [REASONS[int(c)] for c in codes.ravel()]


def trimmed_history(result: SolveResult) -> dict[str, np.ndarray]:
    """History of a single solve without the unreached tail: arrays of length ``iterations + 1``."""
    k = int(np.asarray(result.iterations))
    return {
        "objective": np.asarray(result.history_objective)[: k + 1],
        "violation": np.asarray(result.history_violation)[: k + 1],
        "kkt": np.asarray(result.history_kkt)[: k + 1],
    }
