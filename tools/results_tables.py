"""The docs' tables of measured results, rendered from the results files the tests assert.

    python tools/results_tables.py --check      # exit 1, naming the pages whose tables differ from the files
    python tools/results_tables.py --write      # re-render every table in place (after a results file changed)

A page holds a generated block between two marker lines::

    <!-- results: NAME -->
    ...the table, written by this script...
    <!-- /results: NAME -->

and :data:`TABLES` says how ``NAME`` is rendered from which file of ``tests/expected/`` (each written by
its documented command, ``docs/development.md`` "Measured results the tests guard"). The committed page
keeps the rendered table, so it reads the same on GitHub and on the site; ``tests/test_docs_results.py``
fails when a block differs from its rendering (a results file changed and the docs were not re-rendered,
or a table was edited by hand) and checks the numbers the pages state in their prose.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EXPECTED = REPO / "tests" / "expected"
DOCS = REPO / "docs"
BLOCK = re.compile(r"^<!-- results: (?P<name>[\w-]+) -->\n(?P<body>.*?)^<!-- /results: (?P=name) -->$", re.M | re.S)


def load(name: str) -> dict:
    return json.loads((EXPECTED / f"{name}.json").read_text())


def greybox_accuracy() -> str:
    """The grey-box families on every canonical compressor map (``every_map_compressor.json``)."""
    from jturbo.lab.accuracy_table import markdown_table

    d = load("every_map_compressor")
    rows = []
    for stem in d["maps"]:
        for fam in greybox_families(d):
            rows.append({"map": stem, "family": fam, "error": None, **d["families"][fam][stem]})
    return markdown_table(rows)


def greybox_families(d: dict) -> list[str]:
    """The families of the every-map file whose rows carry the whole accuracy table (the grey boxes: their
    rows come from :func:`jturbo.lab.accuracy_table.accuracy_rows`, with means, maxima and the NaN flag)."""
    return [f for f, per in d["families"].items() if all("ratio_max_pct" in r for r in per.values())]


def penalised_gt35v() -> str:
    """The data-driven study's plain / penalised table on GT35V (``data_driven_gt35v.json``)."""
    d = load("data_driven_gt35v")
    rows = {(r["family"], r["weight"]): r for r in d["penalised"]}
    families = list(dict.fromkeys(r["family"] for r in d["penalised"]))

    def checks(r: dict) -> str:
        return ("pass" if r["failed"] == "-" else f"fails {r['failed']}") + ("" if r["converged"] else " (not converged)")

    out = ["| family | pressure-ratio RMS [%] plain / penalised | efficiency RMS [points] plain / penalised "
           "| §2.8 checks plain / penalised |", "| --- | --- | --- | --- |"]
    for fam in families:
        a, b = rows[(fam, 0.0)], rows[(fam, 3.0)]
        out.append(f"| {fam} | {a['pr_rms_pct']:.3f} / {b['pr_rms_pct']:.3f} | "
                   f"{a['eff_rms_pts']:.3f} / {b['eff_rms_pts']:.3f} | {checks(a)} / {checks(b)} |")
    return "\n".join(out)


def _cell(m: dict | None, key: str, fmt: str) -> str:
    if m is None:
        return "-"
    if m["status"] != "ok":
        return {"not_applicable": "n/a"}.get(m["status"], m["status"])
    return fmt.format(m[key]) + ("" if m.get("converged") in (True, None) else " †")


def compare_gt35v() -> str:
    """The lab's ranking on GT35V with each family's pressure-ratio errors and band coverage
    (``compare_gt35v.json``)."""
    d = load("compare_gt35v")
    by = {(m["family"], m["protocol"], m["output"]): m for m in d["metrics"]}
    protocols = ("in_map", "drop_lowest", "drop_two_lowest", "drop_highest", "loso")
    out = ["| rank | family | status | score | " + " | ".join(f"{p} PR RMS [%]" for p in protocols)
           + " | drop_lowest / loso coverage_90 |", "|" + " --- |" * (5 + len(protocols))]
    for r in d["ranking"]:
        f = r["family"]
        errs = " | ".join(_cell(by.get((f, p, "pressure_ratio")), "rms_pct", "{:.2f}") for p in protocols)
        cov = " / ".join(_cell(by.get((f, p, "coverage_90")), "value", "{:.2f}") for p in ("drop_lowest", "loso"))
        out.append(f"| {r['rank']} | {f} | {r['status']} | {r['score']:.3f} | {errs} | {cov} |")
    return "\n".join(out)


#: block name -> renderer
TABLES = {"greybox_accuracy": greybox_accuracy, "penalised_gt35v": penalised_gt35v, "compare_gt35v": compare_gt35v}


def pages() -> list[Path]:
    """The docs pages (Markdown) that hold at least one results block."""
    return [p for p in sorted(DOCS.rglob("*.md")) if BLOCK.search(p.read_text())]


def render(text: str, where: str = "page") -> str:
    """``text`` with every results block re-rendered; an unknown block name raises ``KeyError``."""
    def sub(m: re.Match) -> str:
        name = m["name"]
        if name not in TABLES:
            raise KeyError(f"{where}: results block {name!r} is not one of {', '.join(TABLES)}")
        return f"<!-- results: {name} -->\n{TABLES[name]()}\n<!-- /results: {name} -->"
    return BLOCK.sub(sub, text)


def stale() -> list[Path]:
    return [p for p in pages() if render(p.read_text(), str(p)) != p.read_text()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="list the pages whose tables differ; exit 1 if any")
    mode.add_argument("--write", action="store_true", help="re-render the tables of every page in place")
    a = ap.parse_args(argv)
    todo = stale()
    if a.check:
        for p in todo:
            print(f"stale: {p.relative_to(REPO)} (run python tools/results_tables.py --write)")
        return 1 if todo else 0
    from jturbo.io.atomic import atomic_write_text

    for p in todo:
        atomic_write_text(p, render(p.read_text(), str(p)), overwrite=True)
        print(f"re-rendered: {p.relative_to(REPO)}")
    print(f"{len(pages())} page(s) with results tables, {len(todo)} re-rendered")
    return 0


if __name__ == "__main__":
    sys.exit(main())
