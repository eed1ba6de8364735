"""Write the measured ``jturbo compare`` results on GT35V into ``tests/expected/compare_gt35v.json``.

    python -m jturbo compare data/maps/canonical/gt35v_compressor.csv --out /tmp/gt35v --json > /tmp/gt35v.json
    python tools/expected_compare.py /tmp/gt35v.json            # writes tests/expected/compare_gt35v.json
    python tools/expected_compare.py /tmp/gt35v.json --out F    # somewhere else

The acceptance test ``tests/cli/test_cli_compare.py`` runs that same comparison (every registered
compressor family under every protocol) and asserts every number in the file within its bound, every
status, convergence flag, sanity flag and the ranking order. The file is a record of what the code
measures: regenerate it only when a change of the numbers is intended, and review the diff by hand
(this script prints which rows changed against the file it replaces).

The bound rule (:data:`RULE`, also written into the file's ``"rule"`` field):

- error rows (``pressure_ratio``, ``mass_flow``, ``orthogonal_distance`` [%], ``efficiency`` [points])
  with status ``ok``: ``rms_pct`` in ``[LOW x measured, HIGH x measured]``. HIGH = 1.2 fails on a 20 %
  regression of the error; LOW = 0.5 catches a suspicious collapse (judged points leaking into the fit,
  a judge that stopped counting points) while leaving room for honest small improvements;
- prediction-band rows (issue 24) with status ``ok``: ``band_width`` / ``interval_score`` (and their
  ``efficiency_*`` twins) in the same ``[LOW, HIGH] x measured``; ``coverage_90`` (a fraction of the n
  judged points) within one point of the measured fraction (``+- 1/n``);
- ``degenerate`` and ``not_applicable`` rows: the status only (a degenerate number is a model off its
  rails: its size is not a quality to guard);
- every row: ``converged`` and ``n`` as measured;
- sanity rows: ``passed`` and ``status`` as measured, per (family, check);
- ranking: the order and statuses as measured; the score of an ``ok`` family in ``[LOW, HIGH] x measured``.

Exit status: 0 written; 2 when the input is not a ``jturbo compare --json`` output.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from jturbo.io.atomic import atomic_write_text

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "tests" / "expected" / "compare_gt35v.json"

LOW, HIGH = 0.5, 1.2
ERROR_OUTPUTS = ("pressure_ratio", "mass_flow", "orthogonal_distance", "efficiency")
RULE = (f"error rows (pressure_ratio, mass_flow, orthogonal_distance in %, efficiency in points) with status ok: "
        f"rms_pct in [{LOW} x, {HIGH} x] the measured value ({HIGH} fails on a 20 % regression of the error, "
        f"{LOW} on a suspicious collapse); band rows with status ok: band_width and interval_score likewise, "
        "coverage within one judged point (+- 1/n) of the measured fraction; degenerate and not_applicable "
        "rows: status only; every row: converged and n as measured; sanity: passed and status per (family, "
        f"check) as measured; ranking: order and statuses as measured, the score of an ok family in [{LOW} x, "
        f"{HIGH} x] the measured score")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def metric_entry(r: dict) -> dict:
    """One metrics row of the file: the measured number (if any) and its bound."""
    e = {"family": r["family"], "protocol": r["protocol"], "output": r["output"], "status": r["status"],
         "converged": r["converged"], "n": r["n"]}
    if r["status"] != "ok":
        return e
    if r["output"] in ERROR_OUTPUTS:
        if not _finite(r["rms_pct"]):
            raise ValueError(f"{r['family']} / {r['protocol']} / {r['output']}: status ok without a finite rms_pct")
        v = float(r["rms_pct"])
        e.update(rms_pct=v, bound=[LOW * v, HIGH * v])
    elif _finite(r.get("value")):
        v = float(r["value"])
        if "coverage" in r["output"]:  # coverage_90, efficiency_coverage_90: a fraction of n points
            step = 1.0 / r["n"]
            e.update(value=v, bound=[max(0.0, v - step - 1e-12), min(1.0, v + step + 1e-12)])
        else:
            e.update(value=v, bound=[LOW * v, HIGH * v])
    return e


def expected_from(d: dict, source: str = "") -> dict:
    """The results file's content from a ``jturbo compare --json`` dictionary ``d``."""
    missing = {"metrics", "sanity", "ranking", "map", "failures"} - set(d)
    if missing:
        raise ValueError(f"not a jturbo compare --json output: no {', '.join(sorted(missing))}")
    ranking = []
    for r in d["ranking"]:
        e = {"rank": r["rank"], "family": r["family"], "status": r["status"], "score": r["score"]}
        if r["status"] == "ok" and _finite(r["score"]):
            e["bound"] = [LOW * r["score"], HIGH * r["score"]]
        ranking.append(e)
    return {
        "rule": RULE,
        "made_by": "tools/expected_compare.py from `jturbo compare data/maps/canonical/gt35v_compressor.csv "
                   "--out DIR --json` (every registered compressor family, every protocol; float64, CPU)",
        "source": source,
        "map": {"n_points": d["map"]["n_points"], "n_speed_lines": d["map"].get("n_speed_lines")},
        "families": sorted({r["family"] for r in d["metrics"]}),
        "failures": [{"family": f["family"], "protocol": f["protocol"], "what": f["what"]} for f in d["failures"]],
        "metrics": [metric_entry(r) for r in d["metrics"]],
        "sanity": [{"family": r["family"], "check": r["check"], "passed": r["passed"], "status": r["status"]}
                   for r in d["sanity"]],
        "ranking": ranking,
    }


def changes(old: dict, new: dict) -> list[str]:
    """Lines naming what differs between two results files (rows added/removed, status, number)."""
    def key(r):
        return (r["family"], r["protocol"], r["output"])

    out = []
    a, b = {key(r): r for r in old.get("metrics", [])}, {key(r): r for r in new["metrics"]}
    for k in sorted(a.keys() - b.keys()):
        out.append(f"removed row {'/'.join(k)}")
    for k in sorted(b.keys() - a.keys()):
        out.append(f"new row {'/'.join(k)}")
    for k in sorted(a.keys() & b.keys()):
        ra, rb = a[k], b[k]
        for f in ("status", "converged", "n"):
            if ra.get(f) != rb.get(f):
                out.append(f"{'/'.join(k)}: {f} {ra.get(f)} -> {rb.get(f)}")
        for f in ("rms_pct", "value"):
            va, vb = ra.get(f), rb.get(f)
            if _finite(va) and _finite(vb) and abs(vb - va) > 1e-9 * max(1.0, abs(va)):
                out.append(f"{'/'.join(k)}: {f} {va:.6g} -> {vb:.6g} ({100 * (vb / va - 1) if va else math.inf:+.1f} %)")
    sa = {(r["family"], r["check"]): (r["passed"], r["status"]) for r in old.get("sanity", [])}
    sb = {(r["family"], r["check"]): (r["passed"], r["status"]) for r in new["sanity"]}
    for k in sorted(sa.keys() | sb.keys()):
        if sa.get(k) != sb.get(k):
            out.append(f"sanity {'/'.join(k)}: {sa.get(k)} -> {sb.get(k)}")
    ra = [(r["family"], r["status"]) for r in old.get("ranking", [])]
    rb = [(r["family"], r["status"]) for r in new["ranking"]]
    if ra != rb:
        out.append(f"ranking {ra} -> {rb}")
    return out


def table(e: dict) -> str:
    lines = [f"{'family':18s} {'protocol':16s} {'output':26s} {'status':15s} {'conv':5s} {'measured':>12s}  bound"]
    for r in e["metrics"]:
        v = r.get("rms_pct", r.get("value"))
        b = r.get("bound")
        lines.append(f"{r['family']:18s} {r['protocol']:16s} {r['output']:26s} {r['status']:15s} "
                     f"{str(r['converged']):5s} {'-' if v is None else f'{v:12.4f}':>12s}  "
                     f"{'-' if b is None else f'[{b[0]:.4f}, {b[1]:.4f}]'}")
    lines += ["", "ranking: " + ", ".join(f"{r['rank']}. {r['family']} ({r['status']}, {r['score']:.4g})"
                                           for r in e["ranking"])]
    return "\n".join(lines)


def dumps(e: dict) -> str:
    """JSON with one line per row (so that a diff of the file shows the rows that changed)."""
    parts = []
    for k, v in e.items():
        if isinstance(v, list) and v:
            items = ",\n  ".join(json.dumps(x) for x in v)
            parts.append(f" {json.dumps(k)}: [\n  {items}\n ]")
        else:
            parts.append(f" {json.dumps(k)}: {json.dumps(v)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("compare_json", help="the stdout of `jturbo compare MAP --out DIR --json` ('-' = stdin)")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="results file to write (default: %(default)s)")
    ap.add_argument("--quiet", action="store_true", help="do not print the table")
    a = ap.parse_args(argv)
    try:
        text = sys.stdin.read() if a.compare_json == "-" else Path(a.compare_json).read_text()
        d = json.loads(text)
        new = expected_from(d, source=str(d.get("map", {}).get("source", "")))
    except (OSError, ValueError, KeyError, TypeError) as err:
        print(f"expected_compare: {a.compare_json}: {err}", file=sys.stderr)
        return 2
    out = Path(a.out)
    if not a.quiet:
        print(table(new))
    if out.is_file():
        diff = changes(json.loads(out.read_text()), new)
        print(f"\n{len(diff)} change(s) against {out}:" + "".join(f"\n  {line}" for line in diff))
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, dumps(new), overwrite=True)
    print(f"written: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
