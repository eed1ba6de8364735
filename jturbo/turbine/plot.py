"""Plots of fitted turbine families: the measured map with fitted and extrapolated curves (spec 08 §8.4).

:func:`plot_turbine_fit` draws the measured map (:func:`jturbo.plot.plot_turbine_map`: flow and
efficiency vs expansion ratio, colour = speed, line style = vane position), then for every measured
speed line the fitted curve over the line's measured expansion-ratio range (solid, in the vane position's
line style) and its extension down to ``beta_min`` (1.05) or the zero-flow ratio beta_0(N), whichever is
larger (the reverse-flow branch below beta_0 is not drawn), and up to ``ratio_extent`` x the largest
mapped ratio (dashed, "extrapolated"),
and extrapolated speed lines at ``speed_fractions`` of the lowest mapped speed (default 10 % and 50 %;
dashed, grey) for every vane position. :func:`plot_efficiency_vs_uc` draws efficiency against the
blade-speed ratio U/C (2.45), measured and fitted. Curves are drawn with
:func:`jturbo.plot.plot_speed_lines`, so every curve carries its speed as the Line2D attribute ``speed``.
This module reads and writes no files (save with :func:`jturbo.plot.save_figure`).
"""

from __future__ import annotations

from typing import Sequence

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.lines import Line2D

from jturbo import plot as jplot
from jturbo.maps import TurbineMap
from jturbo.turbine.base import TurbineFit
from jturbo.turbine.scales import map_vanes

EXTRAPOLATED_COLOR = "0.45"


def _colour_fn(m: TurbineMap):
    speeds = np.asarray(m.line_speeds, float)
    cm = matplotlib.colormaps[jplot.TURBINE_CMAP]
    hi = speeds.max() if speeds.max() > speeds.min() else speeds.min() + 1
    norm = Normalize(speeds.min(), hi)
    return lambda s: cm(0.08 + 0.8 * float(np.clip(norm(s), 0.0, 1.0)))


def _vane_style(m: TurbineMap, v: float) -> str:
    vanes = np.asarray(m.vane_positions)
    k = int(np.argmin(np.abs(vanes - v)))
    return jplot.VANE_STYLES[k % len(jplot.VANE_STYLES)]


def _segments(b: np.ndarray, lo: float, hi: float):
    """Masks of the fitted (inside [lo, hi]) and the two extrapolated parts of a curve over b (sharing ends)."""
    inside = (b >= lo) & (b <= hi)
    below, above = b <= lo, b >= hi
    return inside, below, above


def plot_turbine_fit(fit: TurbineFit, m: TurbineMap, axes: Sequence[Axes] | None = None, *,
                     speed_fractions: Sequence[float] = (0.1, 0.5), beta_min: float = 1.05,
                     ratio_extent: float = 1.25, n: int = 120, title: str | None = None,
                     legend: bool = True) -> tuple[Axes, Axes]:
    """Measured map, fitted curves and extrapolated curves (module docstring). Returns ``(ax_flow, ax_eff)``."""
    if not isinstance(m, TurbineMap):
        raise TypeError(f"plot_turbine_fit: expected a TurbineMap, got {type(m).__name__}")
    ttl = title if title is not None else f"{m.meta.name or 'turbine map'} — {fit.family.name}"
    ax_f, ax_e = jplot.plot_turbine_map(m, axes, legend=legend, title=ttl)
    colour = _colour_fn(m)
    unit = m.meta.speed_unit
    b_hi = ratio_extent * float(np.max(m.expansion_ratio))
    beta = np.linspace(beta_min, b_hi, n)
    v_pts = map_vanes(m)
    ratio = np.asarray(m.expansion_ratio)
    for i in range(m.n_lines):
        idx = m.line_points(i)
        s, v = float(m.line_speeds[i]), float(v_pts[idx[0]])
        lo, hi = float(ratio[idx].min()), float(ratio[idx].max())
        start = max(beta_min, float(fit.zero_flow_ratio(s, v)[0]))  # the reverse-flow branch is not drawn
        b = np.unique(np.concatenate([beta[beta > start], [start, lo, hi]]))
        b = b[(b >= start) & (b <= b_hi)]
        q = fit.predict_mass_flow(np.full_like(b, s), b, np.full_like(b, v))
        e = fit.predict_efficiency(np.full_like(b, s), b, np.full_like(b, v)) if fit.has_efficiency else None
        inside, below, above = _segments(b, lo, hi)
        for mask, extra in ((inside, False), (below, True), (above, True)):
            if mask.sum() < 2:
                continue
            # fitted: the vane position's line style; extrapolated: dashed (plot_speed_lines' convention)
            style = dict(color=colour(s), linewidth=1.3, marker="None", zorder=3)
            if not extra:
                style["linestyle"] = _vane_style(m, v)
            jplot.plot_speed_lines(ax_f, [(s, b[mask], q[mask])], unit=unit, style=style, extrapolated=extra,
                                   label=False)
            if e is not None:
                jplot.plot_speed_lines(ax_e, [(s, b[mask], e[mask])], unit=unit, style=style, extrapolated=extra,
                                       label=False)
    lowest = float(np.min(m.line_speeds))
    for frac in speed_fractions:
        s = frac * lowest
        for v in np.asarray(m.vane_positions, float):
            q = fit.predict_mass_flow(np.full_like(beta, s), beta, np.full_like(beta, v))
            style = dict(color=EXTRAPOLATED_COLOR, marker="None", zorder=3)
            jplot.plot_speed_lines(ax_f, [(s, beta, q)], unit=unit, style=style, extrapolated=True, label=False)
            if fit.has_efficiency:
                e = fit.predict_efficiency(np.full_like(beta, s), beta, np.full_like(beta, v))
                jplot.plot_speed_lines(ax_e, [(s, beta, e)], unit=unit, style=style, extrapolated=True, label=False)
    if legend:
        old = ax_f.get_legend()  # the vane-position legend of a VGT map: merged into one legend
        handles = list(old.legend_handles) if old is not None else []
        for h, t in zip(handles, [t.get_text() for t in old.get_texts()] if old is not None else []):
            h.set_label(f"vane {t}")
        labels = ", ".join(jplot.speed_label(f * lowest, unit) for f in speed_fractions)
        handles += [Line2D([], [], color="0.2", linewidth=1.3, label=f"{fit.family.name} fit"),
                    Line2D([], [], color="0.2", linewidth=1.2, linestyle="--", alpha=0.6,
                           label="fit, extrapolated (to zero flow or beta_min)"),
                    Line2D([], [], color=EXTRAPOLATED_COLOR, linestyle="--", alpha=0.6,
                           label=f"extrapolated speed lines ({labels})")]
        ax_f.legend(handles=handles, loc="lower right", fontsize=7, framealpha=0.9)
    ax_f.relim()
    ax_f.autoscale_view()
    return ax_f, ax_e


def plot_efficiency_vs_uc(fit: TurbineFit, m: TurbineMap, ax: Axes | None = None, *, n: int = 80,
                          title: str | None = None) -> Axes:
    """Efficiency vs blade-speed ratio U/C: measured points and the fitted curve of each speed line."""
    if not fit.has_efficiency:
        raise ValueError(f"plot_efficiency_vs_uc: this '{fit.family.name}' fit has no efficiency model")
    if m.efficiency is None:
        raise ValueError("plot_efficiency_vs_uc: the map has no efficiency")
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6.5, 4.8), layout="constrained")
    colour = _colour_fn(m)
    unit = m.meta.speed_unit
    v_pts = map_vanes(m)
    eff = np.asarray(m.efficiency)
    for i in range(m.n_lines):
        idx = m.line_points(i)
        idx = idx[eff[idx] > 0]
        if idx.size == 0:
            continue
        s, v = float(m.line_speeds[i]), float(v_pts[idx[0]])
        uc = fit.predict_blade_speed_ratio(np.full(idx.size, s), np.asarray(m.expansion_ratio)[idx])
        ax.plot(uc, eff[idx], linestyle="none", marker="o", markersize=3.2, color=colour(s))
        b = np.linspace(float(np.min(m.expansion_ratio[idx])), float(np.max(m.expansion_ratio[idx])), n)
        x = fit.predict_blade_speed_ratio(np.full_like(b, s), b)
        e = fit.predict_efficiency(np.full_like(b, s), b, np.full_like(b, v))
        jplot.plot_speed_lines(ax, [(s, x, e)], unit=unit,
                               style=dict(color=colour(s), linestyle=_vane_style(m, v), marker="None"), label=True)
    ax.set_xlabel("blade-speed ratio U/C [-]" + (" (nominal scale)" if fit.nominal else ""))
    ax.set_ylabel(jplot.axis_label("efficiency", m))
    ax.set_title(title if title is not None else f"{fit.family.name}: efficiency vs U/C", fontsize=9)
    ax.grid(True, color="0.85", linewidth=0.6)
    ax.legend(fontsize=6.5, ncols=2)
    return ax
