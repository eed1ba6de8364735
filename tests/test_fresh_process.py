"""Runs the ``fresh_process`` tests, each in a new Python interpreter (``python -m pytest NODE``).

Why: in clean-clone CI runs, XLA crashed inside a pytest-xdist worker that had run hundreds of tests before —
a segmentation fault in ``executable.serialize()`` while writing the operating point's VGT gradient program
to the persistent compilation cache (four runs, the same test), and an abort while compiling the multi-zone
cylinder's Jacobian program. Both pass in a fresh interpreter. The crash is XLA's (jax 0.10.2, CPU) and was
not reduced further; docs/notes/2026-12-22-xla-crash.md. The subprocess gets the suite's environment and
compile-cache folder; in the parent session these tests are skipped (tests/conftest.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

FRESH_PROCESS_ENV = "JTURBO_TEST_FRESH_PROCESS"  # the variable tests/conftest.py reads (FRESH_PROCESS_ENV there)

REPO = Path(__file__).resolve().parents[1]
NODES = [
    "tests/engine_point/test_gradients.py::test_vgt_diesel_gradients_match_finite_differences",
    "tests/engine_point/test_multizone_point.py",
]


@pytest.mark.parametrize("node", NODES)
def test_in_a_fresh_interpreter(node):
    assert (REPO / node.split("::")[0]).is_file(), node
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                        "-m", "not manual", node],
                       env={**os.environ, FRESH_PROCESS_ENV: "1", "PYTEST_ADDOPTS": ""}, cwd=REPO,
                       capture_output=True, text=True)
    tail = r.stdout[-6000:] + r.stderr[-3000:]
    assert r.returncode == 0, tail
    summary = r.stdout.strip().splitlines()[-1]
    assert " passed" in summary and "failed" not in summary and "error" not in summary, tail
