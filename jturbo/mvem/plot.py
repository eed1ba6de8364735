"""Figures of MVEM transients and of the closed boost loop (matplotlib; no numerics).

- :func:`plot_transient` — the ``jturbo mvem simulate`` figure: boost (intercooler) and intake-manifold
  pressure, turbo speed, wastegate command and position, engine torque over time.
- :func:`plot_boost_loop` — a :class:`jturbo.mvem.boost_control.MvemLoopResult`: reference and boost,
  wastegate opening, PWM (controller output at 12 V and applied), supply voltage.
"""

from __future__ import annotations

import numpy as np


def _panels():
    """A figure of four stacked panels sharing the time axis."""
    import matplotlib.pyplot as plt

    return plt.subplots(4, 1, figsize=(8, 9), sharex=True)


def _finish(fig, ax, title: str):
    """Time label on the last panel, light grids, the title on the first panel, tight layout."""
    ax[-1].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    if title:
        ax[0].set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def plot_transient(res: dict, title: str = ""):
    """Figure (4 panels) from :func:`jturbo.mvem.transient.simulate_profile`'s result."""
    t, o, u = res["t"], res["outputs"], res["inputs"]
    fig, ax = _panels()
    for key, label in (("p_ic_Pa", "boost p_ic"), ("p_im_Pa", "intake manifold p_im")):
        if key in o:
            ax[0].plot(t, np.asarray(o[key]) * 1e-3, label=label)
    ax[0].set_ylabel("pressure [kPa]")
    ax[0].legend(loc="best")
    if "omega_tc_rad_s" in o:
        ax[1].plot(t, o["omega_tc_rad_s"], color="C2")
    ax[1].set_ylabel("turbo speed [rad/s]")
    if "wastegate" in u:
        ax[2].plot(t, u["wastegate"], "--", label="command")
    if "wastegate_position" in o:
        ax[2].plot(t, o["wastegate_position"], label="position")
    ax[2].set_ylabel("wastegate [-]\n(0 closed, 1 open)")
    ax[2].set_ylim(-0.05, 1.05)
    ax[2].legend(loc="best")
    if "torque_Nm" in o:
        ax[3].plot(t, o["torque_Nm"], color="C3")
    ax[3].set_ylabel("torque [N m]")
    return _finish(fig, ax, title)


def plot_boost_loop(res, title: str = ""):
    """Figure (4 panels) of a closed-loop run (:func:`jturbo.mvem.boost_control.simulate_loop`)."""
    fig, ax = _panels()
    ax[0].plot(res.t, res.p_ref, "k--", label="reference")
    ax[0].plot(res.t, res.p_boost, label="boost p_ic")
    ax[0].set_ylabel("pressure [kPa]")
    ax[0].legend(loc="best")
    ax[1].plot(res.t, res.wastegate)
    ax[1].set_ylabel("wastegate opening [-]")
    ax[2].plot(res.t, res.pwm12, label="controller (12 V)")
    ax[2].plot(res.t, res.pwm, label="applied (compensated)")
    ax[2].set_ylabel("PWM [%]")
    ax[2].legend(loc="best")
    ax[3].plot(res.t, res.volt)
    ax[3].set_ylabel("supply [V]")
    return _finish(fig, ax, title)
