"""notebooks/multizone_diesel.ipynb executes top to bottom (nbclient) and shows the expected results."""

from __future__ import annotations

import re

import pytest
from notebook_run import run_notebook
from testpaths import JAX_CACHE, REPO

NOTEBOOK = REPO / "notebooks" / "multizone_diesel.ipynb"


@pytest.mark.slow
def test_notebook_executes(monkeypatch):
    # the kernel inherits the environment: share the compilation cache of tests/engine/test_calibrate.py
    monkeypatch.setenv("JTURBO_JAX_CACHE", str(JAX_CACHE))
    # generous cell timeout: the calibration cell compiles the cycle's Jacobian inside the LM loop
    # (a minute or two on an idle 2-core machine, several times that on a loaded one)
    run = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=1500)
    assert run.n_images >= 4
    assert "defaults used:" in run.text and "injector_holes" in run.text
    no_soi = [float(x) for x in re.search(r"SOI sweep NO \[ppm\]: \[([^\]]*)\]", run.text).group(1).split(",")]
    no_egr = [float(x) for x in re.search(r"EGR sweep NO \[ppm\]: \[([^\]]*)\]", run.text).group(1).split(",")]
    assert all(a > b for a, b in zip(no_soi, no_soi[1:]))  # NO falls as SOI is retarded
    assert all(a > b for a, b in zip(no_egr, no_egr[1:]))  # NO falls with EGR
    assert "pressure_rmse_pct_pmax" in run.text
