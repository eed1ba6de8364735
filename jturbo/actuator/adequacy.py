"""Is an identified actuator model adequate? Residuals against the noise estimated from the data (issue 27).

Pure NumPy on residual arrays; no model, no I/O.

- Noise level per channel (:func:`noise_level`): the robust white-noise std of the measured signal from
  its second differences, trimmed at 4 robust standard deviations (for white noise of std s, ``d2 y``
  has std ``sqrt(6) s``; the signal's own curvature is negligible at 1 kHz except at steps, which the
  trimming drops). Quantisation of step q adds ``q^2/12`` to the variance, as it should.
- Per channel the ratio ``rmse / noise`` of the *free-run* simulation error (the model run from the
  start of each experiment through its whole length, not the windows it was fitted on): 1 for a model
  that explains everything but the sensor noise.
- Whitened residuals ``e = r / noise`` at the residual step: their lag-1 autocorrelation ``rho_1`` is
  ~0 for white noise (standard error ``1/sqrt(n)``) and near 1 for a structural misfit, which is smooth
  in time.

Verdict (:func:`adequacy_verdict`): the model is *inadequate* when some channel has
``rmse > ratio_max * noise`` (default 3, the acceptance of issue 27), or ``rmse > ratio_warn * noise``
(default 2) **and** ``rho_1 > rho_max`` (default 0.5): residuals well above the noise that are also
strongly autocorrelated are model error, not noise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def noise_level(y) -> float:
    """Robust white-noise std of a sampled signal from its second differences ``d2`` (std ``sqrt(6) s``
    for white noise of std ``s``): the standard deviation of the ``d2`` within 4 robust standard
    deviations (``1.4826 MAD``) of their median, over ``sqrt(6)``. The trimming drops the few large
    second differences at input steps (signal, not noise) and biases a Gaussian by < 0.1 %; unlike the
    MAD itself it does not move in steps of the quantisation of a quantised signal."""
    d2 = np.diff(np.asarray(y, float), 2)
    if d2.size < 3:
        return 0.0
    med = np.median(d2)
    mad = 1.4826 * np.median(np.abs(d2 - med))
    keep = np.abs(d2 - med) <= 4.0 * mad if mad > 0 else np.ones(d2.size, bool)
    return float(np.std(d2[keep]) / math.sqrt(6.0))


def lag1_autocorrelation(e, mask) -> float:
    """Lag-1 autocorrelation of ``e`` (E, M) over pairs of consecutive samples both unmasked."""
    e = np.asarray(e, float)
    m = np.asarray(mask) > 0
    pair = m[:, 1:] & m[:, :-1]
    if pair.sum() < 3:
        return 0.0
    mean = e[m].mean()
    d = e - mean
    num = float((d[:, 1:] * d[:, :-1])[pair].sum())
    den = float((d[m] ** 2).sum()) * pair.sum() / m.sum()
    return num / den if den > 0 else 0.0


@dataclasses.dataclass
class Adequacy:
    """Per channel: noise estimate, RMSE, their ratio, lag-1 autocorrelation; the verdict and why."""

    noise: dict  # channel -> estimated noise std (channel units: Pa, mm)
    rmse: dict  # channel -> free-run RMSE
    ratio: dict  # rmse / noise
    rho1: dict  # lag-1 autocorrelation of the whitened residuals
    adequate: bool
    reasons: list  # one line per failing channel
    ratio_max: float
    ratio_warn: float
    rho_max: float

    def to_dict(self) -> dict:
        return {"noise_estimate": dict(self.noise), "rmse_free_run": dict(self.rmse),
                "rmse_over_noise": dict(self.ratio), "residual_lag1_autocorrelation": dict(self.rho1),
                "adequate": bool(self.adequate), "reasons": list(self.reasons),
                "criteria": {"ratio_max": self.ratio_max, "ratio_warn": self.ratio_warn, "rho_max": self.rho_max}}

    def warning(self) -> str:
        return ("the actuator model looks structurally inadequate for these data: " + "; ".join(self.reasons)
                + " (more flexible model laws, e.g. --model flexible, or Dahl friction may help)")


def adequacy_verdict(err, mask, noise: dict, channels, *, ratio_max: float = 3.0, ratio_warn: float = 2.0,
                     rho_max: float = 0.5) -> Adequacy:
    """Verdict from simulation errors ``err`` (E, M, C) in channel units, a mask of the same shape, the
    estimated noise std per channel (``noise[channel]``) and the channel names (C of them)."""
    err = np.asarray(err, float)
    mask = np.asarray(mask, float)
    rmse, ratio, rho, reasons = {}, {}, {}, []
    for j, c in enumerate(channels):
        m = mask[:, :, j]
        if m.sum() == 0:
            continue
        r = float(np.sqrt((err[:, :, j] ** 2 * m).sum() / m.sum()))
        s = max(float(noise[c]), 1e-300)
        rmse[c] = r
        ratio[c] = r / s
        rho[c] = lag1_autocorrelation(err[:, :, j] / s, m)
        if ratio[c] > ratio_max:
            reasons.append(f"{c} RMSE {r:.3g} is {ratio[c]:.1f} x the noise {s:.3g} (limit {ratio_max:g} x)")
        elif ratio[c] > ratio_warn and rho[c] > rho_max:
            reasons.append(f"{c} RMSE {r:.3g} is {ratio[c]:.1f} x the noise {s:.3g} with strongly autocorrelated "
                           f"residuals (lag-1 {rho[c]:.2f})")
    return Adequacy({c: float(noise[c]) for c in rmse}, rmse, ratio, rho, not reasons, reasons, ratio_max,
                    ratio_warn, rho_max)
