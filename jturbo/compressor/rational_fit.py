"""Joint fit of the rational flow form (spec (2.40)–(2.41), Moraal M27/M29) on all points of a map.

Used by the ``canova`` and ``jensen_kristensen`` families (their flow models are the same equation).
The residual is the relative error of the predicted variable: pressure ratio for Model II,
``Pi_pred/Pi - 1``; corrected flow for Model I, ``m_pred/m - 1``. The solver works on
``z = {"k1": [k11, k12], "k2": [k21, k22], "k3": [s, g]}`` where (s, g) give k3 through the pole
constraint of :func:`jturbo.compressor.rational_flow.k3_from_internal` (pole right of every mapped
point and k3 > 0 on the whole extrapolation range). The initial guess is the linear
(Sanathanan–Koerner re-weighted) solution of (2.40) multiplied out.
"""

from __future__ import annotations

import jax
import numpy as np

from jturbo.compressor import _greybox as gb
from jturbo.compressor import rational_flow as rf
from jturbo.compressor import scales as sc
from jturbo.maps import CompressorMap


def to_physical(z: dict, ctx: dict) -> dict:
    k3 = rf.k3_from_internal(z["k3"][0], z["k3"][1], ctx["anchors"])
    return {"k1": z["k1"], "k2": z["k2"], "k3": k3}


def residual_model2(z, data):
    """Relative pressure-ratio error of Model II at every (padded) point."""
    flow = to_physical(z, data["ctx"])
    pred = jax.vmap(rf.pressure_ratio, in_axes=(None, None, 0, 0))(
        flow, data["scales"], data["speed"], data["mass_flow"])
    return pred / data["pressure_ratio"] - 1.0


def residual_model1(z, data):
    """Relative corrected-flow error of Model I at every (padded) point."""
    flow = to_physical(z, data["ctx"])
    pred = jax.vmap(rf.mass_flow, in_axes=(None, None, 0, 0))(
        flow, data["scales"], data["speed"], data["pressure_ratio"])
    return pred / data["mass_flow"] - 1.0


RESIDUALS = {"II": residual_model2, "I": residual_model1}


def anchors_for(m: CompressorMap, scales, fit_margin: float, mach_extrap: float) -> tuple[dict, gb.LineTable]:
    lines = gb.line_table(m, scales)
    ma_ext = gb.mach_extrap(lines.mach, mach_extrap)
    return rf.pole_anchors(lines.mach, lines.phi_max, ma_ext, fit_margin), lines


def initial_flow(m: CompressorMap, scales) -> dict:
    """Physical initial (k1, k2, k3) from the linear solution of (2.40)–(2.41) on all points."""
    g = gb.point_groups(m, scales)
    k = rf.algebraic_init(g["phi"], g["psi"], g["mach"])
    return {"k1": k[0], "k2": k[1], "k3": k[2]}


def internal_from_physical(flow: dict, anchors: dict) -> dict:
    s, gg = rf.internal_from_k3(flow["k3"], anchors)
    return {"k1": np.asarray(flow["k1"], float), "k2": np.asarray(flow["k2"], float),
            "k3": np.asarray([s, gg], float)}


def fit_flow(m: CompressorMap, scales, direction: str, *, fit_margin: float, mach_extrap: float,
             max_steps: int, flow0: dict | None = None, **lsq) -> tuple[gb.Solved, dict, gb.LineTable]:
    """Joint least-squares fit of the six k_ij; returns (solve, anchors, line table)."""
    anchors, lines = anchors_for(m, scales, fit_margin, mach_extrap)
    flow0 = initial_flow(m, scales) if flow0 is None else flow0
    z0 = internal_from_physical(flow0, anchors)
    pts = gb.padded_points(m)
    data = {"ctx": {"anchors": anchors}, "scales": scales, "speed": pts["speed"],
            "mass_flow": pts["mass_flow"], "pressure_ratio": pts["pressure_ratio"]}
    solved = gb.solve(RESIDUALS[direction], to_physical, z0, data, pts["weight"], max_steps=max_steps, **lsq)
    return solved, anchors, lines


def _np_coefficients(flow: dict, ma):
    return [np.asarray(flow[k][0], float) + np.asarray(flow[k][1], float) * np.asarray(ma, float)
            for k in ("k1", "k2", "k3")]


def pole_notes(flow: dict, scales, lines: gb.LineTable, mach_ext: float, family: str) -> list[str]:
    """Plain-text remarks: where the pole limits the valid range, and where Model I has no branch."""
    notes = []
    k1, k2, k3 = _np_coefficients(flow, lines.mach)
    gap = k3 / lines.phi_max - 1.0
    tight = [f"{s:.6g} (pole {100 * gp:.1f} % above the last mapped flow)"
             for s, gp in zip(lines.speed, gap) if gp < 0.05]
    # pole-limited: the zero-head flow -k1/k2 lies beyond the start of the pole guard (rational_flow.flow_limits)
    guard_start = k3 - (rf.POLE_MARGIN + rf.POLE_WINDOW) * np.abs(k3)
    with np.errstate(divide="ignore", invalid="ignore"):
        limited = np.where(k2 < 0, -k1 / np.where(k2 < 0, k2, -1.0) >= guard_start, k1 > 0)
    if tight:
        notes.append(f"{family}: the pole Phi = k3 lies within 5 % of the mapped flow on speed line(s) "
                     + ", ".join(tight) + "; the model is only valid left of it")
    if np.any(limited):
        notes.append(f"{family}: on speed line(s) " + ", ".join(f"{s:.6g}" for s in lines.speed[limited])
                     + " the valid range ends at the pole guard before pressure ratio 1 is reached")
    grid = np.linspace(0.0, mach_ext, 201)
    k1g, k2g, k3g = _np_coefficients(flow, grid)
    a = -(k1g + k2g * k3g)
    if np.any(a <= 0):
        bad = grid[a <= 0]
        notes.append(f"{family}: A = -(k1 + k2 k3) <= 0 for Ma in [{bad.min():.3g}, {bad.max():.3g}]: there "
                     "the speed lines rise with flow (no monotone branch; Model I is not valid)")
    if np.any(k3g <= 0):
        notes.append(f"{family}: k3 <= 0 for some Ma in [0, {mach_ext:.3g}]: no valid flow range there")
    return notes


class RationalFlowFamily:
    """Mixin of the families whose flow model is the rational form (2.40)-(2.41) (``canova``,
    ``jensen_kristensen``): predictions delegate to :mod:`jturbo.compressor.rational_flow`, the initial
    flow parameters and the flow stage of the fit are those of this module. The family provides the
    fields ``fit_margin``, ``mach_extrap`` and ``max_steps``; put the mixin first among the bases."""

    def pressure_ratio(self, params, scales, speed, mass_flow):
        return rf.pressure_ratio(params["flow"], scales, speed, mass_flow)

    def mass_flow(self, params, scales, speed, pressure_ratio):
        return rf.mass_flow(params["flow"], scales, speed, pressure_ratio)

    def flow_limits(self, params, scales, speed):
        return rf.flow_limits(params["flow"], scales, speed)

    def initial_flow_params(self, m: CompressorMap, scales) -> tuple[dict, gb.LineTable]:
        """(physical initial flow parameters consistent with the pole constraint, line table)."""
        anchors, lines = anchors_for(m, scales, self.fit_margin, self.mach_extrap)
        flow = to_physical(internal_from_physical(initial_flow(m, scales), anchors), {"anchors": anchors})
        return flow, lines

    def fit_flow_stage(self, m: CompressorMap, direction: str, options: dict):
        """The common first part of ``fit``: (direction, max_steps, scales, nominal, flow solve, line table).
        ``options`` loses ``max_steps``; the rest goes to the least-squares solve."""
        direction = self.check_direction(direction)
        max_steps = int(options.pop("max_steps", self.max_steps))
        scales, nominal = sc.scales_for(m)
        flow_fit, _, lines = fit_flow(m, scales, direction, fit_margin=self.fit_margin,
                                      mach_extrap=self.mach_extrap, max_steps=max_steps, **options)
        return direction, max_steps, scales, nominal, flow_fit, lines
