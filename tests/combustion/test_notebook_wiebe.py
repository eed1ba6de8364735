"""notebooks/wiebe_identification.ipynb executes top to bottom (nbclient) and shows the expected results."""

from __future__ import annotations

import time

import nbformat
import pytest
from testpaths import REPO
from nbclient import NotebookClient

NOTEBOOK = REPO / "notebooks" / "wiebe_identification.ipynb"


@pytest.mark.slow
def test_notebook_executes():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    t0 = time.perf_counter()
    # generous cell timeout: the first cell that fits compiles the single-zone solver (~15 s on an idle
    # 2-core machine, several times that on a loaded one)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    elapsed = time.perf_counter() - t0
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", ""))
                     for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    print(f"\nnotebook executed in {elapsed:.1f} s")
    assert "pegging offset detected and corrected" in text
    assert "rmse_kPa" in text and "| n |" in text and "[1/rpm]" in text
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
