"""notebooks/extrapolation_lab.ipynb runs top to bottom (nbclient) and shows the Moraal study."""

from __future__ import annotations

import time

import nbformat
import pytest
from testpaths import REPO
from nbclient import NotebookClient

NOTEBOOK = REPO / "notebooks" / "extrapolation_lab.ipynb"
CACHE = REPO / ".pytest_cache" / "jturbo-jax"


def test_extrapolation_lab_notebook_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("JTURBO_JAX_CACHE", str(CACHE))  # shares compiled solvers with the other lab tests
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    t0 = time.perf_counter()
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    elapsed = time.perf_counter() - t0
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in outputs)
    assert "studied:" in text and "metric rows" in text and "drop_lowest" in text
    assert "notebook ran in" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2
    assert not list(tmp_path.iterdir())  # the notebook writes no files
    print(f"notebook executed in {elapsed:.1f} s")
    if elapsed > 300:
        pytest.fail(f"the notebook took {elapsed:.0f} s")
