"""notebooks/compressor_families.ipynb runs top to bottom (nbclient) and shows every grey-box family."""

from __future__ import annotations

import json
import re

from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "compressor_families.ipynb"
#: the in-map RMS of every family on GT35V, measured by the compare acceptance run (the same fits)
COMPARE = REPO / "tests" / "expected" / "compare_gt35v.json"


def test_compressor_families_notebook_executes(tmp_path):
    run = run_notebook(NOTEBOOK, tmp_path, timeout=600)
    text = run.text
    for family in ("canova", "jensen_kristensen", "mueller", "zslm", "ellipse"):
        assert family in text
    assert "pressure_ratio" in text and "efficiency" in text
    assert "notebook ran in" in text
    assert run.n_images >= 1
    # the printed in-map table: every family converged, each RMS within 1.2 x the measured value
    rows = {(m[1], m[3]): (m[2] == "True", float(m[4])) for m in re.finditer(
        r"^\s*([a-z_]+)\s+II\s+(True|False)\s+(pressure_ratio|efficiency)\s+\S+\s+\S+\s+([\d.]+)\s+", text, re.M)}
    measured = {(r["family"], r["output"]): r["rms_pct"] for r in json.loads(COMPARE.read_text())["metrics"]
                if r["protocol"] == "in_map" and r["output"] in ("pressure_ratio", "efficiency") and "rms_pct" in r}
    families = ("canova", "canova_staged", "jensen_kristensen", "mueller", "zslm", "ellipse")
    assert sorted(rows) == sorted((f, o) for f in families for o in ("pressure_ratio", "efficiency"))
    for key, (converged, rms) in rows.items():
        assert converged and rms <= 1.2 * measured[key], (key, rms, measured[key])
    # the sanity table: the Canova flow law and J&K (the same Model II) miss choke-flow monotonicity only
    line = re.search(r"^choke_flow_monotone\s+(.*)$", text, re.M).group(1).split()
    assert line == ["False", "True", "True", "False", "True", "True"], line
