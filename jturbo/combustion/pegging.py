"""Absolute pressure reference (pegging) and TDC phase alignment of a measured trace (spec 04 §4.2).

Piezo-electric transducers measure pressure *changes*: the trace has an unknown additive offset, and the
crank-angle encoder an unknown phase error. Both bias heat release (an offset of 0.1 bar changes the
apparent heat release by several per cent; 1 deg of TDC error by ~5-10 %).

Pegging (absolute offset dp, applied as p_abs = p_meas + dp):

* :func:`peg_to_intake` - the cylinder pressure near intake BDC equals the intake-manifold pressure
  (the piston is slow, the valve open): ``dp = p_intake - mean(p_meas, theta_ref +- half_width)``.
* :func:`peg_polytropic` - during compression after IVC and before start of combustion the gas follows
  a polytrope ``p_abs V^n = C``; so ``p_meas = C V^-n - dp`` on a compression window. For a given n this is
  linear least squares in (C, dp); with ``n=None`` n is estimated too (a bounded scalar search over n
  with the linear problem solved inside), which needs a window of >= 30 deg to be well conditioned.
* :func:`detect_pegging` applies both and flags the trace when the offset is significant.

TDC phase (theta_true = theta_meas - delta):

* :func:`tdc_offset_symmetry` - a motored (or the motored part of a) trace is nearly symmetric about
  TDC; delta minimises sum (p(delta + phi) - p(delta - phi))^2 over phi in a band of angles. The peak
  of a motored trace lies a *thermodynamic loss angle* (heat loss and blow-by, typically 0.3-1 deg)
  before TDC; pass it as ``loss_angle_deg`` (delta_TDC = delta_sym + loss_angle).
* The single-zone pressure fit (:mod:`jturbo.combustion.fit`) estimates the TDC offset of a fired trace
  jointly with the burn, the pegging offset and the effective compression ratio.

These are analysis functions on numpy arrays (outside any fit loop); the volume comes from the JAX
geometry kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jturbo.combustion.geometry import volume
from jturbo.errors import JturboError, TraceValidationError
from jturbo.traces import EngineGeometry

#: an offset above this (absolute, Pa) or above PEGGING_REL_TOL x the reference is reported as detected
PEGGING_ABS_TOL_PA = 0.1e5
PEGGING_REL_TOL = 0.1


@dataclass(frozen=True)
class PeggingResult:
    """Offset to add to the measured pressure (p_abs = p_meas + offset_Pa) and how it was found."""

    offset_Pa: float
    method: str
    reference_Pa: float | None = None     # intake pressure (intake method)
    measured_Pa: float | None = None      # measured pressure at the reference (intake method)
    polytropic_n: float | None = None     # exponent used / estimated (polytropic method)
    window_deg: tuple[float, float] | None = None
    rms_residual_Pa: float | None = None  # fit residual (polytropic method)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _window_mask(theta, lo, hi, what, path=None):
    m = (theta >= lo) & (theta <= hi)
    if m.sum() < 3:
        raise TraceValidationError(f"{what}: window {lo}...{hi} deg holds {int(m.sum())} samples", path=path,
                                   column="crank_angle",
                                   expected=f"a window inside the trace's {theta.min()}...{theta.max()} deg")
    return m


def peg_to_intake(theta_deg, p_Pa, p_intake_Pa: float, *, theta_ref_deg: float = -180.0,
                  half_width_deg: float = 5.0) -> PeggingResult:
    """Pegging to the intake pressure at BDC: offset = p_intake - mean(p_meas near ``theta_ref_deg``)."""
    th, p = np.asarray(theta_deg, float), np.asarray(p_Pa, float)
    m = _window_mask(th, theta_ref_deg - half_width_deg, theta_ref_deg + half_width_deg, "intake pegging")
    meas = float(np.mean(p[m]))
    return PeggingResult(float(p_intake_Pa) - meas, "intake_bdc", float(p_intake_Pa), meas,
                         window_deg=(theta_ref_deg - half_width_deg, theta_ref_deg + half_width_deg))


def _polytropic_lsq(V, p, n):
    """min over (C, dp) of |C V^-n - dp - p|^2; returns (C, dp, rms)."""
    A = np.stack([V**-n, -np.ones_like(V)], axis=1)
    sol, *_ = np.linalg.lstsq(A, p, rcond=None)
    r = A @ sol - p
    return float(sol[0]), float(sol[1]), float(np.sqrt(np.mean(r**2)))


def peg_polytropic(theta_deg, p_Pa, geometry: EngineGeometry, *, window_deg=(-100.0, -60.0), n: float | None = 1.35,
                   n_bounds=(1.1, 1.5)) -> PeggingResult:
    """Polytropic pegging on a compression window (module docstring); ``n=None`` estimates n as well."""
    th, p = np.asarray(theta_deg, float), np.asarray(p_Pa, float)
    m = _window_mask(th, window_deg[0], window_deg[1], "polytropic pegging")
    V = np.asarray(volume(th[m], geometry))
    pm = p[m]
    if n is not None:
        _, dp, rms = _polytropic_lsq(V, pm, float(n))
        return PeggingResult(dp, "polytropic", polytropic_n=float(n), window_deg=tuple(window_deg), rms_residual_Pa=rms)
    lo, hi = n_bounds
    # golden-section search on the (unimodal in practice) residual over n, after a coarse scan
    grid = np.linspace(lo, hi, 41)
    costs = [_polytropic_lsq(V, pm, g)[2] for g in grid]
    k = int(np.argmin(costs))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    gr = (np.sqrt(5.0) - 1.0) / 2.0
    c, d = b - gr * (b - a), a + gr * (b - a)
    for _ in range(60):
        if _polytropic_lsq(V, pm, c)[2] < _polytropic_lsq(V, pm, d)[2]:
            b = d
        else:
            a = c
        c, d = b - gr * (b - a), a + gr * (b - a)
    n_hat = 0.5 * (a + b)
    _, dp, rms = _polytropic_lsq(V, pm, n_hat)
    return PeggingResult(dp, "polytropic_n_estimated", polytropic_n=float(n_hat), window_deg=tuple(window_deg),
                         rms_residual_Pa=rms)


@dataclass(frozen=True)
class PeggingCheck:
    """Outcome of :func:`detect_pegging`: the applied offset, whether it is significant, and the evidence."""

    detected: bool
    applied: PeggingResult
    candidates: tuple[PeggingResult, ...]
    message: str
    threshold_Pa: float | None = None     # |offset| above this is significant (detected)


def detect_pegging(theta_deg, p_Pa, geometry: EngineGeometry | None, p_intake_Pa: float | None, *,
                   theta_ref_deg: float = -180.0, compression_window_deg=(-100.0, -60.0),
                   n: float = 1.35) -> PeggingCheck:
    """Estimate the pegging offset and say whether the trace needs pegging.

    Preference: intake pegging at BDC when the trace covers it and the intake pressure is known (it
    relies on no thermodynamic assumption); otherwise polytropic pegging with exponent ``n``. Both are
    computed when possible and returned as ``candidates``. The offset is *detected* when it exceeds
    ``PEGGING_ABS_TOL_PA`` and ``PEGGING_REL_TOL`` of the reference pressure.
    """
    th, p = np.asarray(theta_deg, float), np.asarray(p_Pa, float)
    cands = []
    intake = None
    if p_intake_Pa is not None and th.min() <= theta_ref_deg - 2 and th.max() >= theta_ref_deg + 2:
        intake = peg_to_intake(th, p, p_intake_Pa, theta_ref_deg=theta_ref_deg)
        cands.append(intake)
    poly = None
    if geometry is not None and th.min() <= compression_window_deg[0] and th.max() >= compression_window_deg[1]:
        poly = peg_polytropic(th, p, geometry, window_deg=compression_window_deg, n=n)
        cands.append(poly)
    if not cands:
        raise JturboError("cannot peg the trace: it covers neither intake BDC (with a known intake pressure) "
                          f"nor the compression window {compression_window_deg[0]:g}...{compression_window_deg[1]:g} deg "
                          "(with a known geometry)")
    applied = intake if intake is not None else poly
    ref = applied.reference_Pa if applied.reference_Pa is not None else float(
        np.mean(p[(th >= compression_window_deg[0]) & (th <= compression_window_deg[0] + 5)]) + applied.offset_Pa)
    threshold = max(PEGGING_ABS_TOL_PA, PEGGING_REL_TOL * abs(ref))
    detected = abs(applied.offset_Pa) > threshold
    msg = _check_message(bool(detected), applied, cands, threshold)
    return PeggingCheck(bool(detected), applied, tuple(cands), msg, float(threshold))


def describe(r: PeggingResult) -> str:
    """One pegging estimate in words, e.g. ``"polytropic (n = 1.35 on -100...-60 deg) -0.001 bar"``."""
    if r.method == "intake_bdc":
        how = f"intake BDC (intake pressure {r.reference_Pa / 1e5:.3f} bar)"
    else:
        lo, hi = r.window_deg if r.window_deg is not None else (float("nan"), float("nan"))
        how = (f"polytropic ({'estimated ' if r.method == 'polytropic_n_estimated' else ''}n = "
               f"{r.polytropic_n:.3g} on {lo:g}...{hi:g} deg)")
    return f"{how} {r.offset_Pa / 1e5:+.3f} bar"


def _check_message(detected: bool, applied: PeggingResult, cands, threshold_Pa: float) -> str:
    others = [describe(c) for c in cands if c is not applied]
    tail = f" (other estimate: {'; '.join(others)})" if others else ""
    if detected:
        return (f"pegging offset detected and corrected: {describe(applied)} added to the measured pressure "
                f"(above the significance threshold {threshold_Pa / 1e5:.3f} bar){tail}")
    return (f"no significant pegging offset: the pegging check's estimate {describe(applied)} is below the "
            f"significance threshold {threshold_Pa / 1e5:.3f} bar, so the trace is analysed as measured{tail}")


def tdc_offset_symmetry(theta_deg, p_Pa, *, band_deg=(2.0, 30.0), search_deg=5.0,
                        loss_angle_deg: float = 0.0) -> float:
    """TDC offset delta [deg] of a motored trace from its compression/expansion symmetry.

    Minimises ``J(d) = sum_phi (p(d + phi) - p(d - phi))^2`` (linear interpolation) over
    ``|d| <= search_deg`` for phi in ``band_deg``; returns ``d + loss_angle_deg`` so that the true TDC
    lies at measured angle delta (theta_true = theta_meas - delta).
    """
    th, p = np.asarray(theta_deg, float), np.asarray(p_Pa, float)
    step = float(np.median(np.diff(th)))
    phi = np.arange(band_deg[0], band_deg[1] + 1e-9, step)
    if th.min() > -band_deg[1] - search_deg or th.max() < band_deg[1] + search_deg:
        raise TraceValidationError("trace does not cover the symmetry band around TDC", column="crank_angle",
                                   expected=f"samples from {-band_deg[1] - search_deg} to {band_deg[1] + search_deg} deg")

    def J(d):
        return float(np.sum((np.interp(d + phi, th, p) - np.interp(d - phi, th, p)) ** 2))

    grid = np.arange(-search_deg, search_deg + 1e-9, step / 4)
    k = int(np.argmin([J(g) for g in grid]))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    gr = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(50):
        c, d = b - gr * (b - a), a + gr * (b - a)
        if J(c) < J(d):
            b = d
        else:
            a = c
    return 0.5 * (a + b) + float(loss_angle_deg)
