"""Write the data-driven study's results file ``tests/expected/data_driven_gt35v.json``.

    python tools/expected_data_driven.py            # executes notebooks/data_driven_families.ipynb (~5-15 min)
    python tools/expected_data_driven.py --out F

It executes the notebook exactly as its test does (``tests/notebook_run.py``), parses the printed numbers
(the penalised-fit table, the MLS leave-one-speed-line-out RMS, the Model I network's flow RMS;
``tests/compressor/data_driven_numbers.py``) and writes them, printing which numbers changed against the
file it replaces, for review. ``docs/families.md`` renders its table from the file
(``python tools/results_tables.py --write``). Regenerate it only when a change of the numbers is intended.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from jturbo.io.atomic import atomic_write_text

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "tests"), str(REPO / "tests" / "compressor")]

import data_driven_numbers as numbers  # noqa: E402  (the tests' parser and rule)

NOTEBOOK = REPO / "notebooks" / "data_driven_families.ipynb"


def measure() -> dict:
    from notebook_run import run_notebook

    with tempfile.TemporaryDirectory() as work:
        run = run_notebook(NOTEBOOK, Path(work), timeout=900)
    got = numbers.parse(run.text)
    if not got["penalised"] or None in got["mls_loso"].values() or not got["mlp_model1_flow_rms_pct"]:
        raise RuntimeError(f"{NOTEBOOK.name}: the study's numbers were not all printed: {got}")
    return got


def changes(old: dict, new: dict) -> list[str]:
    def flat(d: dict) -> dict:
        out = {f"{r['family']} weight {r['weight']} {k}": v for r in d.get("penalised", []) for k, v in r.items()
               if k not in ("family", "weight")}
        out.update({f"mls_loso {k}": v for k, v in d.get("mls_loso", {}).items()})
        out.update({f"mlp_model1 weight {k}": v for k, v in d.get("mlp_model1_flow_rms_pct", {}).items()})
        return out
    a, b = flat(old), flat(new)
    return [f"{k}: {a.get(k)!r} -> {b.get(k)!r}" for k in sorted(a.keys() | b.keys()) if a.get(k) != b.get(k)]


def write_results(got: dict, out: Path) -> None:
    new = {"rule": numbers.RULE,
           "made_by": "tools/expected_data_driven.py (executes notebooks/data_driven_families.ipynb; float64, CPU)",
           "map": "gt35v_compressor", **got}
    if out.is_file():
        diff = changes(json.loads(out.read_text()), new)
        print(f"{len(diff)} change(s) against {out}:" + "".join(f"\n  {line}" for line in diff))
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(new, indent=1) + "\n", overwrite=True)
    print(f"written: {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(numbers.EXPECTED), help="results file (default: %(default)s)")
    a = ap.parse_args(argv)
    write_results(measure(), Path(a.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
