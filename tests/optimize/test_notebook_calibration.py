"""notebooks/calibration_optimisation.ipynb executes top to bottom (nbclient): it reads the committed
result folder of the study-2 run (studies/results/bsfc_min) and draws its four figures."""

from __future__ import annotations

import json
import re

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "calibration_optimisation.ipynb"
RESULT = REPO / "studies" / "results" / "bsfc_min" / "result.json"


def test_notebook_calibration_executes_and_shows_the_committed_study():
    run = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=300)
    assert run.n_images >= 4
    result = json.loads(RESULT.read_text())
    for c in result["cases"]:
        m = re.search(rf"{c['case']}: BSFC [\d.]+ -> [\d.]+ g/kWh \(([-+\d.]+) %\)", run.text)
        assert m and abs(float(m.group(1)) - c["change_pct"]) < 0.006
    assert "TLF fit (3.6): alpha =" in run.text and "multistart:" in run.text
