"""Turbine sanity scores of spec 03 §3.6 (spec 08 §8.3) as numbers, on a grid outside the map.

The grid: speeds 10 %, 30 % and 60 % of the lowest mapped speed plus every mapped line speed; vane
positions measured and midway (VGT); expansion ratios from ``beta_min`` (1.05) to ``ratio_extent`` x the
largest mapped one (default 1.0: the extrapolation is downwards, to low speed and low expansion ratio;
e.g. 1.25 also scores the extension beyond the map), ``n_ratio`` points. ``checks`` says which scores
pass their documented threshold (:data:`THRESHOLDS`):

- ``n_nonfinite``: NaN/inf among the grid's flows, slopes, efficiencies and zero-flow ratios (0).
- ``beta0_low_speed``: max |beta_0 - 1| at 10 % of the lowest mapped speed, beta_0 the family's zero-flow
  expansion ratio (flow -> 0 as beta -> beta_0, and beta_0 ~ 1 at low speed; <= 0.02).
- ``zero_flow_at_beta0``: max |m(N, beta_0(N))| / m_ref over the grid speeds and vanes (<= 1e-6).
  Reported, not checked: ``flow_at_beta1_low_speed``, |m(beta = 1)| / m_ref at 10 % speed (the flow
  rises like sqrt(beta - beta_0), so a small beta_0 offset gives a visible flow there).
- ``frac_lines_nonmonotone``: fraction of grid lines (speed, vane) along which the flow falls with
  expansion ratio (d m / d beta < -1e-9 m_ref, by automatic differentiation, on the fine C1 grid; 0);
  ``worst_slope``: the most negative (beta/m) dm/dbeta there (>= 0 when monotone).
- ``choke_slope``: largest (beta/m) dm/dbeta over the last 10 % of the lines of forward flow: a flow that
  saturates toward choke grows much more slowly than proportionally to beta (<= 0.5; an area growing
  linearly in beta gives ~1).
- ``frac_nonmonotone_vane`` (VGT only, else None): fraction of grid (speed, beta) pairs with forward flow
  where the flow falls between successive vane positions (jturbo's convention: 1 = open; 0). Below
  beta_0 the flow is reverse and grows in magnitude with the area: not counted.
- ``frac_eff_outside``: fraction of grid efficiencies outside [0, 1] (beyond 1e-12) or not finite (0);
  ``frac_eff_implausible``: above 0.95 (no turbine reaches it; 0); reported: ``frac_eff_zero`` (below
  1e-3: the guard's floor where the model's parabola is far below zero, e.g. U/C -> 0).
- ``peak_uc``: U/C at the efficiency maximum of every mapped-speed grid line (median, min, max; median in
  [0.5, 0.8], "near 0.6–0.7"); a peak at a grid end is counted where it is.
- ``c1_ratio_flow`` / ``c1_ratio_eff``: C1 check by refinement on exact slopes (automatic
  differentiation) on a fine grid of ``n_fine`` points per line: the largest change of the slope between
  neighbouring fine points, J(h), and between every second point, J(2h). A continuous slope with a bounded
  second derivative gives J(2h) / J(h) ~ 2; a jump in the slope gives ~1. The score is the smallest ratio
  over the lines (>= 1.5; a line whose J(h) is below 1e-9 of its largest slope counts as inf). Two
  designed smooth features are narrower than the grid can resolve and are left out of this check (they
  are C1 by construction, and the flow function's C1 property is tested by finite differences in the
  tests): within 0.05 of beta_0 (the 0.01-wide regularisation band of the flow function and the
  sqrt-like rise after it) and where the efficiency is within 0.05 of 0 or 1 (the (0, 1) guard).
"""

from __future__ import annotations

import numpy as np

from jturbo.maps import TurbineMap
from jturbo.turbine.base import TurbineFit

LOW_SPEED_FRACTIONS = (0.1, 0.3, 0.6)
THRESHOLDS = {"beta0_low_speed": 0.02, "zero_flow_at_beta0": 1e-6, "choke_slope": 0.5, "peak_uc": (0.5, 0.8),
              "c1_ratio": 1.5, "eff_implausible": 0.95}
MONOTONE_TOL = 1e-9
N_FINE = 801
#: the C1 refinement check skips |beta - beta_0| < this (the 0.01-wide regularisation band and the
#: sqrt-like rise after it are C1 by construction but need a finer grid) ...
C1_ZERO_FLOW_MARGIN = 0.05
#: ... and efficiencies within this of 0 or 1 (where the smooth (0, 1) guard of width 0.005 bends)
C1_GUARD_MARGIN = 0.05


def sanity_grid(fit: TurbineFit, m: TurbineMap, *, beta_min: float = 1.05, ratio_extent: float = 1.0,
                n_ratio: int = 41, n_fine: int = N_FINE) -> dict:
    """Speeds, vanes and expansion ratios (coarse and fine) of the sanity grid (module docstring)."""
    lowest = float(np.min(m.line_speeds))
    mapped = np.unique(np.round(np.asarray(m.line_speeds, float), 6))
    speeds = np.concatenate([[f * lowest for f in LOW_SPEED_FRACTIONS], mapped])
    vanes = np.asarray(fit.scales.vanes, float)
    if vanes.size > 1:
        vanes = np.unique(np.concatenate([vanes, 0.5 * (vanes[1:] + vanes[:-1])]))
    beta_max = ratio_extent * float(np.max(m.expansion_ratio))
    if not beta_max > beta_min:
        raise ValueError(f"sanity grid: the largest expansion ratio {beta_max:g} does not exceed beta_min {beta_min:g}")
    if n_fine % 2 == 0:
        n_fine += 1
    return {"speeds": speeds, "n_low": len(LOW_SPEED_FRACTIONS), "vanes": vanes,
            "ratios": np.linspace(beta_min, beta_max, n_ratio), "fine": np.linspace(beta_min, beta_max, n_fine)}


def _c1_ratio(slopes: np.ndarray, keep: np.ndarray) -> float:
    """Smallest J(2h)/J(h) over lines (slopes (L, n) on a uniform grid, n odd), using only the 2h intervals
    whose three points all have ``keep`` (L, n); see module docstring."""
    k2 = keep[:, :-2:2] & keep[:, 1:-1:2] & keep[:, 2::2]  # (L, (n-1)/2) 2h intervals
    d1 = np.abs(np.diff(slopes, axis=-1))  # h intervals
    d1 = np.maximum(d1[:, 0::2], d1[:, 1::2])  # the two h intervals inside each 2h interval
    d2 = np.abs(np.diff(slopes[:, ::2], axis=-1))
    scale = np.max(np.abs(slopes), axis=-1)
    j_h = np.max(np.where(k2, d1, 0.0), axis=-1)
    j_2h = np.max(np.where(k2, d2, 0.0), axis=-1)
    tiny = j_h <= 1e-9 * np.maximum(scale, 1e-300)
    ratio = np.where(tiny, np.inf, j_2h / np.where(tiny, 1.0, j_h))
    return float(np.min(ratio))


def turbine_sanity(fit: TurbineFit, m: TurbineMap, *, beta_min: float = 1.05, ratio_extent: float = 1.0,
                   n_ratio: int = 41, n_fine: int = N_FINE) -> dict:
    """The sanity scores of a fitted turbine family (module docstring).

    Returns ``{"scores", "checks", "grid", "family", "map"}``; :func:`failed_checks` lists failures.
    """
    g = sanity_grid(fit, m, beta_min=beta_min, ratio_extent=ratio_extent, n_ratio=n_ratio, n_fine=n_fine)
    ref = float(fit.scales.flow_ref)
    speeds, vanes, beta, fine = g["speeds"], g["vanes"], g["ratios"], g["fine"]
    S, V, B = np.meshgrid(speeds, vanes, beta, indexing="ij")  # (ns, nv, nb)
    Sf, Vf, Bf = np.meshgrid(speeds, vanes, fine, indexing="ij")
    flow = fit.predict_mass_flow(S, B, V)
    flow_f = fit.predict_mass_flow(Sf, Bf, Vf)
    slope_f = fit.predict_slope("mass_flow", Sf, Bf, Vf)
    eff = fit.predict_efficiency(S, B, V) if fit.has_efficiency else None
    Ss, Vs = np.meshgrid(speeds, vanes, indexing="ij")
    b0 = fit.zero_flow_ratio(Ss.ravel(), Vs.ravel()).reshape(Ss.shape)
    q_b0 = fit.predict_mass_flow(Ss, np.where(np.isfinite(b0), b0, 1.0), Vs)
    q1 = fit.predict_mass_flow(Ss[0], np.ones(vanes.shape), Vs[0])
    arrays = [flow, flow_f, slope_f, b0, q_b0, q1] + ([eff] if eff is not None else [])
    n_nonfinite = int(sum(np.sum(~np.isfinite(a)) for a in arrays))
    scores = {"n_nonfinite": n_nonfinite,
              "beta0_low_speed": float(np.max(np.abs(b0[0] - 1.0))),
              "zero_flow_at_beta0": float(np.max(np.abs(np.where(np.isfinite(b0), q_b0, np.inf))) / ref),
              "flow_at_beta1_low_speed": float(np.max(np.abs(q1)) / ref)}
    lines_slope = slope_f.reshape(-1, fine.size)
    lines_flow = flow_f.reshape(-1, fine.size)
    scores["frac_lines_nonmonotone"] = float(np.mean(np.any(lines_slope < -MONOTONE_TOL * ref, axis=-1)))
    rel = lines_slope * fine / np.maximum(np.abs(lines_flow), 1e-12 * ref)
    scores["worst_slope"] = float(np.min(rel))
    tail = fine >= fine[-1] - 0.1 * (fine[-1] - fine[0])
    fwd_tail = np.all(lines_flow[:, tail] > 0, axis=-1)
    scores["choke_slope"] = float(np.max(rel[fwd_tail][:, tail])) if np.any(fwd_tail) else None
    if vanes.size > 1:
        dv = np.diff(flow, axis=1)
        forward = (flow[:, 1:] >= 0) & (flow[:, :-1] >= 0)
        scores["frac_nonmonotone_vane"] = float(np.sum((dv < -MONOTONE_TOL * ref) & forward) / max(np.sum(forward), 1))
    else:
        scores["frac_nonmonotone_vane"] = None
    if eff is not None:
        scores["frac_eff_outside"] = float(np.mean((eff < -1e-12) | (eff > 1.0 + 1e-12) | ~np.isfinite(eff)))
        scores["frac_eff_implausible"] = float(np.mean(eff > THRESHOLDS["eff_implausible"]))
        scores["frac_eff_zero"] = float(np.mean(eff < 1e-3))
        n_low = g["n_low"]
        uc = fit.predict_blade_speed_ratio(S[n_low:], B[n_low:])
        k = np.argmax(eff[n_low:], axis=-1)
        peak = np.take_along_axis(uc, k[..., None], axis=-1)[..., 0]
        scores["peak_uc"] = {"median": float(np.median(peak)), "min": float(np.min(peak)), "max": float(np.max(peak))}
        eff_slope = fit.predict_slope("efficiency", Sf, Bf, Vf)
        eff_f = fit.predict_efficiency(Sf, Bf, Vf)
        n_nonfinite += int(np.sum(~np.isfinite(eff_slope)) + np.sum(~np.isfinite(eff_f)))
        scores["n_nonfinite"] = n_nonfinite
        unguarded = (eff_f > C1_GUARD_MARGIN) & (eff_f < 1.0 - C1_GUARD_MARGIN)
        scores["c1_ratio_eff"] = _c1_ratio(eff_slope.reshape(-1, fine.size), unguarded.reshape(-1, fine.size))
    else:
        scores.update(frac_eff_outside=None, frac_eff_implausible=None, frac_eff_zero=None, peak_uc=None,
                      c1_ratio_eff=None)
    away = np.abs(Bf - np.where(np.isfinite(b0), b0, -np.inf)[..., None]) >= C1_ZERO_FLOW_MARGIN
    scores["c1_ratio_flow"] = _c1_ratio(lines_slope, away.reshape(-1, fine.size))
    checks = {
        "finite": scores["n_nonfinite"] == 0,
        "beta0_low_speed": scores["beta0_low_speed"] <= THRESHOLDS["beta0_low_speed"],
        "zero_flow_at_beta0": scores["zero_flow_at_beta0"] <= THRESHOLDS["zero_flow_at_beta0"],
        "monotone_ratio": scores["frac_lines_nonmonotone"] == 0.0,
        "choke_saturation": scores["choke_slope"] is not None and scores["choke_slope"] <= THRESHOLDS["choke_slope"],
        "monotone_vane": scores["frac_nonmonotone_vane"] in (None, 0.0),
        "efficiency_in_unit": scores["frac_eff_outside"] in (None, 0.0),
        "efficiency_plausible": scores["frac_eff_implausible"] in (None, 0.0),
        "peak_uc": (scores["peak_uc"] is None
                    or THRESHOLDS["peak_uc"][0] <= scores["peak_uc"]["median"] <= THRESHOLDS["peak_uc"][1]),
        "c1_flow": scores["c1_ratio_flow"] >= THRESHOLDS["c1_ratio"],
        "c1_eff": scores["c1_ratio_eff"] is None or scores["c1_ratio_eff"] >= THRESHOLDS["c1_ratio"],
    }
    return {"scores": scores, "checks": checks, "grid": g, "family": fit.family.name, "map": m.meta.name}


def failed_checks(report: dict) -> list[str]:
    """Names of the checks a :func:`turbine_sanity` report fails."""
    return [k for k, ok in report["checks"].items() if not ok]
