"""notebooks/data_driven_families.ipynb runs top to bottom (nbclient) and reports what issue 5 asks for."""

from __future__ import annotations

import re

import pytest
from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "data_driven_families.ipynb"

#: the penalised-fit table of docs/families.md (GT35V, physics weight 0 / 3): (family, weight) ->
#: (pressure-ratio RMS %, efficiency RMS points, failed sanity items); the notebook prints it
TABLE = {
    ("mls", 0.0): (0.555, 0.705, "-"), ("mls", 3.0): (0.549, 0.705, "-"),
    ("mlp", 0.0): (0.486, 1.436, "speed_line_crossings"), ("mlp", 3.0): (0.659, 1.010, "-"),
    ("hybrid", 0.0): (0.555, 0.705, "-"), ("hybrid", 3.0): (0.549, 0.705, "-"),
    ("canova", 0.0): (1.946, 0.905, "-"), ("canova", 3.0): (1.947, 1.046, "-"),
    ("ellipse", 0.0): (0.505, 1.182, "-"), ("ellipse", 3.0): (0.433, 1.236, "-"),
}
#: bound on every printed RMS: 1.2 x the documented value (a 20 % regression fails)
CEILING = 1.2


def penalised_table(text: str) -> dict:
    rows = {}
    for m in re.finditer(r"^\s*(mls|mlp|hybrid|canova|ellipse)\s+([\d.]+)\s+(True|False)\s+([\d.]+)\s+([\d.]+)\s+"
                         r"(\S+)\s+[\d.]+\s*$", text, re.M):
        rows[(m[1], float(m[2]))] = (m[3] == "True", float(m[4]), float(m[5]), m[6])
    return rows


def test_data_driven_families_notebook_executes(tmp_path):
    run = run_notebook(NOTEBOOK, tmp_path, timeout=900)
    text = run.text
    for family in ("mls", "mlp", "mlp_model1", "hybrid"):
        assert family in text
    assert "success fraction" in text and "cost quantiles" in text  # the multistart statistics
    assert "interior lines: RMS" in text  # the MLS leave-one-speed-line-out table
    assert "notebook ran in" in text
    assert run.n_images >= 3
    # the numbers of docs/families.md, each within 1.2 x the documented value
    rows = penalised_table(text)
    assert set(rows) == set(TABLE), sorted(rows)
    for key, (pr, eff, failed) in TABLE.items():
        conv, pr_got, eff_got, failed_got = rows[key]
        assert conv and failed_got == failed, (key, rows[key])
        assert pr_got <= CEILING * pr and eff_got <= CEILING * eff, (key, rows[key])
    # the MLP's penalties: +0.17 % pressure ratio and -0.42 points efficiency RMS (docs), within 20 %
    d_pr = rows[("mlp", 3.0)][1] - rows[("mlp", 0.0)][1]
    d_eff = rows[("mlp", 3.0)][2] - rows[("mlp", 0.0)][2]
    assert d_pr == pytest.approx(0.17, rel=0.2) and d_eff == pytest.approx(-0.42, rel=0.2), (d_pr, d_eff)
    # MLS leave-one-speed-line-out (docs: interior lines 0.92 %, all lines 2.40 %)
    interior = float(re.search(r"interior lines: RMS ([\d.]+) %", text).group(1))
    every = float(re.search(r"all lines \(end lines extrapolated in speed\): RMS ([\d.]+) %", text).group(1))
    assert interior <= CEILING * 0.92 and every <= CEILING * 2.40, (interior, every)
    # the Model I network: 2.65 % flow RMS plain, 4.03 % penalised (docs)
    m1 = {float(m[1]): float(m[2]) for m in re.finditer(r"^\s*([03]\.0)\s+True\s+([\d.]+)\s+[\d.]+\s+[\d.]+\s*$",
                                                      text, re.M)}
    assert set(m1) == {0.0, 3.0} and m1[0.0] <= CEILING * 2.65 and m1[3.0] <= CEILING * 4.03, m1
