"""Figures of a :class:`~jturbo.lab.compare.Comparison` (spec 08 §8.4), drawn with :mod:`jturbo.plot`.

- :func:`family_map_figure`: one family on the compressor map — measured points, the fitted speed lines at
  the mapped speeds (solid over each line's measured flow range, thin beyond it), speed lines
  extrapolated to 10/30/60 % of the top mapped speed (dashed), the region outside the measured map
  shaded and hatched, efficiency islands of the *fitted* model over the whole drawn range, the surge
  (2nd order) and choke (4th order) lines fitted to the measured line ends, and the ``drop_lowest``
  prediction of the lowest line (the fit that never saw it).
- :func:`families_grid_figure`: the same, compact, for every family side by side.
- :func:`residuals_figure`: per family (rows) the error of every point against corrected flow, one
  colour per speed line — in-map fit, ``loso`` (each line predicted by the fit without it) and
  efficiency.
- :func:`drop_lowest_figure`: bars of the ``drop_lowest`` errors (mean with ±std, RMS) per family next
  to the in-map RMS, for the ratio/flow error and the efficiency.
- :func:`turbine_family_figure`: turbine analogue — flow and efficiency against expansion ratio per
  speed line (and vane position), measured and fitted, extrapolated to 10 % speed and expansion ratio
  1.05.

Every function returns a :class:`matplotlib.figure.Figure` (built with ``matplotlib.figure.Figure``, no
pyplot state); :func:`write_figures` saves all of them (atomically, :func:`jturbo.plot.save_figure`).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from jturbo import plot as jplot
from jturbo.lab.curves import EXTRAPOLATION_FRACTIONS, FLOW_CAP
from jturbo.maps import CompressorMap, TurbineMap

EXTRAP_COLORS = ("tab:purple", "tab:orange", "tab:green")
FIT_COLOR = "tab:blue"
DROP_COLOR = "crimson"
DPI = 130


def map_label(m) -> str:
    """Short name of a map for titles: its name up to the first parenthesis (at most 70 characters)."""
    name = (m.meta.name or f"{m.kind} map").split(" (")[0].strip()
    return name if len(name) <= 70 else name[:69] + "…"


def efficiency_levels(eta) -> np.ndarray:
    """Contour levels for the fitted islands from the *measured* efficiency: steps of 0.05 from ~0.3
    below the measured peak, plus 0.025 steps in the top 0.05 (so fitted and measured islands are read
    on the same scale)."""
    eta = np.asarray(eta, float)
    eta = eta[np.isfinite(eta) & (eta > 0)]
    peak = float(eta.max())
    lo = np.ceil((peak - 0.30) / 0.05) * 0.05
    levels = np.arange(lo, peak + 1e-9, 0.05)
    top = np.arange(levels[-1] + 0.025, peak + 0.01, 0.025) if levels.size else np.array([])
    return np.round(np.union1d(levels, top), 4)


def family_figure_name(family: str) -> str:
    """File name of a family's map figure (``map_<family>.png``, unsafe characters replaced)."""
    return "map_" + re.sub(r"[^A-Za-z0-9_.-]+", "_", family) + ".png"


def _fig(w, h) -> Figure:
    return Figure(figsize=(w, h), layout="constrained")


def family_curves(c, family: str) -> dict:
    """The family's curves (:mod:`jturbo.lab.curves`): kept in the comparison, computed when missing."""
    store = getattr(c, "curves", None)
    if store is not None and family in store:
        return store[family]
    from jturbo.lab.curves import family_curves as compute

    out = compute(c.runs.get(family), c.map)
    if store is not None:
        store[family] = out
    return out


def _failure_text(c, family: str) -> str:
    run = c.runs.get(family)
    if run is None:
        return "not run"
    if run.error:
        return run.error
    if "in_map" in run.folds and run.folds["in_map"][0].error:
        return run.folds["in_map"][0].error
    return "the fitted model could not be evaluated"


#: opacity of the fitted efficiency islands outside the measured map, relative to inside (the model is
#: extrapolated there: same colours, faded, over the map's grey hatched background)
OUTSIDE_ISLAND_FADE = 0.3


def fitted_islands(ax, Q, R, E, levels, *, labels: bool = True, inside=None) -> bool:
    """Filled efficiency bands from ``levels[0]`` up (nothing is filled below the lowest level, so the
    islands end on a smooth contour, not on grid cells) and labelled contour lines. With ``inside`` (a
    closed (k, 2) polygon of flow and pressure ratio: the measured map, :func:`jturbo.plot.measured_envelope`)
    the islands are drawn at full strength only inside it and faded (:data:`OUTSIDE_ISLAND_FADE`, thin
    unlabelled contours) outside, where the model is extrapolated. Returns whether anything was drawn."""
    import matplotlib
    from matplotlib.patches import Polygon

    E = np.ma.masked_invalid(E)
    hi = float(E.max())
    levels = np.asarray(levels, float)
    levels = levels[levels < hi]
    if levels.size == 0:
        return False
    cmap = matplotlib.colormaps[jplot.EFFICIENCY_CMAP]
    fill = np.append(levels, max(hi, levels[-1]) + 1e-9)
    norm = matplotlib.colors.Normalize(levels[0], fill[-1])
    sets = []
    clip = None
    if inside is not None:
        clip = Polygon(np.asarray(inside, float), closed=True, facecolor="none", edgecolor="none",
                       transform=ax.transData)
        sets.append(ax.contourf(Q, R, E, levels=fill, cmap=cmap, norm=norm,
                                alpha=OUTSIDE_ISLAND_FADE * jplot.EFFICIENCY_ALPHA, zorder=1))
        sets.append(ax.contour(Q, R, E, levels=levels, colors="0.3", linewidths=0.4,
                               alpha=OUTSIDE_ISLAND_FADE, zorder=2))
    cf = ax.contourf(Q, R, E, levels=fill, cmap=cmap, norm=norm, alpha=jplot.EFFICIENCY_ALPHA, zorder=1)
    cs = ax.contour(Q, R, E, levels=levels, colors="0.3", linewidths=0.7, zorder=2)
    sets += [cf, cs]
    if clip is not None:
        cf.set_clip_path(clip)
        cs.set_clip_path(clip)
    for cset in sets:
        cset.sticky_edges.x[:] = []
        cset.sticky_edges.y[:] = []
    if labels and len(cs.levels):
        texts = ax.clabel(cs, inline=clip is None, fontsize=6.5, fmt=lambda v: f"{v:g}")
        if clip is not None:
            for t in texts:
                t.set_clip_path(clip)
    return True


def speed_fraction_label(frac: float, speed: float, m) -> str:
    """Legend text of a predicted speed line at ``frac`` of the top mapped speed: "interpolated" when
    ``speed`` lies between the lowest and the highest measured speed line (inside the measured speed
    range), "extrapolated" otherwise."""
    speeds = np.asarray(m.line_speeds, float)
    inside = float(speeds.min()) <= speed <= float(speeds.max())
    kind = "interpolated" if inside else "extrapolated"
    return f"{kind}: {frac:.0%} of top speed ({jplot.speed_label(speed, m.meta.speed_unit)})"


def _mapped_speeds_with_ranges(m: CompressorMap):
    out = []
    for i in range(m.n_lines):
        idx = m.line_points(i)
        q = np.asarray(m.flow)[idx]
        out.append((float(m.line_speeds[i]), float(q.min()), float(q.max())))
    return out


#: colour of the marks where a predicted line stops being valid (jturbo.lab.curves.checked_speed_line)
DEGENERATE_COLOR = "tab:red"


def mark_degenerate_lines(ax, cv: dict) -> list:
    """Mark with a red cross where each predicted line of ``cv`` was cut (its valid part is all that is
    drawn: up to a pole, a fold, out of bounds); returns the legend handle (none when nothing was cut)."""
    cuts = cv.get("cuts") or []
    if not cuts:
        return []
    handles = []
    dh = cv.get("drop_highest")
    if dh is not None and dh[3] and dh[1].size >= 2:  # the top line predicted without it, degenerate
        ax.plot(dh[1], dh[2], color=DEGENERATE_COLOR, linestyle="-.", linewidth=1.6, zorder=7)
        handles.append(Line2D([], [], color=DEGENERATE_COLOR, linestyle="-.", linewidth=1.6,
                              label="top line predicted without it (drop_highest), degenerate"))
    for q, r, _ in cuts:
        if np.isfinite(q) and np.isfinite(r):
            ax.plot([q], [r], linestyle="none", marker="X", markersize=8, color=DEGENERATE_COLOR,
                    markeredgecolor="white", markeredgewidth=0.6, zorder=9)
    kinds = sorted({reason.split(": ")[1].split(":")[0].split(" (")[0] for _, _, reason in cuts if ": " in reason})
    handles.append(Line2D([], [], linestyle="none", marker="X", markersize=8, color=DEGENERATE_COLOR,
                          label=f"line degenerate beyond here ({', '.join(kinds)}), drawn only where valid"))
    return handles


def draw_family_map(ax, c, family: str, *, compact: bool = False, contours: bool = True):
    """Draw one family's compressor map on ``ax`` (see the module docstring); returns legend handles."""
    from jturbo.compressor import lines as bl

    m = c.map
    unit = m.meta.speed_unit
    flow_cap = FLOW_CAP * float(np.max(m.flow))
    handles = []
    jplot.shade_extrapolated_region(ax, m)
    handles.append(Patch(facecolor="0.9", edgecolor="0.78", hatch="//", label="outside the measured map"))
    cv = family_curves(c, family)
    if cv.get("efficiency") is not None and contours:
        Q, R, E = cv["efficiency"]
        E = np.ma.masked_invalid(E)
        eta_ref = m.efficiency if m.efficiency is not None else E.compressed()
        inside = jplot.measured_envelope(m) if m.n_lines >= 2 else None
        if E.count() >= 4 and fitted_islands(ax, Q, R, E, efficiency_levels(eta_ref), labels=not compact,
                                             inside=inside):
            handles.append(Patch(facecolor=jplot._get_cmap(jplot.EFFICIENCY_CMAP)(0.75),
                                 alpha=jplot.EFFICIENCY_ALPHA, edgecolor="0.3", linewidth=0.7,
                                 label="efficiency islands of the fitted model"
                                       + (" (faded outside the measured map)" if inside is not None else "")))
    # measured points (markers only) with speed labels
    meas = jplot._measured_lines(m)
    labels = jplot._unique_speed_labels([s for s, *_ in meas], unit)
    ms = 2.6 if compact else 3.4
    for (s, q, r, _), text in zip(meas, labels):
        ax.plot(q, r, linestyle="none", marker="o", markersize=ms, color="0.1", zorder=6)
    handles.append(Line2D([], [], linestyle="none", marker="o", markersize=ms, color="0.1", label="measured points"))
    if cv:
        # fitted lines at the mapped speeds: solid over the measured flow range, thin beyond
        for s, qlo, qhi, q, r in cv["mapped"]:
            if q.size < 2:
                continue
            inside = (q >= qlo) & (q <= qhi)
            ax.plot(q, r, color=FIT_COLOR, linewidth=0.8, alpha=0.55, zorder=4)
            if inside.sum() >= 2:
                ax.plot(q[inside], r[inside], color=FIT_COLOR, linewidth=1.6, zorder=5)
        handles.append(Line2D([], [], color=FIT_COLOR, linewidth=1.6, label="fitted speed lines (all points)"))
        for (frac, s, q, r), col in zip(cv["extrapolated"], EXTRAP_COLORS):
            if q.size < 2:
                continue
            ax.plot(q, r, color=col, linestyle="--", linewidth=1.5, zorder=5)
            handles.append(Line2D([], [], color=col, linestyle="--", linewidth=1.5,
                                  label=speed_fraction_label(frac, s, m)))
        if cv.get("drop_lowest") is not None and cv["drop_lowest"][1].size >= 2:
            _, q, r = cv["drop_lowest"]
            ax.plot(q, r, color=DROP_COLOR, linestyle=":", linewidth=2.4, zorder=7)
            handles.append(Line2D([], [], color=DROP_COLOR, linestyle=":", linewidth=2.4,
                                  label="lowest line predicted without it (drop_lowest)"))
        if cv.get("bands"):
            h = jplot.shade_bands(ax, cv["bands"]["mapped"], color=FIT_COLOR, label="90 % prediction band")
            for band, col in zip(cv["bands"]["extrapolated"], EXTRAP_COLORS):
                jplot.shade_bands(ax, [band], color=col)
            if h is not None:
                handles.append(h)
        handles += mark_degenerate_lines(ax, cv)
    else:
        ax.text(0.5, 0.5, "\n".join(jplot.textwrap.wrap(f"{family}: {_failure_text(c, family)}", 40)),
                transform=ax.transAxes, ha="center", va="center", color="tab:red", fontsize=8, zorder=10,
                bbox=dict(fc="white", ec="tab:red"))
    # surge and choke lines fitted to the measured line ends
    if m.n_lines >= 2:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for kind, fitter, style in (("surge", bl.fit_surge_line, jplot.SURGE_STYLE),
                                        ("choke", bl.fit_choke_line, jplot.CHOKE_STYLE)):
                line = fitter(m)
                x, y = bl.line_curve(line, 80)
                st = {k: v for k, v in style.items() if k not in ("marker", "markersize", "markerfacecolor")}
                ax.plot(x, y, **st)
                handles.append(Line2D([], [], **st, label=f"{kind} line (order {line.order}, fitted to line ends)"))
    q_all, r_all = np.asarray(m.flow), np.asarray(m.ratio)
    ax.set_xlim(0.0, flow_cap * 1.02)
    ax.set_ylim(min(0.95, float(r_all.min()) - 0.02), 1.0 + 1.12 * (float(r_all.max()) - 1.0))
    ax.axhline(1.0, color="0.5", linewidth=0.7, zorder=1)
    ax.set_xlabel(jplot.axis_label(m.meta.flow_column, m), fontsize=7 if compact else 9)
    ax.set_ylabel(jplot.axis_label("pressure_ratio", m), fontsize=7 if compact else 9)
    ax.grid(True, color="0.85", linewidth=0.6, zorder=0)
    ax.set_axisbelow(True)
    if not compact:
        ls = [(s, q, r) for s, q, r, _ in meas]
        jplot.label_speed_lines(ax, ls, unit=unit, labels=labels, at="start", fontsize=6.5)
    return handles


def _subtitle(c, family: str, compact: bool = False) -> str:
    """RMS orthogonal distance in-map and drop-lowest, sanity checks passed, FAILED when it failed."""
    mt = c.metrics
    out = []
    for p, tag in (("in_map", "in-map"), ("drop_lowest", "drop-lowest")):
        r = mt[(mt.family == family) & (mt.protocol == p) & (mt.output == "orthogonal_distance") & (mt.status == "ok")]
        if len(r):
            out.append(f"{tag} {r.rms_pct.iloc[0]:.2f} %" if compact else f"{tag} RMS dist. {r.rms_pct.iloc[0]:.2f} %")
    s = c.sanity[(c.sanity.family == family) & c.sanity.passed.notna()]
    if len(s):
        out.append(f"sanity {int((s.passed == True).sum())}/{len(s)}" + ("" if compact else " passed"))  # noqa: E712
    if any(f["family"] == family for f in c.failures):
        out.insert(0, "FAILED")
    elif (mt[mt.family == family].status == "degenerate").any():
        out.insert(0, "DEGENERATE (" + ", ".join(dict.fromkeys(mt[(mt.family == family)
                                                                  & (mt.status == "degenerate")].protocol)) + ")")
    return ", ".join(out)


def family_map_figure(c, family: str) -> Figure:
    """One family on the compressor map, with extrapolation (see the module docstring)."""
    width, height = 9.5, 6.8
    # fixed margins in inches (a quarter of the drawing time went to the constrained layout's extra pass):
    # tick labels + axis label on the left and bottom, the two-line title on top
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(left=0.72 / width, right=1.0 - 0.18 / width, bottom=0.55 / height, top=1.0 - 0.5 / height)
    ax = fig.add_subplot()
    handles = draw_family_map(ax, c, family)
    run = c.runs.get(family)
    d = f", Model {run.direction}" if run is not None and run.direction else ""
    ax.set_title(f"{family}{d} — {map_label(c.map)}\n{_subtitle(c, family)}", fontsize=9)
    ax.legend(handles=handles, loc="upper left", fontsize=6.8, framealpha=0.92)
    return fig


def families_grid_figure(c) -> Figure:
    """All families side by side (compact maps, shared axes)."""
    fams = c.families
    ncols = min(3, len(fams))
    nrows = int(np.ceil(len(fams) / ncols))
    width, height = 4.3 * ncols + 0.3, 3.5 * nrows + 0.9
    # fixed margins in inches (the constrained layout of this grid costs as much as drawing it)
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(left=0.6 / width, right=1.0 - 0.15 / width, top=1.0 - 0.75 / height,
                        bottom=1.1 / height, wspace=0.06, hspace=0.42)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    handles = []
    for k, fam in enumerate(fams):
        ax = axes[k // ncols][k % ncols]
        h = draw_family_map(ax, c, fam, compact=True)
        if len(h) > len(handles):
            handles = h
        ax.set_title(f"{fam}\n{_subtitle(c, fam, compact=True)}", fontsize=8,
                     color="tab:red" if any(f["family"] == fam for f in c.failures) else "black")
        ax.tick_params(labelsize=7)
        ax.label_outer()
    m = c.map
    xlabel, ylabel = jplot.axis_label(m.meta.flow_column, m), jplot.axis_label("pressure_ratio", m)
    for row in axes:
        for ax in row:  # one shared label per axis for the whole grid (long labels overlapped row by row)
            ax.set_xlabel("")
            ax.set_ylabel("")
    for k in range(len(fams), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
        above = axes[k // ncols - 1][k % ncols]  # the last panel of this column carries its flow axis
        above.xaxis.set_tick_params(labelbottom=True)
    shared_axis_labels(fig, xlabel, ylabel, left=0.6, bottom=1.1, top=0.75, fontsize=8)
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncols=min(4, len(handles)),
               fontsize=7, frameon=False)
    fig.suptitle(f"All families — {map_label(c.map)}", fontsize=10, y=1.0 - 0.12 / height, va="top")
    return fig


def shared_axis_labels(fig: Figure, xlabel: str, ylabel: str, *, left: float, bottom: float, top: float,
                       fontsize: float = 8) -> None:
    """One x label under and one y label left of a grid of axes laid out with fixed margins (inches:
    ``left``, ``bottom``, ``top``), each wrapped to the length of its side so it never runs into another
    label (:func:`jturbo.plot._text_width_pt` estimates the width)."""
    import textwrap

    width, height = fig.get_size_inches()

    def wrap(text, length_in):
        per_char = jplot._text_width_pt("x" * 100, fontsize) / 100.0
        chars = max(12, int(0.92 * length_in * 72.0 / per_char))
        return "\n".join(textwrap.wrap(text, chars)) if text else ""

    if xlabel:
        fig.supxlabel(wrap(xlabel, width - left), x=(left + 0.5 * (width - left)) / width,
                      y=(bottom - 0.28) / height, va="top", fontsize=fontsize)
    if ylabel:
        span = height - bottom - top
        fig.supylabel(wrap(ylabel, span), x=0.06 / width, y=(bottom + 0.5 * span) / height, ha="left",
                      va="center", fontsize=fontsize)


def _line_colors(n):
    import matplotlib

    cm = matplotlib.colormaps["viridis"]
    return [cm(0.05 + 0.85 * i / max(n - 1, 1)) for i in range(n)]


def residuals_figure(c) -> Figure:
    """Errors per speed line against corrected flow: rows = families, columns = in-map / loso / efficiency."""
    m = c.map
    primary = "pressure_ratio" if m.kind == "compressor" else "mass_flow"
    res = c.residuals
    fams = c.families
    cols = [("in_map", None, "in-map fit"), ("loso", None, "each line predicted without it (loso)"),
            ("in_map", "efficiency", "efficiency, in-map fit")]
    height = 2.3 * len(fams) + 1.0
    # fixed margins in inches instead of the constrained layout (which costs half the drawing time of
    # this 3 x n_families grid): title on top, flow label + speed-line legend at the bottom
    fig = Figure(figsize=(12.0, height))
    fig.subplots_adjust(left=0.085, right=0.985, top=1.0 - 0.55 / height, bottom=1.05 / height, wspace=0.3,
                        hspace=0.28 * 2.3 / 2.0)
    axes = fig.subplots(len(fams), 3, squeeze=False, sharex=True)
    colors = _line_colors(m.n_lines)
    labels = jplot._unique_speed_labels(list(m.line_speeds), m.meta.speed_unit)
    # the residual table split once (filtering it per panel and per line was a third of the build time)
    panels = {key: g for key, g in res.groupby(["family", "protocol", "output"], sort=False)}
    for i, fam in enumerate(fams):
        run = c.runs[fam]
        fam_primary = primary
        if m.kind == "compressor" and run.direction == "I":
            fam_primary = "mass_flow"
        for j, (proto, out, title) in enumerate(cols):
            ax = axes[i][j]
            o = out or fam_primary
            r = panels.get((fam, proto, o), res.iloc[:0])
            ax.axhline(0.0, color="0.4", linewidth=0.8)
            if len(r) == 0:
                st = c.metrics[(c.metrics.family == fam) & (c.metrics.protocol == proto) & (c.metrics.output == o)]
                why = st.message.iloc[0] if len(st) else "not run"
                ax.text(0.5, 0.5, "\n".join(jplot.textwrap.wrap(why or "no data", 45)), transform=ax.transAxes,
                        ha="center", va="center", fontsize=7, color="0.35")
            line, flow, err = r.line.to_numpy(), r.flow.to_numpy(), r.error.to_numpy()
            for ln in range(m.n_lines):
                sel = np.flatnonzero((line == ln) & np.isfinite(err))
                if sel.size:
                    sel = sel[np.argsort(flow[sel], kind="stable")]
                    ax.plot(flow[sel], err[sel], marker="o", markersize=2.8, linewidth=0.9, color=colors[ln])
            if len(r):
                e = err[np.isfinite(err)]
                if e.size:
                    lim = max(np.percentile(np.abs(e), 98) * 1.15, 0.1 if o != "efficiency" else 0.5)
                    ax.set_ylim(-lim, lim)
            unit = "[points]" if o == "efficiency" else "[%]"
            what = {"pressure_ratio": "PR error", "mass_flow": "flow error", "efficiency": "eff. error"}[o]
            ax.set_ylabel(f"{fam}\n{what} {unit}", fontsize=7.5)
            ax.yaxis.set_major_locator(MaxNLocator(nbins=5))  # fewer tick objects: they dominate the drawing
            ax.tick_params(labelsize=7)
            ax.grid(True, color="0.88", linewidth=0.5)
            if i == 0:
                ax.set_title(title, fontsize=8.5)
            if i == len(fams) - 1:
                ax.set_xlabel(jplot.axis_label(m.meta.flow_column, m), fontsize=8)
    handles = [Line2D([], [], color=colors[k], marker="o", markersize=3, label=labels[k]) for k in range(m.n_lines)]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncols=min(8, len(handles)),
               fontsize=7, title="speed line", title_fontsize=7, frameon=False)
    fig.suptitle(f"Residuals per speed line — {map_label(m)} (axes clipped at the 98th percentile)",
                 fontsize=9.5, y=1.0 - 0.12 / height, va="top")
    return fig


#: a bar longer than this many times the median |value| of its panel is clipped at that length, its
#: value printed at the clip (one huge outlier, e.g. a 4000 % degenerate error, must not flatten the rest)
BAR_CLIP_MEDIANS = 6.0


def _bar_limits(values) -> float:
    """The half-height of a bar panel: the largest |value|, at most ``BAR_CLIP_MEDIANS`` x the median."""
    v = np.abs(np.asarray(values, float))
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 1.0
    med = float(np.median(v))
    top = float(v.max())
    if med > 0:
        top = min(top, BAR_CLIP_MEDIANS * med)
    return top if top > 0 else 1.0


def drop_lowest_figure(c) -> Figure:
    """Bar chart of the ``drop_lowest`` errors per family, with the in-map RMS for reference.

    ``ok`` and ``degenerate`` results are drawn (degenerate bars hatched and tagged "degenerate"); a bar
    beyond ``BAR_CLIP_MEDIANS`` x the panel's median |value| is clipped there with its value printed, so
    one outlier does not flatten the others; failed and not applicable results are tagged."""
    mt = c.metrics
    primary = "pressure_ratio" if c.map.kind == "compressor" else "mass_flow"
    fams = c.families
    fig = _fig(max(7.0, 1.5 * len(fams) + 3.0), 4.3)
    axes = fig.subplots(1, 3)
    panels = [(primary, "pressure ratio error [%]" if primary == "pressure_ratio" else "flow error [%]"),
              ("orthogonal_distance", "orthogonal distance [% of map extent]"),
              ("efficiency", "efficiency error [points]")]
    x = np.arange(len(fams))
    for ax, (o, label) in zip(axes, panels):
        def row(p, fam):
            r = mt[(mt.family == fam) & (mt.protocol == p) & (mt.output == o)]
            return r.iloc[0] if len(r) else None

        def get(p, col):
            vals = []
            for fam in fams:
                r = row(p, fam)
                vals.append(float(r[col]) if r is not None and r.status in ("ok", "degenerate") else np.nan)
            return np.array(vals)

        mean, std, rms = get("drop_lowest", "mean_pct"), get("drop_lowest", "std_pct"), get("drop_lowest", "rms_pct")
        rms_in = get("in_map", "rms_pct")
        degenerate = np.array([(r := row("drop_lowest", f)) is not None and r.status == "degenerate" for f in fams])
        lim = _bar_limits(np.concatenate([np.abs(mean) + np.nan_to_num(std), rms, rms_in]))
        w = 0.27
        clip = lambda v: np.clip(np.nan_to_num(v), -lim, lim)  # noqa: E731
        err_ok = np.isfinite(mean) & (np.abs(mean) + np.nan_to_num(std) <= lim)
        hatch = ["xx" if d else "" for d in degenerate]
        b1 = ax.bar(x - w, clip(mean), w, yerr=np.where(err_ok, np.nan_to_num(std), 0.0), capsize=2.5,
                    color="tab:orange", label="drop-lowest mean ± std", error_kw=dict(linewidth=0.8))
        b2 = ax.bar(x, clip(rms), w, color="tab:red", label="drop-lowest RMS")
        ax.bar(x + w, clip(rms_in), w, color="tab:blue", alpha=0.6, label="in-map RMS")
        for bars in (b1, b2):
            for bar, h in zip(bars, hatch):
                if h:
                    bar.set_hatch(h)
                    bar.set_edgecolor("black")
        for xs, vals in ((x - w, mean), (x, rms), (x + w, rms_in)):
            for k in np.flatnonzero(np.abs(np.nan_to_num(vals)) > lim):
                ax.text(xs[k], np.sign(vals[k]) * lim * 0.98, f"{vals[k]:.3g}", ha="center",
                        va="top" if vals[k] > 0 else "bottom", fontsize=6.2, rotation=90, color="black",
                        bbox=dict(fc="white", ec="none", alpha=0.8, pad=0.5), zorder=5)
        for k in np.flatnonzero(degenerate):
            ax.text(x[k], 0.0, "degenerate", ha="center", va="bottom" if np.nan_to_num(rms[k]) <= 0 else "top",
                    fontsize=6.5, rotation=90, color=DEGENERATE_COLOR, fontweight="bold", zorder=6)
        for k in np.flatnonzero(np.isnan(rms)):
            st = row("drop_lowest", fams[k])
            tag = "n/a" if st is None or st.status == "not_applicable" else "FAILED"
            ax.text(x[k], 0.0, tag, ha="center", va="bottom", fontsize=7, rotation=90,
                    color="tab:red" if tag == "FAILED" else "0.4")
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        ax.set_xticks(x, fams, rotation=30, ha="right", fontsize=7.5)
        ax.set_ylabel(label, fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(True, axis="y", color="0.88", linewidth=0.5)
        ax.set_axisbelow(True)
        low = float(np.nanmin(np.concatenate([clip(mean) - np.where(err_ok, np.nan_to_num(std), 0.0), [0.0]])))
        ax.set_ylim(min(0.0, low * 1.1, -0.02 * lim), lim * 1.15)
    h, lab = axes[0].get_legend_handles_labels()
    if any(r.status == "degenerate" for r in mt[mt.protocol == "drop_lowest"].itertuples(index=False)):
        h.append(Patch(facecolor="white", edgecolor="black", hatch="xx", label="degenerate result (see report)"))
        lab.append("degenerate result (see report)")
    fig.legend(h, lab, loc="outside lower center", ncols=4, fontsize=7.5, frameon=False)
    low = float(np.min(c.map.line_speeds))
    fig.suptitle(f"Extrapolation to the lowest speed line ({jplot.speed_label(low, c.map.meta.speed_unit)}) "
                 f"fitted without it — {map_label(c.map)}\n(bars beyond {BAR_CLIP_MEDIANS:g} x the panel's median "
                 "are clipped, their value printed)", fontsize=9.5)
    return fig


# ---- turbines ---------------------------------------------------------------------------------------
def turbine_family_figure(c, family: str) -> Figure:
    """Turbine analogue of :func:`family_map_figure`: flow and efficiency against expansion ratio and
    efficiency against blade-speed ratio U/C, measured (markers, colour = speed) and fitted (lines in
    the same colours, line style = vane position), with lines extrapolated to 10/30/60 % of the top
    speed down to expansion ratio 1.05 (dashed)."""
    import matplotlib

    m: TurbineMap = c.map
    fig = _fig(15.0, 5.0)
    ax_f, ax_e, ax_u = fig.subplots(1, 3)
    jplot.plot_turbine_map(m, (ax_f, ax_e), legend=False, title="")
    cv = family_curves(c, family)
    vane_of_line = np.asarray(m.line_vanes)
    vanes = np.unique(vane_of_line)
    has_vane = m.vane_position is not None
    multi_vane = has_vane and vanes.size > 1
    speeds = np.asarray(m.line_speeds, float)
    top = float(speeds.max())
    cm = matplotlib.colormaps[jplot.TURBINE_CMAP]
    lo_s, hi_s = float(speeds.min()), float(speeds.max())

    def colour(sp):
        return cm(0.08 + 0.8 * ((sp - lo_s) / (hi_s - lo_s) if hi_s > lo_s else 0.0))

    def style(v):
        if v is None or not multi_vane:
            return "-"
        k = int(np.searchsorted(vanes, v))
        return jplot.VANE_STYLES[k % len(jplot.VANE_STYLES)]

    has_uc = bool(cv) and cv.get("uc_measured") is not None
    if has_uc and m.efficiency is not None:
        uc = cv["uc_measured"]
        ok = (np.asarray(m.efficiency) > 0) & np.isfinite(uc)
        for i in range(m.n_lines):
            idx = np.flatnonzero((np.asarray(m.line) == i) & ok)
            ax_u.plot(uc[idx], np.asarray(m.efficiency)[idx], linestyle="none", marker="o", markersize=3.2,
                      color=colour(speeds[i]))
        if np.any(ok):
            ax_u.set_xlim(0.0, max(1.2, 1.3 * float(np.max(uc[ok]))))
    if cv:
        r = cv["ratio"]
        for sp, v, q, e, ucl in cv["lines"]:
            ax_f.plot(r, q, color=colour(sp), linestyle=style(v), linewidth=1.1)
            if e is not None:
                ax_e.plot(r, e, color=colour(sp), linestyle=style(v), linewidth=1.1)
                if ucl is not None:
                    ax_u.plot(ucl, e, color=colour(sp), linestyle=style(v), linewidth=1.1)
        cols = dict(zip(EXTRAPOLATION_FRACTIONS, EXTRAP_COLORS))
        for frac, sp, v, q, e, ucl in cv["extrapolated"]:
            col = cols[frac]
            ax_f.plot(r, q, color=col, linestyle="--", linewidth=1.3)
            if e is not None:
                ax_e.plot(r, e, color=col, linestyle="--", linewidth=1.3)
                if ucl is not None:
                    ax_u.plot(ucl, e, color=col, linestyle="--", linewidth=1.3)
    else:
        ax_f.text(0.5, 0.5, "\n".join(jplot.textwrap.wrap(f"{family}: {_failure_text(c, family)}", 40)),
                  transform=ax_f.transAxes, ha="center", va="center", color="tab:red", fontsize=8)
    q = np.asarray(m.flow, float)
    span = float(q.max() - min(0.0, q.min()))
    ax_f.set_ylim(min(0.0, float(q.min())) - 0.05 * span, float(q.max()) + 0.12 * span)
    ax_e.set_ylim(0.0, 1.02)
    ax_u.set_ylim(0.0, 1.02)
    ax_u.set_xlabel("blade speed ratio U/C [-]")
    ax_u.set_ylabel(jplot.axis_label("efficiency", m))
    ax_u.set_title("efficiency vs U/C", fontsize=9)
    ax_u.grid(True, color="0.85", linewidth=0.6)
    if not has_uc:
        ax_u.text(0.5, 0.5, "no U/C (the fit gives no blade speed ratio)", transform=ax_u.transAxes,
                  ha="center", va="center", color="0.4")
    handles = [Line2D([], [], color="0.3", marker="o", linestyle="none", markersize=3.5,
                      label="measured (colour = speed)"),
               Line2D([], [], color="0.3", linewidth=1.1, label="fitted on all points")]
    handles += [Line2D([], [], color=col, linestyle="--", label=speed_fraction_label(f, f * top, m))
                for f, col in zip(EXTRAPOLATION_FRACTIONS, EXTRAP_COLORS)]
    if multi_vane:
        handles += [Line2D([], [], color="0.3", linestyle=jplot.VANE_STYLES[k % len(jplot.VANE_STYLES)],
                           label=f"vane {v:.2f}") for k, v in enumerate(vanes)]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(6, len(handles)), fontsize=7.5, frameon=False)
    fig.suptitle(f"{family} — {map_label(m)}\n{_subtitle(c, family)}", fontsize=9)
    return fig


# ---- writing ------------------------------------------------------------------------------------------
def figure_names(c) -> list[str]:
    """File names of every figure of a comparison, the most expensive first (for parallel rendering)."""
    names = []
    if isinstance(c.map, CompressorMap):
        names.append("map_all_families.png")
    names.append("residuals.png")
    names += [family_figure_name(fam) for fam in c.families]
    if "drop_lowest" in c.plans and c.plans["drop_lowest"].applicable:
        names.append("drop_lowest_errors.png")
    return names


def figure_by_name(c, name: str) -> Figure:
    """The figure called ``name`` (one of :func:`figure_names`)."""
    if name == "map_all_families.png":
        return families_grid_figure(c)
    if name == "residuals.png":
        return residuals_figure(c)
    if name == "drop_lowest_errors.png":
        return drop_lowest_figure(c)
    for fam in c.families:
        if name == family_figure_name(fam):
            return family_map_figure(c, fam) if isinstance(c.map, CompressorMap) else turbine_family_figure(c, fam)
    raise KeyError(f"no figure '{name}' (expected one of: {', '.join(figure_names(c))})")


def figures(c) -> dict[str, Figure]:
    """``{file name: Figure}`` of every figure of a comparison."""
    return {name: figure_by_name(c, name) for name in figure_names(c)}


def write_figures(c, folder, *, dpi: float = DPI, overwrite: bool = False) -> list[Path]:
    """Save every figure of :func:`figures` as PNG in ``folder``; returns the paths written."""
    folder = Path(folder)
    written = []
    for name, fig in figures(c).items():
        written.append(jplot.save_figure(fig, folder / name, dpi=dpi, overwrite=overwrite))
    return written
