"""notebooks/wastegate_actuator.ipynb executes top to bottom (nbclient) and prints the expected results."""

from __future__ import annotations

import re

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "wastegate_actuator.ipynb"


def test_notebook_actuator_executes():
    # generous cell timeout: each cell compiles a diffrax solve (seconds on an idle machine, several
    # times that on a loaded one)
    run = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=300)
    text = run.text
    assert "synthetic" in text
    assert run.n_images >= 3
    # the printed numbers of docs/identification.md: the 13.9 -> 11.1 V drop moves the position 11.2 % of
    # stroke without and 0.55 % with the compensator (bounds: 20 % either way / 1.2 x); the residual equals
    # the 100 Pa sensor noise; the FOPDT of the loop
    unc = float(re.search(r"uncompensated: position shift ([\d.]+) %", text).group(1))
    comp = float(re.search(r"compensated:   position shift ([\d.]+) %", text).group(1))
    assert 0.8 * 11.2 < unc < 1.2 * 11.2 and comp <= 1.2 * 0.55
    noise = float(re.search(r"chamber pressure std (\d+) Pa", text).group(1))
    assert 90 <= noise <= 110
    K, T, L = (float(x) for x in re.search(r"K_p = (-?[\d.]+) kPa/%, T = ([\d.]+) s, L = ([\d.]+) s", text).groups())
    assert -1.2 * 3.73 < K < -0.8 * 3.73 and 0.8 * 0.442 < T < 1.2 * 0.442 and 0.8 * 0.097 < L < 1.2 * 0.097
