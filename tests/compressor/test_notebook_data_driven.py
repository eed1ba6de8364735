"""notebooks/data_driven_families.ipynb runs top to bottom (nbclient) and reports what issue 5 asks for."""

from __future__ import annotations

import nbformat
from nbclient import NotebookClient
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "data_driven_families.ipynb"


def test_data_driven_families_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=900, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, errors[0].get("evalue") if errors else None
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in outputs)
    for family in ("mls", "mlp", "mlp_model1", "hybrid"):
        assert family in text
    assert "success fraction" in text and "cost quantiles" in text  # the multistart statistics
    assert "interior lines: RMS" in text  # the MLS leave-one-speed-line-out table
    assert "notebook ran in" in text
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 3
