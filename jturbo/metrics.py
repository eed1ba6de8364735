"""In-map error metrics of a fitted model (pure numpy arithmetic, no I/O; also :mod:`jturbo.lab.metrics`).

:func:`error_stats` summarises the errors of predictions against measurements as the numbers the CLI
(``jturbo fit``) and the lab report:

- ``kind="relative"``: ``e_i = 100 (pred_i - meas_i) / meas_i`` [%] (pressure ratio, mass flow);
- ``kind="absolute"``: ``e_i = 100 (pred_i - meas_i)`` [percentage points] (efficiency as a fraction).

Returned: ``mean_pct`` (signed mean of e), ``std_pct`` (population standard deviation of e, ddof = 0, so
that ``rms² = mean² + std²``), ``rms_pct`` (``sqrt(mean(e²))``), ``max_pct`` (largest ``|e_i|``) and ``n``.
"""

from __future__ import annotations

import numpy as np

from jturbo.errors import JturboError

KINDS = ("relative", "absolute")


class MetricsInputError(JturboError, ValueError):
    """Predictions/measurements that cannot be summarised (shape mismatch, empty, non-finite, zero)."""


def errors_pct(pred, meas, kind: str = "relative") -> np.ndarray:
    """Pointwise errors in % (relative) or percentage points (absolute); see module docstring."""
    if kind not in KINDS:
        raise MetricsInputError(f"unknown error kind '{kind}' (expected one of: {', '.join(KINDS)})")
    pred = np.asarray(pred, dtype=float).ravel()
    meas = np.asarray(meas, dtype=float).ravel()
    if pred.shape != meas.shape:
        raise MetricsInputError(f"{pred.size} predictions for {meas.size} measurements (expected one each)")
    if pred.size == 0:
        raise MetricsInputError("no points to compute error metrics on")
    for what, a in (("prediction", pred), ("measurement", meas)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise MetricsInputError(f"{what} {bad[0]} is {a[bad[0]]} (expected a finite number)")
    if kind == "relative":
        zero = np.flatnonzero(meas == 0)
        if zero.size:
            raise MetricsInputError(f"measurement {zero[0]} is 0: a relative error is undefined there")
        return 100.0 * (pred - meas) / meas
    return 100.0 * (pred - meas)


def error_stats(pred, meas, kind: str = "relative") -> dict:
    """``{"mean_pct", "std_pct", "rms_pct", "max_pct", "n"}`` of the errors (see module docstring)."""
    e = errors_pct(pred, meas, kind)
    return {
        "mean_pct": float(np.mean(e)),
        "std_pct": float(np.std(e)),
        "rms_pct": float(np.sqrt(np.mean(e**2))),
        "max_pct": float(np.max(np.abs(e))),
        "n": int(e.size),
    }
