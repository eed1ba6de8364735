"""The data-driven families' GT35V study numbers (``notebooks/data_driven_families.ipynb``): parsing, file, check.

``tests/expected/data_driven_gt35v.json`` holds what the notebook printed when it was last reviewed: the
penalised-fit table (family x physics weight 0 / 3: convergence, failed sanity items, pressure-ratio RMS
[%], efficiency RMS [points]), the MLS leave-one-speed-line-out RMS (interior lines, all lines [%]) and the
Model I network's flow RMS (weights 0 / 3 [%]). ``docs/families.md`` renders its table from it and states
the other numbers (``tools/results_tables.py``; ``tests/test_docs_results.py`` checks the page); the
notebook test asserts a fresh run against it (:func:`mismatches`). Written by
``python tools/expected_data_driven.py`` (runs the notebook, ~5-15 min).

The bound (``RULE``): every RMS <= 1.2 x the recorded value (a 20 % regression fails), the convergence and
the failed items as recorded; the MLP's change from the penalties (weight 3 minus weight 0) within 20 %
of the recorded change, both signs kept.
"""

from __future__ import annotations

import json
import re

from testpaths import REPO

EXPECTED = REPO / "tests" / "expected" / "data_driven_gt35v.json"
CEILING = 1.2
RULE = (f"every RMS <= {CEILING} x the recorded value; convergence and failed sanity items as recorded; the "
        "MLP's change from the penalties (weight 3 - weight 0) within 20 % of the recorded change")
FAMILIES = ("mls", "mlp", "hybrid", "canova", "ellipse")


def parse(text: str) -> dict:
    """The study's numbers from the notebook's printed text (the layout of its cells)."""
    table = []
    for m in re.finditer(r"^\s*(mls|mlp|hybrid|canova|ellipse)\s+([\d.]+)\s+(True|False)\s+([\d.]+)\s+([\d.]+)\s+"
                         r"(\S+)\s+[\d.]+\s*$", text, re.M):
        table.append({"family": m[1], "weight": float(m[2]), "converged": m[3] == "True",
                      "pr_rms_pct": float(m[4]), "eff_rms_pts": float(m[5]), "failed": m[6]})
    interior = re.search(r"interior lines: RMS ([\d.]+) %", text)
    every = re.search(r"all lines \(end lines extrapolated in speed\): RMS ([\d.]+) %", text)
    model1 = {m[1]: float(m[2]) for m in re.finditer(r"^\s*([03]\.0)\s+True\s+([\d.]+)\s+[\d.]+\s+[\d.]+\s*$",
                                                     text, re.M)}
    return {"penalised": table,
            "mls_loso": {"interior_pct": float(interior[1]) if interior else None,
                         "all_pct": float(every[1]) if every else None},
            "mlp_model1_flow_rms_pct": model1}


def load() -> dict:
    return json.loads(EXPECTED.read_text())


def row(numbers: dict, family: str, weight: float) -> dict | None:
    return next((r for r in numbers["penalised"] if r["family"] == family and r["weight"] == weight), None)


def mlp_penalty_change(numbers: dict) -> tuple[float, float]:
    """(pressure-ratio RMS, efficiency RMS) of the MLP at weight 3 minus at weight 0."""
    a, b = row(numbers, "mlp", 0.0), row(numbers, "mlp", 3.0)
    return b["pr_rms_pct"] - a["pr_rms_pct"], b["eff_rms_pts"] - a["eff_rms_pts"]


def mismatches(got: dict, want: dict) -> list[str]:
    """What of a fresh run ``got`` breaks the recorded numbers ``want`` (:data:`RULE`)."""
    bad = []
    keys = {(r["family"], r["weight"]) for r in want["penalised"]}
    if {(r["family"], r["weight"]) for r in got["penalised"]} != keys:
        return [f"penalised table rows {sorted((r['family'], r['weight']) for r in got['penalised'])}, "
                f"expected {sorted(keys)}"]
    for w in want["penalised"]:
        g = row(got, w["family"], w["weight"])
        if (g["converged"], g["failed"]) != (w["converged"], w["failed"]):
            bad.append(f"{w['family']} weight {w['weight']}: converged/failed {g['converged']}/{g['failed']}, "
                       f"recorded {w['converged']}/{w['failed']}")
        for f in ("pr_rms_pct", "eff_rms_pts"):
            if not g[f] <= CEILING * w[f]:
                bad.append(f"{w['family']} weight {w['weight']}: {f} {g[f]} > {CEILING} x {w[f]}")
    for (gd, wd, name) in zip(mlp_penalty_change(got), mlp_penalty_change(want), ("pressure ratio", "efficiency")):
        if not abs(gd - wd) <= 0.2 * abs(wd):
            bad.append(f"mlp penalty change of {name} RMS {gd:+.3f}, recorded {wd:+.3f} (20 %)")
    for f, v in want["mls_loso"].items():
        g = got["mls_loso"][f]
        if g is None or not g <= CEILING * v:
            bad.append(f"mls loso {f} {g}, recorded {v} (<= {CEILING} x)")
    for k, v in want["mlp_model1_flow_rms_pct"].items():
        g = got["mlp_model1_flow_rms_pct"].get(k)
        if g is None or not g <= CEILING * v:
            bad.append(f"mlp_model1 weight {k} flow RMS {g}, recorded {v} (<= {CEILING} x)")
    return bad
