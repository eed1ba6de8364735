"""Constrained optimisation of smooth problems on pytrees (issue 22): SQP with a damped-BFGS Hessian.

    min f(u, p)  s.t.  g(u, p) <= 0,  h(u, p) = 0,  lower <= u <= upper

:class:`Problem` states the problem and its scales, :func:`solve` / :func:`solve_batch` run it (one
instance / many in one vmapped, jit-compiled call), :class:`SolveResult` holds the solution,
multipliers, active set, KKT residuals and history. :mod:`jturbo.optimize.calibration` builds a
problem from named controls and named constraints on a model's named outputs (a STUDY.toml dict).

Layering: this package imports only jax, numpy, jturbo.errors and jturbo._config (no lab, cli, plot,
engine); the engine studies sit above it.
"""

from jturbo import _config  # noqa: F401  (float64)
from jturbo.optimize.calibration import CalibrationProblem, calibration_problem
from jturbo.optimize.errors import OptimizeInputError, StudySpecError
from jturbo.optimize.problem import Problem
from jturbo.optimize.result import REASONS, SolveResult, reason_text, trimmed_history
from jturbo.optimize.solve import make_solver, solve, solve_batch
from jturbo.optimize.sqp import SQPOptions

__all__ = [
    "CalibrationProblem",
    "calibration_problem",
    "OptimizeInputError",
    "Problem",
    "REASONS",
    "SQPOptions",
    "SolveResult",
    "StudySpecError",
    "make_solver",
    "reason_text",
    "solve",
    "solve_batch",
    "trimmed_history",
]
