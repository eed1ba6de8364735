"""Files of a study's result folder: ``result.json`` (the ``--json`` object plus the histories),
``cases.csv`` (one row per case: base and optimised controls and outputs, constraint values) and the four
figures of :mod:`jturbo.studies.plot` (``controls.png``, ``outputs.png``, ``margins.png``,
``convergence.png``), plus ``study.toml`` (the study as run). The folder itself is made by
:func:`jturbo.io.output_folder.output_folder` (the caller's job)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from jturbo.studies import plot
from jturbo.studies.spec import dumps_toml

FIGURES = ("controls.png", "outputs.png", "margins.png", "convergence.png")


def histories_json(histories) -> list[dict]:
    return [{k: [None if not np.isfinite(x) else float(x) for x in np.asarray(v, float)] for k, v in h.items()}
            for h in histories]


def write_result_folder(folder: Path, result: dict, histories, source: dict) -> list[str]:
    """Write the files listed in the module docstring into ``folder``; returns their names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    with open(folder / "result.json", "w") as fh:
        json.dump({**result, "histories": histories_json(histories)}, fh, indent=1)
    cases = result["cases"]
    ctl = list(cases[0]["controls_opt"])
    outs = list(cases[0]["outputs_opt"])
    cons = [c["name"] for c in cases[0]["constraints"]]
    with open(folder / "cases.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "converged", "kkt_residual", "iterations", "change_pct"]
                   + [f"{n}_base" for n in ctl] + [f"{n}_opt" for n in ctl]
                   + [f"{n}_base" for n in outs] + [f"{n}_opt" for n in outs]
                   + [f"{n}_value" for n in cons] + [f"{n}_limit" for n in cons] + [f"{n}_active" for n in cons])
        for c in cases:
            w.writerow([c["case"], c["converged"], c["kkt_residual"], c["iterations"], c["change_pct"]]
                       + [c["controls_base"][n] for n in ctl] + [c["controls_opt"][n] for n in ctl]
                       + [c["outputs_base"][n] for n in outs] + [c["outputs_opt"][n] for n in outs]
                       + [k["value"] for k in c["constraints"]] + [k["limit"] for k in c["constraints"]]
                       + [k["active"] for k in c["constraints"]])
    figs = (plot.controls_figure(result), plot.outputs_figure(result), plot.margins_figure(result),
            plot.convergence_figure(result, histories))
    for name, fig in zip(FIGURES, figs):
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
    (folder / "study.toml").write_text(dumps_toml(source))
    return ["result.json", "cases.csv", *FIGURES, "study.toml"]
