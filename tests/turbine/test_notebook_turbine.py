"""notebooks/turbine_families.ipynb executes without errors (nbclient), in well under a minute."""

from __future__ import annotations

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "turbine_families.ipynb"


def test_turbine_notebook_executes():
    run = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=240)
    assert "SYNTHETIC" in run.text and "failed checks: []" in run.text
    assert run.n_images >= 1
