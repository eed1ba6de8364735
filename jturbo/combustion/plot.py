"""Plots of cylinder-pressure analysis: p-theta, log p - log V, heat release, fit overlays.

Every function draws on a given :class:`matplotlib.axes.Axes` (or creates a figure with
``matplotlib.figure.Figure`` when none is passed - no pyplot state, so it works under Agg and in
threads) and returns the axes. Pressures are drawn in bar, angles in deg. This module reads no files
and computes nothing beyond unit conversions and the slider-crank volume.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from jturbo.combustion.geometry import volume


def _axes(ax: Axes | None, nrows: int = 1, **kw):
    if ax is not None:
        return ax
    fig = Figure(figsize=kw.pop("figsize", (7.0, 4.5 if nrows == 1 else 6.5)), layout="constrained")
    if nrows == 1:
        return fig.add_subplot(1, 1, 1)
    return fig.subplots(nrows, 1, sharex=True, gridspec_kw={"height_ratios": [3] + [1] * (nrows - 1)})


def plot_pressure(theta_deg, p_Pa, *, ax: Axes | None = None, label: str = "measured", **style) -> Axes:
    """Cylinder pressure [bar] vs crank angle [deg]."""
    ax = _axes(ax)
    ax.plot(np.asarray(theta_deg), np.asarray(p_Pa) / 1e5, label=label, **({"lw": 1.2} | style))
    ax.set_xlabel("crank angle [deg ATDC]")
    ax.set_ylabel("cylinder pressure [bar]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return ax


def plot_trace(trace, *, ax: Axes | None = None, **style) -> Axes:
    """p-theta of a :class:`~jturbo.traces.PressureTrace` (every cycle of a multi-cycle trace)."""
    ax = _axes(ax)
    if trace.cycle is None:
        plot_pressure(trace.crank_angle_deg, trace.pressure_Pa, ax=ax, label=trace.name or "trace", **style)
    else:
        for k in np.unique(np.asarray(trace.cycle)):
            c = trace.select_cycle(int(k))
            plot_pressure(c.crank_angle_deg, c.pressure_Pa, ax=ax, label=f"cycle {int(k)}", **({"lw": 0.6} | style))
    ax.set_title(f"{trace.name or 'trace'} ({trace.pressure_reference})")
    return ax


def plot_log_pv(theta_deg, p_Pa, geometry, *, ax: Axes | None = None, label: str = "measured",
                compression_ratio=None, **style) -> Axes:
    """log p - log V diagram (pressure [bar] vs volume [dm^3], both log scales); only p > 0 is drawn."""
    ax = _axes(ax)
    V = np.asarray(volume(np.asarray(theta_deg), geometry, compression_ratio)) * 1e3
    p = np.asarray(p_Pa) / 1e5
    m = p > 0
    ax.loglog(V[m], p[m], label=label, **({"lw": 1.0} | style))
    ax.set_xlabel("cylinder volume [dm$^3$]")
    ax.set_ylabel("cylinder pressure [bar]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return ax


def plot_heat_release(analysis, *, ax: Axes | None = None, wiebe_fit=None) -> Axes:
    """Apparent heat-release rate [J/deg] (left) and burned fraction (right) of a
    :class:`~jturbo.combustion.heat_release.HeatReleaseAnalysis`; CA10/50/90 marked; optional Wiebe
    overlay (a :class:`~jturbo.combustion.fit.WiebeCurveFit` or :class:`~jturbo.combustion.fit.PressureFit`)."""
    ax = _axes(ax)
    th = analysis.theta_deg
    ax.plot(th, analysis.hrr_J_deg, color="C0", lw=1.0, label="apparent HRR")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("crank angle [deg ATDC]")
    ax.set_ylabel("heat-release rate [J/deg]", color="C0")
    ax2 = ax.twinx()
    ax2.plot(th, analysis.burned_fraction, color="C1", lw=1.2, label="burned fraction (apparent)")
    for name, a in analysis.burn_angles_deg.items():
        if np.isfinite(a):
            ax2.axvline(a, color="C1", lw=0.6, ls=":")
            ax2.text(a, 1.02, name, rotation=90, fontsize=7, ha="center", va="bottom", color="C1")
    if wiebe_fit is not None:
        from jturbo.combustion.wiebe import burn_rate, burned_fraction

        w = wiebe_fit.wiebe
        tdc = float(getattr(getattr(wiebe_fit, "params", None), "tdc_offset_deg", 0.0))
        ax2.plot(th, np.asarray(burned_fraction(w, th - tdc)), color="C3", lw=1.0, ls="--", label="Wiebe fit")
        q = getattr(wiebe_fit, "q_total_J", None)
        if q is None and hasattr(wiebe_fit, "params"):
            q = float(wiebe_fit.params.q_total_J)
        if q is not None:
            ax.plot(th, q * np.asarray(burn_rate(w, th - tdc)), color="C2", lw=1.0, ls="--", label="Wiebe rate")
    ax2.set_ylim(-0.05, 1.15)
    ax2.set_ylabel("burned fraction [-]", color="C1")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="center right", fontsize=8)
    ax.grid(True, alpha=0.3)
    return ax


def plot_pressure_fit(fit, *, axes=None) -> tuple[Axes, Axes]:
    """Measured and single-zone-model pressure (top) and the residual [kPa] (bottom) of a
    :class:`~jturbo.combustion.fit.PressureFit`."""
    if axes is None:
        axes = _axes(None, nrows=2)
    top, bottom = axes
    top.plot(fit.theta_deg, fit.p_meas_Pa / 1e5, "k.", ms=2.0, label="measured")
    top.plot(fit.theta_deg, fit.p_fit_Pa / 1e5, "C3-", lw=1.0,
             label=f"{fit.model} Wiebe + single zone (RMSE {fit.rmse_Pa / 1e3:.1f} kPa, R$^2$ {fit.r2:.5f})")
    top.set_ylabel("cylinder pressure [bar]")
    top.grid(True, alpha=0.3)
    top.legend(fontsize=8)
    p = fit.params
    top.set_title(f"CR$_{{eff}}$ {p.compression_ratio:.2f}, pegging {p.pegging_offset_Pa / 1e5:+.3f} bar, "
                  f"TDC offset {p.tdc_offset_deg:+.2f} deg", fontsize=9)
    bottom.plot(fit.theta_deg, (fit.p_fit_Pa - fit.p_meas_Pa) / 1e3, "C0-", lw=0.8)
    bottom.axhline(0.0, color="k", lw=0.5)
    bottom.set_xlabel("crank angle [deg ATDC]")
    bottom.set_ylabel("model - measured [kPa]")
    bottom.grid(True, alpha=0.3)
    return top, bottom


def plot_burn_fit(fit, *, ax: Axes | None = None) -> Axes:
    """Data and Wiebe curve of a :class:`~jturbo.combustion.fit.WiebeCurveFit` (burned fraction or HRR)."""
    ax = _axes(ax)
    ax.plot(fit.theta_deg, fit.y, "k.", ms=2.5, label="data")
    ax.plot(fit.theta_deg, fit.y_fit, "C3-", lw=1.2, label=f"{fit.model} Wiebe (RMSE {fit.rmse:.3g}, R$^2$ {fit.r2:.4f})")
    ax.set_xlabel("crank angle [deg ATDC]")
    ax.set_ylabel("burned fraction [-]" if fit.target == "burned" else "heat-release rate [J/deg]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax
