"""notebooks/wiebe_identification.ipynb executes top to bottom (nbclient) and shows the expected results."""

from __future__ import annotations

import re

import pytest
from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "wiebe_identification.ipynb"


@pytest.mark.slow
def test_notebook_executes():
    # generous cell timeout: the first cell that fits compiles the single-zone solver (~15 s on an idle
    # 2-core machine, several times that on a loaded one)
    text = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=300).text
    assert "pegging offset detected and corrected" in text
    assert "rmse_kPa" in text and "| n |" in text and "[1/rpm]" in text
    # the numbers (docs/identification.md): the hd_diesel trace pegged by +0.720 bar, net IMEP 16.39 bar; the
    # double Wiebe on the small diesel 8.25 kPa RMSE, R2 0.99997 (bounds as tests/combustion/test_cli_wiebe.py)
    num = lambda name: float(re.search(rf"^{name}\s+(-?[\d.]+)\s*$", text, re.M).group(1))  # noqa: E731
    assert num("pegging_offset_bar") == pytest.approx(0.720, abs=0.01)
    assert num("imep_net_bar") == pytest.approx(16.39, abs=0.05)
    assert num("rmse_kPa") <= 9.9 and num("r2") >= 0.99995
    # the stepwise regressions of the synthetic batch: the terms found and their fit quality
    rows = dict(re.findall(r"^\| (n|dtheta) \|.*\| ([\d.]+) \| [\d.]+ \| [\d.]+ \| 33 \|$", text, re.M))
    assert set(rows) == {"n", "dtheta"} and all(float(r) >= 0.998 for r in rows.values()), rows
