"""notebooks/compressor_families.ipynb runs top to bottom (nbclient) and shows every grey-box family."""

from __future__ import annotations

import nbformat
from testpaths import REPO
from nbclient import NotebookClient

NOTEBOOK = REPO / "notebooks" / "compressor_families.ipynb"


def test_compressor_families_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in outputs)
    for family in ("canova", "jensen_kristensen", "mueller", "zslm", "ellipse"):
        assert family in text
    assert "pressure_ratio" in text and "efficiency" in text
    assert "notebook ran in" in text
    assert any("image/png" in o.get("data", {}) for o in outputs)
