"""notebooks/engine_operating_point.ipynb executes top to bottom (nbclient) and prints the expected results.

It builds the HD diesel model of engine_setup (same engine, cylinder, friction, air path, batch size), so its
compiled solve is the grid tests' (JAX's persistent cache, shared with the kernel through the environment)."""

from __future__ import annotations

import re

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "engine_operating_point.ipynb"


def test_notebook_engine_operating_point_executes():
    run = run_notebook(NOTEBOOK, NOTEBOOK.parent, timeout=900)
    text = run.text
    assert run.n_images >= 2
    f, p, n, ok = re.search(r"matched: turbine flow factor ([\d.]+) -> intake ([\d.]+) bar in (\d+) solves "
                            r"\(converged (\w+)\)", text).groups()
    assert ok == "True" and abs(float(p) / 1.7267 - 1) < 1e-3 and 0.3 < float(f) < 2.0
    conv = int(re.search(r"converged (\d+) of 100", text).group(1))
    assert conv >= 50
    boost, bsfc = (float(x) for x in re.search(r"data set point: boost ([\d.]+) bar .*BSFC ([\d.]+) g/kWh", text).groups())
    assert abs(boost / 1.7267 - 1) < 0.05 and abs(bsfc / 224.0 - 1) < 0.10
    assert re.search(r"converged: False \| boost: nan", text)
    assert "reason: no steady state" in text or "reason: non-finite" in text
