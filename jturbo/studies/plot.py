"""Figures of a calibration study (the style of thesis Figures 3.16-3.20 / 2.37-2.40), from the result
object of :func:`jturbo.studies.run.run_study` (or its ``result.json``): matplotlib only, no model.

* :func:`controls_figure` -- base vs optimised controls per case (grouped bars),
* :func:`outputs_figure` -- base vs optimised objective, torque and TLF per case (bars; objective change in %),
* :func:`margins_figure` -- constraint margins at the optimum per case (% of the limit; 0 = active),
* :func:`convergence_figure` -- objective and KKT residual per SQP iteration, one line per case.
"""

from __future__ import annotations

import numpy as np

_BASE, _OPT = "#8c8c8c", "#1f77b4"


def _names(result):
    return [c["case"] for c in result["cases"]]


def _bars(ax, names, base, opt, ylabel):
    x = np.arange(len(names))
    ax.bar(x - 0.2, base, 0.4, color=_BASE, label="base")
    ax.bar(x + 0.2, opt, 0.4, color=_OPT, label="optimised")
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)


def controls_figure(result):
    import matplotlib.pyplot as plt

    cases = result["cases"]
    ctl = list(cases[0]["controls_opt"])
    fig, axes = plt.subplots(1, len(ctl), figsize=(4 * len(ctl), 3.4), squeeze=False)
    for ax, n in zip(axes[0], ctl):
        _bars(ax, _names(result), [c["controls_base"][n] for c in cases], [c["controls_opt"][n] for c in cases], n)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{result['study']}: base and optimised controls")
    fig.tight_layout()
    return fig


def outputs_figure(result):
    import matplotlib.pyplot as plt

    cases = result["cases"]
    obj = cases[0]["objective"]
    panels = [(obj, obj)] + [(k, k) for k in ("torque_Nm", "tlf") if k != obj and k in cases[0]["outputs_opt"]]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.4), squeeze=False)
    for ax, (k, label) in zip(axes[0], panels):
        b = [c["outputs_base"][k] for c in cases]
        o = [c["outputs_opt"][k] for c in cases]
        _bars(ax, _names(result), b, o, label)
        lo = np.nanmin([v for v in b + o if v is not None])
        hi = np.nanmax([v for v in b + o if v is not None])
        ax.set_ylim(max(0.0, lo - 0.15 * (hi - lo + 1e-12) - 0.05 * abs(lo)), hi + 0.1 * (hi - lo + 1e-12))
        if k == obj:
            for i, c in enumerate(cases):
                if c["change_pct"] is not None:
                    ax.annotate(f"{c['change_pct']:+.1f} %", (i + 0.2, c["objective_opt"]), ha="center",
                                va="bottom", fontsize=7)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{result['study']}: base and optimised outputs")
    fig.tight_layout()
    return fig


def margins_figure(result):
    import matplotlib.pyplot as plt

    cases = result["cases"]
    cons = [c["name"] for c in cases[0]["constraints"]]
    fig, ax = plt.subplots(figsize=(1.6 * len(cases) + 3, 3.4))
    x = np.arange(len(cases))
    w = 0.8 / max(1, len(cons))
    for j, n in enumerate(cons):
        m = [next(k for k in c["constraints"] if k["name"] == n)["margin_pct"] for c in cases]
        m = [np.nan if v is None else v for v in m]
        ax.bar(x - 0.4 + w * (j + 0.5), m, w, label=n)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, _names(result), rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("margin to the limit [% of limit]")
    ax.legend(fontsize=8)
    ax.set_title("constraint margins at the optimum (0: active, < 0: violated)")
    fig.tight_layout()
    return fig


def convergence_figure(result, histories):
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    for c, h in zip(result["cases"], histories):
        it = np.arange(len(h["objective"]))
        a1.plot(it, h["objective"], marker=".", label=c["case"])
        kkt = np.asarray(h["kkt"], float)
        a2.semilogy(it[1:], np.maximum(kkt[1:], 1e-16), marker=".", label=c["case"])
    a1.set_xlabel("SQP iteration")
    a1.set_ylabel(result["cases"][0]["objective"])
    a2.set_xlabel("SQP iteration")
    a2.set_ylabel("KKT residual (scaled)")
    a2.axhline(result["solver"]["tol"], color="k", ls="--", lw=0.8)
    a1.legend(fontsize=7)
    fig.suptitle("convergence history")
    fig.tight_layout()
    return fig
