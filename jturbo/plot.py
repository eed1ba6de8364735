"""Map plots a turbo engineer expects (spec 01 §1.1, spec 08 §8.4).

Compressor map: pressure ratio vs corrected flow, measured points per speed line (joined, in order
along the line), each line labelled with its speed, efficiency islands, surge line (low-flow end of
each line, dashed) and choke ends (high-flow end of each line; on a vertical choke segment the
lowest-ratio point, not the one with the largest flow). Turbine map: flow (parameter) vs expansion
ratio and efficiency vs expansion ratio, per speed line and per vane position. Every speed-line
Line2D carries its speed as the attribute ``speed``.

Efficiency islands are interpolated on the map's own curvilinear grid, not on a triangulation of the
scattered points: every speed line is parametrised from its surge end (s = 0) to its choke end (s = 1),
by its beta/R-line value where the map has one and by normalised arc length otherwise; flow, pressure
ratio and efficiency are interpolated along each line at common s values (flow and ratio piecewise
linearly, i.e. exactly along the drawn line; efficiency by PCHIP, which does not overshoot the data),
then between neighbouring lines at fixed s (flow and ratio linearly, so the boundary of the grid *is*
the drawn surge line, the drawn choke line and the lowest and highest speed lines; efficiency by PCHIP
in speed). The contours therefore never leak outside the measured envelope and never cross a region
that has no data on both sides.

All functions draw on a given :class:`matplotlib.axes.Axes` and return it; they only create a figure
(``pyplot.subplots``) when no axes are passed, and never call ``show`` or touch other pyplot state, so
they work under the non-interactive Agg backend. This module reads no files (see :mod:`jturbo.io`).
"""

from __future__ import annotations

import math
import os
import textwrap
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, PathPatch
from matplotlib.path import Path as MplPath
from matplotlib.ticker import MaxNLocator

from jturbo.errors import JturboError
from jturbo.maps import AbstractMap, CompressorMap, TurbineMap, group_speed_lines

__all__ = [
    "plot_map",
    "plot_compressor_map",
    "plot_turbine_map",
    "plot_speed_lines",
    "label_speed_lines",
    "plot_efficiency_contours",
    "efficiency_grid",
    "shade_extrapolated_region",
    "measured_envelope",
    "speed_label",
    "axis_label",
    "save_figure",
]

#: style of measured speed lines (markers joined by thin lines)
MEASURED_STYLE = dict(color="0.1", linewidth=1.1, marker="o", markersize=3.2, zorder=4)
#: style of fitted or extrapolated curves (extrapolated ones are further dashed and lightened)
CURVE_STYLE = dict(color="tab:blue", linewidth=1.4, zorder=4)
SURGE_STYLE = dict(color="tab:red", linestyle="--", linewidth=1.4, marker="o", markersize=4,
                   markerfacecolor="none", zorder=5)
CHOKE_STYLE = dict(color="tab:blue", linestyle=":", linewidth=1.4, marker="s", markersize=4,
                   markerfacecolor="none", zorder=5)
EFFICIENCY_CMAP = "RdYlBu_r"
EFFICIENCY_ALPHA = 0.5
TURBINE_CMAP = "viridis"
VANE_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)))
VANE_MARKERS = ("o", "s", "^", "D", "v", "P")
TITLE_WIDTH = 80
#: smallest y span of a turbine flow axis, relative to the mean flow
MIN_FLOW_SPAN = 0.05


# ------------------------------------------------------------------------------------------------
# labels
# ------------------------------------------------------------------------------------------------
def speed_label(speed: float, unit: str, *, digits: int | None = None) -> str:
    """Text label of a speed line.

    ``unit`` is a map's ``meta.speed_unit``: ``"rpm"`` gives ``"50.4 krpm"`` (``"850 rpm"`` below
    1000 rpm), ``"rel"`` (1.0 = design) gives ``"N=0.75"``, ``"pct"`` gives ``"60 %"`` and
    ``"as_given"`` gives ``"N=…"`` with 4 significant digits. ``digits`` forces the number of decimals
    (of krpm, of the relative speed, of the percentage).
    """
    speed = float(speed)
    if not math.isfinite(speed):
        raise ValueError(f"speed_label: speed {speed!r} is not finite")
    if unit == "rpm":
        if abs(speed) >= 1000.0:
            return f"{speed / 1000.0:.{1 if digits is None else digits}f} krpm"
        return f"{speed:.{0 if digits is None else digits}f} rpm"
    if unit == "rel":
        if digits is not None:
            return f"N={speed:.{digits}f}"
        text = f"{speed:.3f}".rstrip("0")
        if len(text.split(".")[1]) < 2:
            text = f"{speed:.2f}"
        return f"N={text}"
    if unit == "pct":
        if digits is not None:
            return f"{speed:.{digits}f} %"
        return f"{speed:.4g} %"
    if unit == "as_given":
        return f"N={speed:.{digits}f}" if digits is not None else f"N={speed:.4g}"
    raise ValueError(f"speed_label: unknown speed unit {unit!r} (expected 'rpm', 'rel', 'pct' or 'as_given')")


def _unique_speed_labels(speeds: Sequence[float], unit: str, groups: Sequence | None = None) -> list[str]:
    """Default labels, with more decimals if two lines (of one group, e.g. one vane position) would
    otherwise read the same."""
    groups = np.zeros(len(speeds)) if groups is None else np.asarray(groups)

    def clash(labels):
        return any(len({t for t, g in zip(labels, groups) if g == u}) < int(np.sum(groups == u))
                   for u in np.unique(groups))

    labels = [speed_label(s, unit) for s in speeds]
    digits = {"rpm": 1, "rel": 3, "pct": 0, "as_given": 3}[unit]
    while clash(labels) and digits < 8:
        digits += 1
        labels = [speed_label(s, unit, digits=digits) for s in speeds]
    return labels


def _as_given(meta_flow_unit: str | None) -> bool:
    return meta_flow_unit is not None and "as given" in meta_flow_unit.lower()


def axis_label(column: str, m: AbstractMap | None = None) -> str:
    """Axis label with units for a canonical column name (``"mass_flow_corr_kg_s"`` ->
    ``"corrected mass flow [kg/s]"``). Columns or maps whose unit is "as given" say so instead of
    inventing a unit; a map's ``pressure_ratio``/``expansion_ratio``/``efficiency`` notes are added.
    """
    note = (lambda k: m.meta.note(k)) if m is not None else (lambda k: None)
    flow_as_given = _as_given(note("flow_unit"))
    if column == "mass_flow_corr_kg_s":
        return "corrected mass flow [map units, as given]" if flow_as_given else "corrected mass flow [kg/s]"
    if column == "mass_flow_as_given":
        return "mass flow [units as given]"
    if column == "flow_parameter_as_given":
        return "flow parameter [units as given]"
    if column == "pressure_ratio":
        extra = note("pressure_ratio")
        return "pressure ratio p02/p01" + (f", {extra}" if extra else "") + " [-]"
    if column == "expansion_ratio":
        return "expansion ratio p_in/p_out [-]"
    if column == "efficiency":
        extra = note("efficiency")
        return "efficiency" + (f", {extra}" if extra else "") + " [-]"
    if column == "speed_corr_rpm":
        return "corrected speed [rpm]"
    if column == "speed_rpm":
        return "speed [rpm]"
    if column == "speed_corr_rel":
        return "relative corrected speed [-]"
    if column == "speed_corr_pct":
        return "corrected speed [% of design]"
    if column == "speed_param_as_given":
        return "speed parameter [units as given]"
    if column == "vane_position":
        return "vane position [-]"
    return column


def _title(m: AbstractMap) -> str:
    name = m.meta.name or f"{m.kind} map"
    return "\n".join(textwrap.wrap(name, TITLE_WIDTH)) or name


# ------------------------------------------------------------------------------------------------
# geometry of a measured map
# ------------------------------------------------------------------------------------------------
def _line_order(m: AbstractMap, i: int) -> np.ndarray:
    """Indices of line ``i`` in order along the line, from its low-flow (surge) end.

    Compressor maps with a beta/R-line are ordered by beta. Otherwise points are ordered by their
    projection ``q/q_span - r/r_span`` (flow and ratio normalised by the map's ranges): it grows along
    any curve that runs from upper left (surge) to lower right (choke), including a vertical choke
    segment where measured flow wobbles a little (plain flow order would zig-zag there) and a
    slightly rising surge-side segment. Turbine lines are ordered by expansion ratio (their flow is
    often constant once choked).
    """
    idx = np.flatnonzero(np.asarray(m.line) == i)
    flow, ratio = np.asarray(m.flow), np.asarray(m.ratio)
    q, r = flow[idx], ratio[idx]
    if m.kind == "turbine":
        return idx[np.lexsort((q, r))]
    beta = getattr(m, "beta", None)
    if beta is not None:
        order = idx[np.argsort(np.asarray(beta)[idx], kind="stable")]
        t = flow[order] / _span(flow) - ratio[order] / _span(ratio)
        return order[::-1] if t[0] > t[-1] else order
    t = q / _span(flow) - r / _span(ratio)
    return idx[np.lexsort((q, t))]


def _span(a: np.ndarray) -> float:
    return float(np.ptp(a)) or 1.0


def _measured_lines(m: AbstractMap) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]:
    """(speed, flow, ratio, index) per line, ordered along each line."""
    speeds = m.line_speeds
    out = []
    for i in range(m.n_lines):
        o = _line_order(m, i)
        out.append((float(speeds[i]), np.asarray(m.flow)[o], np.asarray(m.ratio)[o], o))
    return out


def _surge_choke(m: CompressorMap) -> tuple[np.ndarray, np.ndarray]:
    """(n_lines, 2) arrays of the surge ends and choke ends, ascending speed: the first and last point
    of each line in its order along the line (see :func:`_line_order`). They are the lowest- and
    highest-flow points except on a vertical choke segment, where the choke end is the lowest-ratio
    point that ends the line."""
    lines = _measured_lines(m)
    surge = np.array([(q[0], r[0]) for _, q, r, _ in lines])
    choke = np.array([(q[-1], r[-1]) for _, q, r, _ in lines])
    return surge, choke


def measured_envelope(m: CompressorMap) -> np.ndarray:
    """Closed polygon (k, 2) of (flow, pressure ratio) around the measured region of a compressor map:
    the lowest speed line, the choke line, the highest speed line (reversed) and the surge line.

    The lines run from their surge end to their choke end (see the module docstring); the polygon is
    the boundary of the grid the efficiency islands are drawn on.
    """
    _require_compressor(m, "measured_envelope")
    lines = _measured_lines(m)
    lo, hi = lines[0], lines[-1]
    pts = [np.column_stack([lo[1], lo[2]])]
    pts.append(np.array([[q[-1], r[-1]] for _, q, r, _ in lines[1:-1]]).reshape(-1, 2))
    pts.append(np.column_stack([hi[1], hi[2]])[::-1])
    pts.append(np.array([[q[0], r[0]] for _, q, r, _ in lines[-2:0:-1]]).reshape(-1, 2))
    poly = np.vstack(pts)
    return np.vstack([poly, poly[:1]])


def _require_compressor(m, what: str):
    if not isinstance(m, CompressorMap):
        raise TypeError(f"{what}: expected a CompressorMap, got {type(m).__name__}")


# ------------------------------------------------------------------------------------------------
# efficiency field on the map's curvilinear grid
# ------------------------------------------------------------------------------------------------
def _line_parameter(m: CompressorMap, q: np.ndarray, r: np.ndarray, order: np.ndarray,
                    q_span: float, r_span: float) -> np.ndarray:
    """s in [0, 1] from the surge end to the choke end: normalised beta if the map has one, else the
    normalised arc length in axis-normalised coordinates. Strictly increasing."""
    if m.beta is not None:
        b = np.asarray(m.beta)[order]
        s = (b - b[0]) / (b[-1] - b[0]) if b[-1] != b[0] else np.linspace(0, 1, b.size)
    else:
        d = np.hypot(np.diff(q) / q_span, np.diff(r) / r_span)
        s = np.concatenate([[0.0], np.cumsum(d)])
        s = s / s[-1] if s[-1] > 0 else np.linspace(0, 1, q.size)
    # guard against repeated s (coincident points in normalised coordinates)
    eps = 1e-9
    s = np.maximum.accumulate(s + eps * np.arange(s.size))
    return (s - s[0]) / (s[-1] - s[0])


def efficiency_grid(m: CompressorMap, *, n_s: int = 81, n_between: int = 10
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flow, pressure ratio and efficiency on the map's curvilinear (speed, s) grid.

    Returns three ``(n_speed, n_cols)`` arrays (``n_speed = (n_lines - 1) * n_between + 1``; the
    columns are ``n_s`` uniform s values plus the s of every measured point); the efficiency is a
    masked array, masked where a line has no positive efficiency (e.g. the
    efficiency-0 padding points of NPSS maps at ratio <= 1). See the module docstring for the
    interpolation; rows ``0, n_between, 2 n_between, …`` lie exactly on the measured speed lines.
    Raises :class:`JturboError` when the map has no efficiency or fewer than 2 speed lines.
    """
    from scipy.interpolate import PchipInterpolator  # here: scipy.interpolate takes ~0.5 s to import

    _require_compressor(m, "efficiency_grid")
    if m.efficiency is None:
        raise JturboError(f"map {m.meta.name!r} has no efficiency column: no efficiency grid")
    if m.n_lines < 2:
        raise JturboError(f"map {m.meta.name!r} has {m.n_lines} speed line: efficiency islands need >= 2")
    flow, ratio, eff = np.asarray(m.flow), np.asarray(m.ratio), np.asarray(m.efficiency)
    q_span = float(np.ptp(flow)) or 1.0
    r_span = float(np.ptp(ratio)) or 1.0
    lines = _measured_lines(m)
    params = [_line_parameter(m, q, r, order, q_span, r_span) for _, q, r, order in lines]
    # the uniform s values plus every line's own points: each measured line (in particular the lowest
    # and highest, which bound the grid) is then reproduced exactly, not by chords that could cut
    # outside the envelope
    s_grid = np.unique(np.round(np.concatenate([np.linspace(0.0, 1.0, n_s)] + params), 12))
    n_s = s_grid.size
    speeds, Q, R, E = [], [], [], []
    for (speed, q, r, order), s in zip(lines, params):
        e = eff[order]
        Q.append(np.interp(s_grid, s, q))
        R.append(np.interp(s_grid, s, r))
        row = np.full(n_s, np.nan)
        ok = e > 0
        if ok.sum() >= 2:
            inside = (s_grid >= s[ok][0] - 1e-12) & (s_grid <= s[ok][-1] + 1e-12)
            row[inside] = PchipInterpolator(s[ok], e[ok])(np.clip(s_grid[inside], s[ok][0], s[ok][-1]))
        E.append(row)
        speeds.append(speed)
    speeds = np.array(speeds)
    Q, R, E = np.array(Q), np.array(R), np.array(E)
    n_lines = speeds.size
    # fine speed grid: n_between steps per interval, measured lines included exactly
    t = np.arange((n_lines - 1) * n_between + 1) / n_between
    k = np.minimum(t.astype(int), n_lines - 2)
    w = (t - k)[:, None]
    Qg = (1 - w) * Q[k] + w * Q[k + 1]
    Rg = (1 - w) * R[k] + w * R[k + 1]
    N = (1 - w[:, 0]) * speeds[k] + w[:, 0] * speeds[k + 1]
    Eg = np.full_like(Qg, np.nan)
    for j in range(n_s):
        col = E[:, j]
        ok = np.isfinite(col)
        both = ok[k] & ok[k + 1]
        if both.any():  # then at least two lines are finite in this column
            Eg[both, j] = PchipInterpolator(speeds[ok], col[ok])(N[both])
    return Qg, Rg, np.ma.masked_invalid(Eg)


def _efficiency_levels(e: np.ndarray, min_levels: int = 4, depth: float = 0.35) -> np.ndarray:
    """Round contour levels in ``[max(min, max - depth), max]`` of the efficiency: the coarsest step
    of 0.1, 0.05, 0.025, 0.02, 0.01, … that gives at least ``min_levels`` levels, plus half-step
    levels in the top two intervals, where the peak island is what the eye looks for. Efficiency more
    than ``depth`` below the peak (deep off-design, e.g. a fan near choke at ratio ~1) is one band."""
    hi = float(np.max(e))
    lo = max(float(np.min(e)), hi - depth)
    if not hi > lo:
        return np.array([lo])
    decade = 10.0 ** math.floor(math.log10(hi - lo))
    for step in decade * np.array([1.0, 0.5, 0.25, 0.2, 0.1, 0.05, 0.025, 0.02, 0.01]):
        levels = np.arange(math.floor(lo / step) + 1, math.ceil(hi / step)) * step
        levels = levels[(levels > lo) & (levels < hi)]
        if levels.size >= min_levels:
            break
    if levels.size == 0:
        return np.array([0.5 * (lo + hi)])
    finer = levels[-2:] + step / 2
    levels = np.union1d(levels, finer[finer < hi - 0.05 * step])
    return np.round(levels, 10)


def _level_format(v: float) -> str:
    """A contour label with the fewest decimals (at least 2) that write the level exactly."""
    for d in (2, 3, 4):
        if abs(round(v, d) - v) < 1e-9:
            break
    return f"{v:.{d}f}"


def plot_efficiency_contours(ax: Axes, flow, ratio, eta, *, levels=None, filled: bool = True,
                             labels: bool = True, cmap=EFFICIENCY_CMAP, alpha: float = EFFICIENCY_ALPHA,
                             fmt=None, fontsize: float = 7.0):
    """Efficiency islands on a (curvilinear) grid: filled bands plus labelled contour lines.

    ``flow``, ``ratio`` and ``eta`` are 2-D arrays of one shape (e.g. from :func:`efficiency_grid` or a
    fitted model evaluated on a grid; masked or NaN values are left blank). ``levels`` default to
    round values inside the range (:func:`_efficiency_levels`); ``fmt`` (a callable) writes the
    contour labels. The contours do not pin the axes limits (no sticky edges). Returns the
    :class:`~matplotlib.contour.QuadContourSet` of the contour lines.
    """
    flow, ratio = np.asarray(flow, dtype=float), np.asarray(ratio, dtype=float)
    eta = np.ma.masked_invalid(np.ma.asarray(eta, dtype=float))
    if flow.shape != eta.shape or ratio.shape != eta.shape or eta.ndim != 2:
        raise ValueError(f"plot_efficiency_contours: flow {flow.shape}, ratio {ratio.shape} and "
                         f"efficiency {eta.shape} must be 2-D arrays of one shape")
    if eta.count() < 4:
        raise JturboError("plot_efficiency_contours: fewer than 4 finite efficiency values on the grid")
    if levels is None:
        levels = _efficiency_levels(eta.compressed())
    levels = np.asarray(levels, dtype=float)
    lo, hi = float(eta.min()), float(eta.max())
    sets = []
    if filled:
        fill_levels = np.unique(np.concatenate([[min(lo, levels.min())], levels, [max(hi, levels.max())]]))
        sets.append(ax.contourf(flow, ratio, eta, levels=fill_levels, cmap=cmap, alpha=alpha, zorder=1,
                                antialiased=True))
    cs = ax.contour(flow, ratio, eta, levels=levels, colors="0.3", linewidths=0.7, zorder=2)
    sets.append(cs)
    for c in sets:  # contour sets pin the axes to the grid; the map's own margins should apply
        c.sticky_edges.x[:] = []
        c.sticky_edges.y[:] = []
    if labels and len(cs.levels):
        ax.clabel(cs, inline=True, fontsize=fontsize, fmt=fmt or _level_format)
    return cs


# ------------------------------------------------------------------------------------------------
# building blocks for measured, fitted and extrapolated speed lines
# ------------------------------------------------------------------------------------------------
def plot_speed_lines(ax: Axes, lines: Iterable[tuple[float, Sequence[float], Sequence[float]]], *,
                     unit: str = "rpm", style: dict | None = None, extrapolated: bool = False,
                     label: bool | str = True, labels: Sequence[str] | None = None) -> list[Line2D]:
    """Draw speed lines ``(speed, flow_array, ratio_array)`` in the given point order.

    Default style: :data:`CURVE_STYLE` (a fitted curve); pass ``style=MEASURED_STYLE`` (or any
    Line2D keyword arguments) to override. ``extrapolated=True`` draws them visibly different:
    dashed, lighter, no markers, label suffix " (extrapolated)". Each line gets the label
    ``speed_label(speed, unit)`` (``labels`` overrides; ``label=False`` gives no label; a string is
    appended, e.g. ``label="fit"`` -> "50.4 krpm, fit"). Returns the Line2D objects.
    """
    lines = [(float(s), np.asarray(q, dtype=float), np.asarray(r, dtype=float)) for s, q, r in lines]
    for s, q, r in lines:
        if q.shape != r.shape or q.ndim != 1:
            raise ValueError(f"plot_speed_lines: line at speed {s:g} has flow shape {q.shape} and ratio "
                             f"shape {r.shape} (expected two 1-D arrays of one length)")
    kw = dict(CURVE_STYLE)
    kw.update(style or {})
    if extrapolated:
        kw.update(linestyle="--", alpha=0.6, marker="None")
        kw["linewidth"] = kw.get("linewidth", 1.4) * 0.9
        kw.update({k: v for k, v in (style or {}).items() if k in ("linestyle", "alpha", "marker")})
    if labels is None:
        labels = _unique_speed_labels([s for s, _, _ in lines], unit) if lines else []
    elif len(labels) != len(lines):
        raise ValueError(f"plot_speed_lines: {len(labels)} labels for {len(lines)} lines")
    out = []
    for (s, q, r), text in zip(lines, labels):
        if label is False:
            text = "_nolegend_"
        else:
            if isinstance(label, str):
                text = f"{text}, {label}"
            if extrapolated:
                text += " (extrapolated)"
        (ln,) = ax.plot(q, r, label=text, **kw)
        ln.speed = s  # the speed is kept on the artist for tests and later annotation
        out.append(ln)
    return out


BAND_ALPHA = 0.18


def shade_bands(ax: Axes, bands: Iterable[tuple[Sequence[float], Sequence[float], Sequence[float]]], *,
                color: str = CURVE_STYLE["color"], alpha: float = BAND_ALPHA, label: str | None = None):
    """Shade prediction bands ``(flow, lower, upper)`` (one per speed line, :mod:`jturbo.compressor.bands`)
    between their edges; non-finite samples are left out. Returns a legend handle (a Patch) or None."""
    from matplotlib.patches import Patch

    drawn = False
    for q, lo, hi in bands:
        q, lo, hi = (np.asarray(a, dtype=float) for a in (q, lo, hi))
        ok = np.isfinite(q) & np.isfinite(lo) & np.isfinite(hi)
        if ok.sum() >= 2:
            ax.fill_between(q[ok], lo[ok], hi[ok], color=color, alpha=alpha, linewidth=0, zorder=3)
            drawn = True
    return Patch(facecolor=color, alpha=alpha, label=label) if drawn and label else None


def label_speed_lines(ax: Axes, lines: Sequence[tuple[float, Sequence[float], Sequence[float]]], *,
                      unit: str = "rpm", at: str = "end", fontsize: float = 7.5, color: str = "0.1",
                      labels: Sequence[str] | None = None, min_gap_pt: float | None = None) -> list:
    """Write each line's speed next to one of its ends (``at="end"``: the last point, text to the
    right; ``at="start"``: the first point, text to the left).

    Labels closer than ``min_gap_pt`` (default 1.15 x the font size) on screen are pushed apart
    vertically. Returns the annotation artists.
    """
    if at not in ("end", "start"):
        raise ValueError(f"label_speed_lines: at={at!r} (expected 'end' or 'start')")
    lines = [(float(s), np.asarray(q, float), np.asarray(r, float)) for s, q, r in lines]
    if any(q.size == 0 for _, q, _ in lines):
        raise ValueError("label_speed_lines: a line has no points")
    if labels is None:
        labels = _unique_speed_labels([s for s, _, _ in lines], unit)
    gap = 1.15 * fontsize if min_gap_pt is None else min_gap_pt
    j = -1 if at == "end" else 0
    anchors = np.array([[q[j], r[j]] for _, q, r in lines]).reshape(-1, 2)
    # vertical de-overlap in points, computed at the current axes limits: walking up from the lowest
    # label, a label that would overlap one already placed (same horizontal extent) is pushed up
    ax.autoscale_view()
    disp = ax.transData.transform(anchors) * 72.0 / ax.figure.dpi
    width = np.array([_text_width_pt(t, fontsize) for t in labels])
    y = disp[:, 1]
    placed = y.copy()
    done: list[int] = []
    for b in np.argsort(y, kind="stable"):
        for a in sorted(done, key=lambda k: placed[k]):
            overlap_x = abs(disp[b, 0] - disp[a, 0]) < max(width[a], width[b])
            if overlap_x and abs(placed[b] - placed[a]) < gap:
                placed[b] = placed[a] + gap
        done.append(int(b))
    out = []
    for (s, _, _), text, (xa, ya), dy in zip(lines, labels, anchors, placed - y):
        dx = 4 if at == "end" else -4
        out.append(ax.annotate(text, (xa, ya), xytext=(dx, dy), textcoords="offset points",
                               ha="left" if at == "end" else "right", va="center", fontsize=fontsize,
                               color=color, zorder=6, annotation_clip=False,
                               bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.7)))
    return out


def shade_extrapolated_region(ax: Axes, m: CompressorMap, *, color: str = "0.9", hatch: str | None = "//",
                              label: str = "outside measured map (extrapolated)", zorder: float = 0.5):
    """Grey (and hatch) everything outside the measured envelope of a compressor map
    (:func:`measured_envelope`): below the lowest and above the highest speed line, beyond surge and
    choke. Extrapolated curves drawn afterwards then visibly run through the shaded area.

    The patch does not change the axes' data limits. Returns the :class:`PathPatch`.
    """
    _require_compressor(m, "shade_extrapolated_region")
    poly = measured_envelope(m)[:-1]
    q, r = np.asarray(m.flow), np.asarray(m.ratio)
    big = 1e3 * max(float(np.ptp(q)), float(np.ptp(r)), 1.0)
    cx, cy = float(np.mean(q)), float(np.mean(r))
    outer = np.array([[cx - big, cy - big], [cx + big, cy - big], [cx + big, cy + big],
                      [cx - big, cy + big]])
    # outer ring counter-clockwise, inner ring clockwise: the envelope is a hole
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    inner = poly if area < 0 else poly[::-1]
    verts = np.vstack([outer, outer[:1], inner, inner[:1]])
    codes = ([MplPath.MOVETO] + [MplPath.LINETO] * 3 + [MplPath.CLOSEPOLY]
             + [MplPath.MOVETO] + [MplPath.LINETO] * (len(inner) - 1) + [MplPath.CLOSEPOLY])
    patch = PathPatch(MplPath(verts, codes), facecolor=color, edgecolor="0.78" if hatch else "none",
                      hatch=hatch, linewidth=0.0, label=label, zorder=zorder, transform=ax.transData)
    ax.add_artist(patch)  # add_artist: clipped to the axes, no effect on autoscaling
    return patch


# ------------------------------------------------------------------------------------------------
# whole maps
# ------------------------------------------------------------------------------------------------
def _new_axes(ncols: int = 1, figsize=(8.0, 6.0)):
    import matplotlib.pyplot as plt  # only to create a figure when the caller gave no axes

    fig, axes = plt.subplots(1, ncols, figsize=figsize, layout="constrained")
    return axes


def plot_compressor_map(m: CompressorMap, ax: Axes | None = None, *, efficiency_contours: bool = True,
                        label_lines: bool = True, mark_surge_choke: bool = True, mark_peak: bool = True,
                        legend: bool = True,
                        levels=None, title: str | None = None, style: dict | None = None,
                        fontsize: float = 7.5) -> Axes:
    """Compressor map: pressure ratio vs corrected flow (spec 01 §1.1, spec 08 §8.4).

    Measured points of each speed line joined in order along the line (one Line2D per line, labelled
    with :func:`speed_label`; the speed is written next to the choke end when ``label_lines``),
    efficiency islands from :func:`efficiency_grid` (if the map has efficiency and >= 2 lines), surge
    line (low-flow end of each line, dashed), choke ends (high-flow end of each line), the measured
    peak-efficiency point (``mark_peak``), axis labels with units, title = map name, grid. ``levels``
    overrides the efficiency contour levels, ``style`` the measured-line style. Returns ``ax``
    (created when ``None``).
    """
    _require_compressor(m, "plot_compressor_map")
    if ax is None:
        ax = _new_axes()
    lines = _measured_lines(m)
    unit = m.meta.speed_unit
    labels = _unique_speed_labels([s for s, *_ in lines], unit)
    handles = []
    kw = dict(MEASURED_STYLE)
    if np.median(m.line_sizes) > 12:  # tabulated beta-line maps: 20 points a line would read as beads
        kw["markersize"] = 1.8
    kw.update(style or {})
    plot_speed_lines(ax, [(s, q, r) for s, q, r, _ in lines], unit=unit, style=kw, labels=labels)
    handles.append(Line2D([], [], label="measured points", **{k: v for k, v in kw.items() if k != "zorder"}))
    if efficiency_contours and m.efficiency is not None and m.n_lines >= 2:
        Q, R, E = efficiency_grid(m)
        plot_efficiency_contours(ax, Q, R, E, levels=levels, fontsize=fontsize - 0.5)
        handles.append(Patch(facecolor=_get_cmap(EFFICIENCY_CMAP)(0.75), alpha=EFFICIENCY_ALPHA,
                             edgecolor="0.3", linewidth=0.7, label="efficiency islands (interpolated)"))
    if mark_peak and m.efficiency is not None:
        k = int(np.argmax(np.asarray(m.efficiency)))
        (pk,) = ax.plot([m.flow[k]], [m.ratio[k]], linestyle="none", marker="*", markersize=11,
                        markerfacecolor="gold", markeredgecolor="0.1", markeredgewidth=0.8, zorder=7,
                        label=f"peak efficiency {m.efficiency[k]:.3f} (measured)")
        handles.append(pk)
    if mark_surge_choke:
        surge, choke = _surge_choke(m)
        (sl,) = ax.plot(surge[:, 0], surge[:, 1], label="surge line (low-flow end of each line)", **SURGE_STYLE)
        (cl,) = ax.plot(choke[:, 0], choke[:, 1], label="choke end of each line", **CHOKE_STYLE)
        handles += [sl, cl]
    ax.set_xlabel(axis_label(m.meta.flow_column, m))
    ax.set_ylabel(axis_label("pressure_ratio", m))
    ax.set_title(title if title is not None else _title(m), fontsize=10)
    ax.grid(True, color="0.85", linewidth=0.6, zorder=0)
    ax.set_axisbelow(True)
    ax.margins(x=0.04, y=0.05)
    if label_lines:
        _room_for_labels(ax, labels, fontsize)
        label_speed_lines(ax, [(s, q, r) for s, q, r, _ in lines], unit=unit, labels=labels, fontsize=fontsize)
    if legend:
        ax.legend(handles=handles, loc="upper left", fontsize=fontsize, framealpha=0.9)
    return ax


def _text_width_pt(text: str, fontsize: float) -> float:
    """Rough width of a text in points (DejaVu Sans averages ~0.6 em per character)."""
    return 0.62 * fontsize * len(text) + 4.0


def _room_for_labels(ax: Axes, labels: Sequence[str], fontsize: float):
    """Widen the x range on the right so that end-of-line labels fit inside the axes."""
    ax.autoscale_view()
    x0, x1 = ax.get_xlim()
    width_pt = ax.get_window_extent().width * 72.0 / ax.figure.dpi
    text_pt = max(_text_width_pt(t, fontsize) for t in labels) + 6
    frac = min(text_pt / max(width_pt - text_pt, 1.0), 0.5)
    ax.set_xlim(x0, x1 + frac * (x1 - x0))


def plot_turbine_map(m: TurbineMap, axes: Sequence[Axes] | None = None, *, legend: bool = True,
                     title: str | None = None, cmap=TURBINE_CMAP, fontsize: float = 7.5
                     ) -> tuple[Axes, Axes]:
    """Turbine map: flow (parameter) vs expansion ratio and efficiency vs expansion ratio.

    One line per speed line, in order of expansion ratio; colour = speed (shared colour scale across
    vane positions), line style and marker = vane position. Efficiency-0 padding points are left out
    of the efficiency plot. Returns ``(ax_flow, ax_eff)`` (created when ``axes`` is ``None``).
    """
    if not isinstance(m, TurbineMap):
        raise TypeError(f"plot_turbine_map: expected a TurbineMap, got {type(m).__name__}")
    created = axes is None
    if created:
        axes = _new_axes(2, figsize=(11.0, 4.8))
    if len(axes) != 2:
        raise ValueError(f"plot_turbine_map: needs 2 axes (flow, efficiency), got {len(axes)}")
    ax_f, ax_e = axes
    unit = m.meta.speed_unit
    lines = _measured_lines(m)
    speeds = np.array([s for s, *_ in lines])
    vanes_of_line = m.line_vanes
    vanes = np.unique(vanes_of_line)
    multi_vane = m.vane_position is not None and vanes.size > 1
    base = _unique_speed_labels(speeds, unit, groups=vanes_of_line)
    if multi_vane:
        labels = [f"{b}, vane {v:.2f}" for b, v in zip(base, vanes_of_line)]
        if len(set(labels)) < len(labels):
            labels = [f"{b}, vane {v:.4g}" for b, v in zip(base, vanes_of_line)]
    else:
        labels = base
    cm = _get_cmap(cmap)
    norm = Normalize(speeds.min(), speeds.max() if speeds.max() > speeds.min() else speeds.min() + 1)

    def colour(s):
        return cm(0.08 + 0.8 * norm(s))

    eff = None if m.efficiency is None else np.asarray(m.efficiency)
    for (s, q, r, o), text, v in zip(lines, labels, vanes_of_line):
        k = int(np.searchsorted(vanes, v))
        st = dict(color=colour(s), linestyle=VANE_STYLES[k % len(VANE_STYLES)],
                  marker=VANE_MARKERS[k % len(VANE_MARKERS)], markersize=3.2, linewidth=1.1)
        (ln,) = ax_f.plot(r, q, label=text, **st)
        ln.speed = s
        if eff is not None:
            e = eff[o]
            ok = e > 0
            (le,) = ax_e.plot(r[ok], e[ok], label=text, **{**st, "linewidth": 0.8})
            le.speed = s
    ax_f.set_xlabel(axis_label("expansion_ratio", m))
    ax_f.set_ylabel(axis_label(m.meta.flow_column, m))
    ax_e.set_xlabel(axis_label("expansion_ratio", m))
    ax_e.set_ylabel(axis_label("efficiency", m))
    if eff is None:
        ax_e.text(0.5, 0.5, "no efficiency in this map", transform=ax_e.transAxes, ha="center",
                  va="center", color="0.4")
    for a in (ax_f, ax_e):
        a.grid(True, color="0.85", linewidth=0.6)
        a.set_axisbelow(True)
        a.ticklabel_format(axis="y", useOffset=False)
    _min_relative_span(ax_f, np.asarray(m.flow), MIN_FLOW_SPAN)
    ax_f.set_title("flow", fontsize=9)
    ax_e.set_title("efficiency", fontsize=9)
    text = title if title is not None else _title(m)
    if created:
        ax_f.figure.suptitle(text, fontsize=10)
    else:
        ax_f.set_title(text, fontsize=9)
    if legend:
        # outside, to the right of the efficiency plot: turbine lines fill their axes edge to edge
        speed_title = axis_label(m.meta.speed_column, m).split(" [")[0]
        out = dict(fontsize=fontsize, title_fontsize=fontsize, framealpha=0.9, borderaxespad=0.0)
        if multi_vane:
            # colour = speed (speeds clustered over all vanes), style = vane position
            cluster = group_speed_lines(speeds, None, m.meta.speed_rel_tol)
            distinct = np.array([speeds[cluster == c].mean() for c in range(cluster.max() + 1)])
            sp_handles = [Line2D([], [], color=colour(s), linewidth=1.6, label=t)
                          for s, t in zip(distinct, _unique_speed_labels(distinct, unit))]
            vn_handles = [Line2D([], [], color="0.2", linestyle=VANE_STYLES[k % len(VANE_STYLES)],
                                 marker=VANE_MARKERS[k % len(VANE_MARKERS)], markersize=3.5,
                                 label=f"{v:.2f}") for k, v in enumerate(vanes)]
            ax_e.legend(handles=sp_handles, title=speed_title, loc="upper left", bbox_to_anchor=(1.03, 1.0),
                        **out)
            ax_f.legend(handles=vn_handles, title="vane position", loc="best", fontsize=fontsize,
                        title_fontsize=fontsize, framealpha=0.9)
        else:
            handles = [ln for ln in ax_f.get_lines() if hasattr(ln, "speed")]
            ax_e.legend(handles=handles, title=speed_title, loc="upper left", bbox_to_anchor=(1.03, 1.0),
                        **out)
    return ax_f, ax_e


def _min_relative_span(ax: Axes, values: np.ndarray, rel: float):
    """Widen the y range to at least ``rel`` x the mean |value| (a choked turbine's flow varies by
    0.05 %: without this its flat lines would be stretched over the whole axis)."""
    ax.autoscale_view()
    y0, y1 = ax.get_ylim()
    need = rel * float(np.mean(np.abs(values)))
    if y1 - y0 < need:
        c = 0.5 * (y0 + y1)
        ax.set_ylim(c - need / 2, c + need / 2)


def _get_cmap(cmap):
    import matplotlib

    return matplotlib.colormaps[cmap] if isinstance(cmap, str) else cmap


def plot_map(m: AbstractMap, ax=None, **kwargs):
    """Plot a map by kind: :func:`plot_compressor_map` (returns an Axes) or :func:`plot_turbine_map`
    (``ax`` is a pair of axes or ``None``; returns ``(ax_flow, ax_eff)``)."""
    if isinstance(m, CompressorMap):
        return plot_compressor_map(m, ax, **kwargs)
    if isinstance(m, TurbineMap):
        if isinstance(ax, Axes):
            raise ValueError("plot_map: a turbine map is drawn on 2 axes (flow, efficiency); pass a "
                             "pair of axes or None")
        return plot_turbine_map(m, ax, **kwargs)
    raise TypeError(f"plot_map: expected a CompressorMap or TurbineMap, got {type(m).__name__}")


# ------------------------------------------------------------------------------------------------
# saving
# ------------------------------------------------------------------------------------------------
#: zlib level of the PNGs written by :func:`save_figure`
PNG_COMPRESS_LEVEL = 3


def save_figure(fig: Figure | Axes, path: str | os.PathLike, *, overwrite: bool = False, dpi: float = 150,
                **savefig_kwargs) -> Path:
    """Write ``fig`` (or an Axes' figure) to ``path`` atomically: render to a temporary file in the same
    folder, then move it into place (:func:`jturbo.io.atomic.atomic_output`: ``os.replace``, or a
    race-free hard link when not overwriting), so a reader never sees a half-written image and a
    failed render leaves no file.

    The format follows the extension (``.png``, ``.pdf``, ``.svg``, …; none = PNG). An existing file
    is kept and :class:`FileExistsError` (:class:`~jturbo.io.atomic.OutputExistsError`) raised unless
    ``overwrite=True``; a missing folder raises :class:`FileNotFoundError`. Returns the path written.
    """
    from jturbo.io.atomic import atomic_output

    if isinstance(fig, Axes):
        fig = fig.figure
    path = Path(path)
    fmt = path.suffix[1:].lower() or "png"
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ValueError(f"save_figure: cannot write '{path.name}': unknown image format '{fmt}' "
                         f"(expected one of: {', '.join(sorted(supported))})")
    if fmt == "png":  # zlib level 3 instead of 6: ~10 % of the save time, files ~7 % larger
        savefig_kwargs.setdefault("pil_kwargs", {"compress_level": PNG_COMPRESS_LEVEL})
    with atomic_output(path, overwrite=overwrite) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi, **savefig_kwargs)
    return path
