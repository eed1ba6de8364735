"""Termination codes shared by every solver (integers inside JAX, strings in :class:`FitResult`)."""

from __future__ import annotations

RUNNING, GTOL, RTOL, STEP, MAX_STEPS, NONFINITE, SINGULAR = range(7)

#: code -> name (``FitResult.termination``)
NAMES = ("running", "gtol", "rtol", "step", "max_steps", "nonfinite", "singular")

#: codes that mean "converged"
CONVERGED = (GTOL, RTOL, STEP)

MESSAGES = {
    RUNNING: "solver did not finish",
    GTOL: "converged: scaled gradient max_i |J_i^T r| / (|J_i| |r|) below gtol",
    RTOL: "converged: relative cost decrease (actual and predicted) below rtol",
    STEP: "converged: step below atol + rtol * |x| in every component",
    MAX_STEPS: "not converged: iteration cap max_steps reached",
    NONFINITE: "failed: residuals or Jacobian not finite (NaN/inf) at the initial guess",
    SINGULAR: "failed: Jacobian rank-deficient at the optimum (some parameters are not identifiable)",
}


def name(code: int) -> str:
    return NAMES[int(code)]
