"""notebooks/compressor_families.ipynb runs top to bottom (nbclient) and shows every grey-box family."""

from __future__ import annotations

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "compressor_families.ipynb"


def test_compressor_families_notebook_executes(tmp_path):
    run = run_notebook(NOTEBOOK, tmp_path, timeout=600)
    text = run.text
    for family in ("canova", "jensen_kristensen", "mueller", "zslm", "ellipse"):
        assert family in text
    assert "pressure_ratio" in text and "efficiency" in text
    assert "notebook ran in" in text
    assert run.n_images >= 1
