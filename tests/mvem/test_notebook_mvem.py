"""notebooks/mvem_boost_loop.ipynb executes top to bottom (nbclient) and prints the closed-loop results."""

from __future__ import annotations

import re

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "mvem_boost_loop.ipynb"


def test_notebook_mvem_boost_loop_executes():
    run = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=600)
    text = run.text
    assert run.n_images >= 2
    Ts = [float(x) for x in re.findall(r"FOPDT at \d+ kPa: K = -[\d.]+ kPa/%, T = ([\d.]+) s", text)]
    assert len(Ts) == 2 and all(0.3 < T < 20 for T in Ts)
    under = float(re.search(r"step 130 -> 150 kPa: overshoot [\d.]+ kPa, undershoot ([\d.]+) kPa", text).group(1))
    over = float(re.search(r"step 150 -> 138 kPa: overshoot ([\d.]+) kPa", text).group(1))
    assert under <= 5.0 and over <= 1.0
    comp = float(re.search(r"compensated: mean boost error ([\d.]+) kPa", text).group(1))
    unc = float(re.search(r"uncompensated: mean boost error ([\d.]+) kPa", text).group(1))
    assert comp <= 1.0 < unc
