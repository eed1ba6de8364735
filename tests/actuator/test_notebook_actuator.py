"""notebooks/wastegate_actuator.ipynb executes top to bottom (nbclient) and prints the expected results."""

from __future__ import annotations

import re
import time

import nbformat
from testpaths import REPO
from nbclient import NotebookClient

NOTEBOOK = REPO / "notebooks" / "wastegate_actuator.ipynb"


def test_notebook_actuator_executes():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    t0 = time.perf_counter()
    # generous cell timeout: each cell compiles a diffrax solve (seconds on an idle machine, several
    # times that on a loaded one)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    elapsed = time.perf_counter() - t0
    print(f"\nnotebook executed in {elapsed:.1f} s")
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in outputs)
    assert "synthetic" in text
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 3
    # the printed numbers are the model's, within the ranges the tests elsewhere assert
    unc = float(re.search(r"uncompensated: position shift ([\d.]+) %", text).group(1))
    comp = float(re.search(r"compensated:   position shift ([\d.]+) %", text).group(1))
    assert 8.0 < unc < 14.0 and comp < 1.0
    noise = float(re.search(r"chamber pressure std (\d+) Pa", text).group(1))
    assert 80 <= noise <= 120
    T = float(re.search(r"T = ([\d.]+) s, L", text).group(1))
    assert 0.2 < T < 1.0
