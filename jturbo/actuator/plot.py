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
        ax[2].plot(x, np.asarray(spring_force_N(p, x, consts)), style, label=lab)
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


def plot_control_structure(*, reference_model: bool = True,
                           title="Boost control structure (thesis Fig. 4.15)") -> Figure:
    """Block diagram of the boost controller as simulated by :func:`jturbo.actuator.closed_loop.simulate_boost_loop`.

    Thesis Fig. 4.15: static feed-forward PWM(p_ref, N), gain-scheduled PID on the boost error (derivative
    on the filtered process variable), voltage compensator (4.12) in front of the actuator, supply voltage
    as the disturbance. ``reference_model=True`` adds jturbo's reference-model block (drawn dashed: not in
    the thesis): the PID follows the FOPDT response the feed-forward step is expected to produce, not the
    raw step, so it does not fight the feed-forward (without it the lambda-tuned loop overshoots reference
    steps by 7-26 kPa in simulation).
    """
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    ax = fig.add_subplot()
    ax.set_xlim(0, 10.4)
    ax.set_ylim(0, 4.2)
    ax.axis("off")

    def block(x, y, w, h, text, dashed=False, color="#e8eef7"):
        ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.03", linewidth=1.2,
                                    linestyle="--" if dashed else "-", facecolor="white" if dashed else color,
                                    edgecolor="0.2"))
        ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=8.5)

    def arrow(p0, p1, text=None, offset=(0.0, 0.12)):
        ax.add_patch(FancyArrowPatch(p0, p1, arrowstyle="-|>", mutation_scale=11, linewidth=1.0, color="0.15"))
        if text:
            ax.text((p0[0] + p1[0]) / 2 + offset[0], (p0[1] + p1[1]) / 2 + offset[1], text, ha="center",
                    va="bottom", fontsize=8)

    def summing(x, y):
        ax.add_patch(FancyBboxPatch((x - 0.13, y - 0.13), 0.26, 0.26, boxstyle="circle,pad=0", facecolor="white",
                                    edgecolor="0.2"))
        ax.text(x, y, "+", ha="center", va="center", fontsize=9)

    y_main = 1.6
    block(2.2, 3.0, 2.0, 0.7, "feed-forward\nPWM(p_ref, N)")
    if reference_model:
        block(1.0, 1.25, 1.4, 0.7, "reference model\n(FOPDT, jturbo)", dashed=True)
        arrow((0.25, y_main), (1.0, y_main), "p_ref")
        arrow((2.4, y_main), (2.95, y_main))
    else:
        arrow((0.25, y_main), (2.95, y_main), "p_ref")
    ax.plot([0.6, 0.6, 2.2], [y_main, 3.35, 3.35], color="0.15", linewidth=1.0)
    arrow((2.0, 3.35), (2.2, 3.35))
    summing(3.08, y_main)
    block(3.5, 1.25, 1.7, 0.7, "gain-scheduled PID\n(4.14)-(4.15), D on PV")
    arrow((3.21, y_main), (3.5, y_main), "e")
    summing(5.65, y_main)
    arrow((5.2, y_main), (5.52, y_main))
    ax.plot([4.2, 5.65], [3.35, 3.35], color="0.15", linewidth=1.0)
    arrow((5.65, 3.35), (5.65, y_main + 0.13))
    block(6.0, 1.25, 1.45, 0.7, "voltage\ncompensator (4.12)")
    arrow((5.78, y_main), (6.0, y_main), "PWM", offset=(0.0, 0.38))
    block(7.85, 1.25, 1.15, 0.7, "actuator\n(wastegate)")
    arrow((7.45, y_main), (7.85, y_main), "PWM'", offset=(0.0, 0.38))
    block(9.3, 1.25, 0.95, 0.7, "engine /\nturbo")
    arrow((9.0, y_main), (9.3, y_main), "x")
    ax.text(6.72, 0.45, "supply voltage U\n(disturbance)", ha="center", va="center", fontsize=8)
    arrow((6.72, 0.75), (6.72, 1.25))
    ax.plot([6.72, 8.42], [0.95, 0.95], color="0.15", linewidth=1.0)  # U also drives the valve (U/12 PWM)
    arrow((8.42, 0.95), (8.42, 1.25))
    # measured boost pressure back to the summing junction (and the PID's derivative on PV)
    ax.plot([10.25, 10.35, 10.35, 3.08], [y_main, y_main, 0.25, 0.25], color="0.15", linewidth=1.0)
    arrow((3.08, 0.25), (3.08, y_main - 0.13))
    ax.text(3.22, 0.55, "-", fontsize=11, ha="center")
    ax.text(9.0, 0.32, "p_boost (measured)", fontsize=8, ha="center")
    _title(fig, title + ("  — dashed: jturbo addition" if reference_model else ""), False)
    return fig
