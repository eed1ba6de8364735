"""Execute a notebook top to bottom (nbclient) for the notebook tests; one place for the shared steps.

Every successful run also saves the executed notebook (outputs and figures) to ``build/notebooks/`` (git
ignores ``build/``), stamped with the SHA-256 of the committed notebook it was run from. The docs site shows
these copies (``tools/docs_hooks.py``), so ``make test`` executes each notebook once, for the test and the
site together; the docs build executes only a notebook whose copy is missing or was run from an older
version of it (docs/development.md, "Notebooks in the site").
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

import nbformat
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]
EXECUTED_DIR = REPO / "build" / "notebooks"  # executed copies, read by the docs build
STAMP_KEY = "jturbo_executed_from_sha256"  # notebook metadata key: the source notebook's digest


@dataclass
class NotebookRun:
    outputs: list  # every output of every code cell
    text: str  # their stream text and text/plain data, joined
    n_images: int  # outputs with a PNG
    seconds: float


def source_digest(path: Path) -> str:
    """SHA-256 (hex) of the notebook file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def executed_copy(path: Path) -> Path:
    """Where the executed copy of the notebook ``path`` is saved."""
    return EXECUTED_DIR / Path(path).name


def executed_copy_is_current(path: Path) -> bool:
    """True when ``executed_copy(path)`` exists and was executed from the notebook as it is now."""
    copy = executed_copy(path)
    if not copy.is_file():
        return False
    try:
        stamp = nbformat.read(copy, as_version=4).metadata.get(STAMP_KEY)
    except Exception:  # a truncated or foreign file is not a current copy: it gets re-executed
        return False
    return stamp == source_digest(path)


def save_executed(nb, path: Path) -> Path:
    """Write the executed notebook ``nb`` (run from ``path``) to its executed copy, stamped with the digest
    of ``path``; written to a temporary file and renamed, so a reader never sees half a notebook."""
    copy = executed_copy(path)
    copy.parent.mkdir(parents=True, exist_ok=True)
    nb.metadata[STAMP_KEY] = source_digest(path)
    tmp = copy.with_name(f".{copy.name}.{os.getpid()}.tmp")
    nbformat.write(nb, tmp)
    os.replace(tmp, copy)
    return copy


def run_notebook(path: Path, workdir: Path, timeout: int) -> NotebookRun:
    """Run ``path`` with ``workdir`` as its working folder (``timeout`` seconds per cell); fails the test
    with the first error's name and value if any cell raised. A run without errors saves the executed
    notebook for the docs site (``save_executed``)."""
    nb = nbformat.read(path, as_version=4)
    t0 = time.perf_counter()
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(workdir)}}).execute()
    seconds = time.perf_counter() - t0
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}" if errors else ""
    save_executed(nb, path)
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in outputs)
    n_images = sum("image/png" in o.get("data", {}) for o in outputs)
    print(f"\n{path.name} executed in {seconds:.1f} s")
    return NotebookRun(outputs, text, n_images, seconds)
