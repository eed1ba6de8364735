"""Study 2 of issue 22 (spec 07 (3.7)): BSFC-min of the Cursor 8 CNG engine, |dBT| <= 1 %, TLF/TLF_ref <= 0.85.

    python studies/bsfc_min.py --out results/bsfc_min [--study STUDY.toml] [--force]

Runs the built-in ``bsfc_min`` study (or the given file) through ``jturbo optimize`` (same code path:
result folder with result.json, cases.csv, figures), then prints the comparison with the thesis'
qualitative outcome (:func:`jturbo.studies.thesis.bsfc_min_outcome`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jturbo.cli import main
from jturbo.studies.thesis import bsfc_min_outcome


def run(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--study", default="bsfc_min")
    ap.add_argument("--force", action="store_true")
    a = ap.parse_args(argv)
    src = ["--study", a.study] if not a.study.endswith(".toml") else [a.study]
    code = main(["optimize", *src, "--out", a.out] + (["--force"] if a.force else []))
    if code == 2:
        return code
    result = json.loads((Path(a.out) / "result.json").read_text())
    print("\ncomparison with the thesis' outcome (spec 07 (3.7)):")
    for line in bsfc_min_outcome(result):
        print(f"  {line['check']}: {'yes' if line['holds'] else 'NO'} -- {line['detail']}")
    return code


if __name__ == "__main__":
    sys.exit(run())
