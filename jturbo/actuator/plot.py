"""Figures of the actuator chapter, in the style of thesis Figures 4.1, 4.9 and 4.11-4.17.

Every function takes plain arrays/results, builds a :class:`matplotlib.figure.Figure` (no pyplot state,
Agg-safe) and returns it; nothing here computes model results or reads files. Figures of synthetic
data say so in their title. Save with :func:`jturbo.plot.save_figure`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from jturbo.actuator.wastegate import effective_duty, spring_force_N, valve_cda_mm2, valve_p_pwm_kPa


def _title(fig, text, synthetic):
    fig.suptitle(text + ("  [SYNTHETIC data]" if synthetic else ""), fontsize=10)


def plot_validation(ts, sim: dict, *, title="Model validation (thesis Fig. 4.12)") -> Figure:
    """PWM; actuator and tank pressure (measured vs model); position (measured vs model)."""
    fig = Figure(figsize=(8.0, 7.0))
    ax = fig.subplots(3, 1, sharex=True)
    t = np.asarray(ts.time_s)
    ax[0].plot(t, ts["pwm_pct"], "k", lw=1)
    ax[0].set_ylabel("PWM [%]")
    if "supply_voltage_V" in ts:
        a2 = ax[0].twinx()
        a2.plot(t, ts["supply_voltage_V"], color="tab:gray", lw=0.8, ls=":")
        a2.set_ylabel("U [V]", color="tab:gray")
    for ch, col, lab in (("p_actuator_Pa", "tab:blue", "actuator"), ("p_tank_Pa", "tab:red", "tank")):
        if ch in ts:
            ax[1].plot(t, np.asarray(ts[ch]) / 1e3, color=col, lw=0.5, alpha=0.5, label=f"{lab} measured")
        ax[1].plot(sim["time_s"], np.asarray(sim[ch]) / 1e3, color=col, lw=1.5, ls="--", label=f"{lab} model")
    ax[1].set_ylabel("pressure [kPa]")
    ax[1].legend(fontsize=7, ncol=2)
    if "position_mm" in ts:
        ax[2].plot(t, ts["position_mm"], color="0.5", lw=0.5, label="measured")
    ax[2].plot(sim["time_s"], sim["position_mm"], "k--", lw=1.5, label="model")
    ax[2].set_ylabel("position [mm]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend(fontsize=7)
    _title(fig, f"{title}: {ts.meta.get('experiment', '')}", ts.is_synthetic)
    return fig


def plot_hysteresis(ts, sim: dict | None = None, *, consts=None, sim_dahl: dict | None = None,
                    title="Hysteresis check, slow up-down PWM ramp (thesis Fig. 4.9)") -> Figure:
    """Position and chamber pressure against PWM for the up and down branches of a ramp."""
    fig = Figure(figsize=(9.0, 4.0))
    ax = fig.subplots(1, 2)
    pwm = np.asarray(ts["pwm_pct"])
    d = np.gradient(pwm)
    up, down = d > 0, d < 0
    for a, ch, scale, lab in ((ax[0], "position_mm", 1.0, "position [mm]"),
                              (ax[1], "p_actuator_Pa", 1e-3, "actuator pressure [kPa]")):
        y = np.asarray(ts[ch]) * scale
        a.plot(pwm[up], y[up], ".", ms=1, color="tab:red", label="measured, up")
        a.plot(pwm[down], y[down], ".", ms=1, color="tab:blue", label="measured, down")
        for s, style, name in ((sim, "k-", "model"), (sim_dahl, "g--", "model + Dahl")):
            if s is not None:
                ys = np.asarray(s[ch]) * scale
                a.plot(pwm[up], ys[up], style, lw=1, label=f"{name}, up")
                a.plot(pwm[down], ys[down], style, lw=1, alpha=0.6, label=f"{name}, down")
        a.set_xlabel("PWM [%]")
        a.set_ylabel(lab)
    ax[0].legend(fontsize=7)
    _title(fig, title, ts.is_synthetic)
    return fig


def plot_static_maps(params: dict, consts, *, reference: dict | None = None, synthetic=True) -> Figure:
    """CdA(PWM) (4.9), p_PWM(PWM) (4.10) at 12 V, and the spring force (Fig. 4.11)."""
    fig = Figure(figsize=(11.0, 3.6))
    ax = fig.subplots(1, 3)
    pwm = np.linspace(0, 100, 201)
    u = np.asarray(effective_duty(pwm, 12.0, consts))
    x = np.linspace(0, consts.stroke_mm, 101)
    for p, style, lab in ((params, "k-", "identified"), (reference, "r--", "reference")):
        if p is None:
            continue
        ax[0].plot(pwm, np.asarray(valve_cda_mm2(p, u)), style, label=lab)
        ax[1].plot(pwm, np.asarray(valve_p_pwm_kPa(p, u)), style, label=lab)
        ax[2].plot(x, np.asarray(spring_force_N(p, x)), style, label=lab)
    ax[0].set(xlabel="PWM at 12 V [%]", ylabel="CdA [mm$^2$]", title="(4.9)")
    ax[1].set(xlabel="PWM at 12 V [%]", ylabel="p$_{PWM}$ [kPa]", title="(4.10)")
    ax[2].set(xlabel="position [mm]", ylabel="spring force [N]", title="spring (Fig. 4.11)")
    for a in ax:
        a.legend(fontsize=7)
    _title(fig, "Identified static characteristics", synthetic)
    fig.tight_layout()
    return fig


def plot_compensator(out: dict, *, synthetic=True,
                     title="Supply-voltage compensator (thesis Figs. 4.1 and 4.13)") -> Figure:
    """Voltage; chamber pressure and wastegate position without (solid) and with (dashed) compensator."""
    fig = Figure(figsize=(8.0, 6.5))
    ax = fig.subplots(3, 1, sharex=True)
    t = out["t"]
    ax[0].plot(t, out["volt"], "k")
    ax[0].set_ylabel("supply voltage [V]")
    a2 = ax[0].twinx()
    a2.plot(t, out["pwm_uncompensated"], color="tab:gray", lw=1)
    a2.plot(t, out["pwm_compensated"], color="tab:green", lw=1, ls="--")
    a2.set_ylabel("PWM [%]")
    ax[1].plot(t, out["p_act_uncompensated"] / 1e3, "k-", label="without compensator")
    ax[1].plot(t, out["p_act_compensated"] / 1e3, "g--", label="with compensator")
    ax[1].set_ylabel("actuator pressure [kPa]")
    ax[1].legend(fontsize=7)
    ax[2].plot(t, out["x_uncompensated"], "k-",
               label=f"without: shift {out['shift_uncompensated_pct_stroke']:.1f} % of stroke")
    ax[2].plot(t, out["x_compensated"], "g--",
               label=f"with: shift {out['shift_compensated_pct_stroke']:.2f} % of stroke")
    ax[2].set_ylabel("wastegate position [mm]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend(fontsize=7)
    _title(fig, title, synthetic)
    return fig


def plot_fopdt_fits(design, *, synthetic=True, title="FOPDT identification over the grid (4.13)") -> Figure:
    """Open-loop boost step responses of the design model and their FOPDT fits, one panel per speed."""
    from jturbo.actuator.control import fopdt_step_response

    P, Q = design.p_op.shape
    fig = Figure(figsize=(4.0 * Q, 3.6))
    ax = np.atleast_1d(fig.subplots(1, Q))
    t = design.step_t
    t_step = 0.5
    for j in range(Q):
        for i in range(P):
            y = design.step_y[i, j]
            K, T, L = design.fopdt[i, j]
            y0 = y[t <= t_step].mean()
            ax[j].plot(t, y, lw=1.5)
            ax[j].plot(t, np.asarray(fopdt_step_response(t, K, T, L, design.dpwm, y0, t_step)), "k:", lw=1)
            ax[j].text(t[-1], y[-1], f" {design.p_op[i, j]:.0f}", fontsize=7, va="center")
        ax[j].set(xlabel="time [s]", ylabel="boost [kPa]",
                  title=f"N = {float(design.schedule.n_grid[j]):.0f} rpm, dPWM = {design.dpwm:+.0f} %")
    _title(fig, title, synthetic)
    fig.tight_layout()
    return fig


def plot_boost_steps(res, *, synthetic=True, title="Boost pressure reference steps (thesis Fig. 4.16)") -> Figure:
    """Reference and boost pressure; controller output and applied PWM; wastegate position."""
    fig = Figure(figsize=(8.0, 6.5))
    ax = fig.subplots(3, 1, sharex=True)
    ax[0].plot(res.t, res.p_ref, "k--", lw=1, label="reference")
    ax[0].plot(res.t, res.p_boost, "tab:blue", lw=1.5, label="boost pressure")
    ax[0].set_ylabel("pressure [kPa]")
    ax[0].legend(fontsize=7)
    ax[1].plot(res.t, res.pwm12, "tab:gray", lw=1, label="PID + feed-forward (PWM at 12 V)")
    ax[1].plot(res.t, res.pwm, "tab:green", lw=1, label="applied PWM")
    ax[1].set_ylabel("PWM [%]")
    ax[1].legend(fontsize=7)
    ax[2].plot(res.t, res.x, "k")
    ax[2].set_ylabel("wastegate position [mm]")
    ax[2].set_xlabel("time [s]")
    _title(fig, title, synthetic)
    return fig


def plot_boost_voltage(res_comp, res_unc=None, *, synthetic=True,
                       title="Boost control under supply-voltage disturbance (thesis Fig. 4.17)") -> Figure:
    """Supply voltage; boost pressure with (and without) compensator; PWM."""
    fig = Figure(figsize=(8.0, 6.5))
    ax = fig.subplots(3, 1, sharex=True)
    ax[0].plot(res_comp.t, res_comp.volt, "k")
    ax[0].set_ylabel("supply voltage [V]")
    ax[1].plot(res_comp.t, res_comp.p_ref, "k--", lw=1, label="reference")
    ax[1].plot(res_comp.t, res_comp.p_boost, "tab:green", lw=1.5, label="with compensator")
    if res_unc is not None:
        ax[1].plot(res_unc.t, res_unc.p_boost, "tab:red", lw=1, label="without compensator")
    ax[1].set_ylabel("boost [kPa]")
    ax[1].legend(fontsize=7)
    ax[2].plot(res_comp.t, res_comp.pwm, "tab:green", lw=1, label="with compensator")
    if res_unc is not None:
        ax[2].plot(res_unc.t, res_unc.pwm, "tab:red", lw=1, label="without compensator")
    ax[2].set_ylabel("applied PWM [%]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend(fontsize=7)
    _title(fig, title, synthetic)
    return fig
