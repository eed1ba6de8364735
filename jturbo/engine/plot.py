"""Figures of one engine cycle (matplotlib; no computation beyond unit changes): pressure over crank angle
and p-V (measured vs predicted when a trace is given), heat-release rate, zone temperatures, NO and soot."""

from __future__ import annotations

import numpy as np


def _fig(nrows=1, ncols=1, **kw):
    import matplotlib.pyplot as plt

    return plt.subplots(nrows, ncols, **kw)


def plot_pressure(res, theta_meas=None, p_meas_Pa=None):
    """p(theta) and log p - log V of the cycle; the measured (pegged) trace on top when given."""
    fig, (a1, a2) = _fig(1, 2, figsize=(11, 4.2))
    th, p, V = np.asarray(res.theta_deg), np.asarray(res.p_Pa) / 1e5, np.asarray(res.V_m3) * 1e6
    a1.plot(th, p, label="predicted")
    a2.loglog(V, p, label="predicted")
    if theta_meas is not None:
        tm = np.asarray(theta_meas)
        m = (tm >= th[0]) & (tm <= th[-1])
        pm = np.asarray(p_meas_Pa)[m] / 1e5
        a1.plot(tm[m], pm, "k.", ms=2, label="measured (pegged)")
        a2.loglog(np.interp(tm[m], th, V), pm, "k.", ms=2, label="measured (pegged)")
    a1.set(xlabel="crank angle [deg ATDC]", ylabel="cylinder pressure [bar]")
    a2.set(xlabel="volume [cm^3]", ylabel="cylinder pressure [bar]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend()
    fig.tight_layout()
    return fig


def plot_heat_release(res, theta_meas=None, hrr_meas=None, hrr_pred_apparent=None):
    """Chemical heat-release rate of the model [J/deg] and, with a trace, the apparent heat-release rates
    (spec 04 §4.2) of the measured and of the predicted pressure."""
    fig, ax = _fig(figsize=(7, 4.2))
    th = np.asarray(res.theta_deg)
    ax.plot(th, np.asarray(res.hrr_J_deg), label="model: chemical (LHV x burn rate)")
    if theta_meas is not None:
        ax.plot(theta_meas, hrr_meas, "k", lw=1, label="measured: apparent")
        ax.plot(theta_meas, hrr_pred_apparent, "--", lw=1, label="predicted: apparent")
    ax.set(xlabel="crank angle [deg ATDC]", ylabel="heat-release rate [J/deg]", xlim=(-40, 100))
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def plot_zones(res, n_parcels: int):
    """Zone temperatures (bulk, unburned and burned parcel sub-zones, mean) and the NO and soot histories."""
    fig, (a1, a2) = _fig(1, 2, figsize=(11, 4.2))
    th, Tz = np.asarray(res.theta_deg), np.asarray(res.T_zones_K)
    a1.plot(th, Tz[:, 0], "b", label="bulk")
    for k in range(n_parcels):
        a1.plot(th, Tz[:, 1 + k], "g", lw=0.7, label="unburned parcels" if k == 0 else None)
        a1.plot(th, Tz[:, 1 + n_parcels + k], "r", lw=0.7, label="burned parcels" if k == 0 else None)
    a1.plot(th, np.asarray(res.T_mean_K), "k", lw=2, label="mean")
    a1.set(xlabel="crank angle [deg ATDC]", ylabel="temperature [K]", xlim=(-40, th[-1]))
    a2.plot(th, np.asarray(res.no_ppm_history), "C3")
    a2.set(xlabel="crank angle [deg ATDC]", ylabel="NO [ppm]", xlim=(-40, th[-1]))
    b = a2.twinx()
    b.plot(th, np.asarray(res.soot_kg_history) * 1e6, "C7")
    b.set_ylabel("soot [mg per cycle]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    a1.legend()
    fig.tight_layout()
    return fig
