"""Execute a notebook top to bottom (nbclient) for the notebook tests; one place for the shared steps."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import nbformat
from nbclient import NotebookClient


@dataclass
class NotebookRun:
    outputs: list  # every output of every code cell
    text: str  # their stream text and text/plain data, joined
    n_images: int  # outputs with a PNG
    seconds: float


def run_notebook(path: Path, workdir: Path, timeout: int) -> NotebookRun:
    """Run ``path`` with ``workdir`` as its working folder (``timeout`` seconds per cell); fails the test
    with the first error's name and value if any cell raised."""
    nb = nbformat.read(path, as_version=4)
    t0 = time.perf_counter()
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(workdir)}}).execute()
    seconds = time.perf_counter() - t0
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}" if errors else ""
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in outputs)
    n_images = sum("image/png" in o.get("data", {}) for o in outputs)
    print(f"\n{path.name} executed in {seconds:.1f} s")
    return NotebookRun(outputs, text, n_images, seconds)
