"""notebooks/wiebe_identification.ipynb executes top to bottom (nbclient) and shows the expected results."""

from __future__ import annotations

import pytest
from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "wiebe_identification.ipynb"


@pytest.mark.slow
def test_notebook_executes():
    # generous cell timeout: the first cell that fits compiles the single-zone solver (~15 s on an idle
    # 2-core machine, several times that on a loaded one)
    text = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=300).text
    assert "pegging offset detected and corrected" in text
    assert "rmse_kPa" in text and "| n |" in text and "[1/rpm]" in text
