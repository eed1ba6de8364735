"""notebooks/wastegate_actuator.ipynb executes top to bottom (nbclient) and prints the expected results."""

from __future__ import annotations

import re

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "wastegate_actuator.ipynb"


def test_notebook_actuator_executes():
    # generous cell timeout: each cell compiles a diffrax solve (seconds on an idle machine, several
    # times that on a loaded one)
    run = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=300)
    text = run.text
    assert "synthetic" in text
    assert run.n_images >= 3
    # the printed numbers are the model's, within the ranges the tests elsewhere assert
    unc = float(re.search(r"uncompensated: position shift ([\d.]+) %", text).group(1))
    comp = float(re.search(r"compensated:   position shift ([\d.]+) %", text).group(1))
    assert 8.0 < unc < 14.0 and comp < 1.0
    noise = float(re.search(r"chamber pressure std (\d+) Pa", text).group(1))
    assert 80 <= noise <= 120
    T = float(re.search(r"T = ([\d.]+) s, L", text).group(1))
    assert 0.2 < T < 1.0
