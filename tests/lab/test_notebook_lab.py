"""notebooks/extrapolation_lab.ipynb runs top to bottom (nbclient) and shows the Moraal study."""

from __future__ import annotations

from notebook_run import run_notebook
from testpaths import JAX_CACHE, REPO

NOTEBOOK = REPO / "notebooks" / "extrapolation_lab.ipynb"
CACHE = JAX_CACHE


def test_extrapolation_lab_notebook_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("JTURBO_JAX_CACHE", str(CACHE))  # shares compiled solvers with the other lab tests
    monkeypatch.setenv("MPLBACKEND", "Agg")
    run = run_notebook(NOTEBOOK, tmp_path, timeout=300)
    text = run.text
    assert "studied:" in text and "metric rows" in text and "drop_lowest" in text
    assert "notebook ran in" in text
    assert run.n_images == 2
    assert not list(tmp_path.iterdir())  # the notebook writes no files
