"""Fit every grey-box compressor family to every canonical compressor map and write the accuracy table.

    .venv/bin/python fits/compressor_greybox_table.py [--maps FOLDER] [--out NEW_FILE.md]

Model II, relative pressure-ratio error in %, efficiency error in percentage points, on the maps' own
points (:mod:`jturbo.lab.accuracy_table`); the canonical maps (``data/maps/canonical``) unless ``--maps``
names another folder. The table is printed; ``--out`` also writes it to a new file (an existing file is
never replaced). The docs page ``docs/compressor_greybox_accuracy.md`` is not written here: it is rendered
from the tests' results file (``tools/expected_every_map.py``, then ``tools/results_tables.py --write``).
"""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

import jturbo  # noqa: F401  (float64)
from jturbo.io.atomic import atomic_write_text
from jturbo.lab.accuracy_table import accuracy_rows, markdown_table

REPO = Path(__file__).resolve().parents[1]
CANONICAL = REPO / "data" / "maps" / "canonical"
FAMILIES = ("canova", "canova_staged", "jensen_kristensen", "mueller")


def compressor_maps(folder: Path) -> list[Path]:
    out = []
    for p in sorted(folder.glob("*.csv")):
        head = p.read_text().splitlines()[:5]
        if any(line.strip() == "# kind: compressor" for line in head):
            out.append(p)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="also write the table to this new Markdown file")
    ap.add_argument("--maps", default=str(CANONICAL), help="folder of canonical map files")
    args = ap.parse_args(argv)
    if args.out and Path(args.out).exists():
        print(f"--out {args.out}: the file exists; name a new file (nothing is overwritten)", file=sys.stderr)
        return 2
    maps = compressor_maps(Path(args.maps))
    if not maps:
        print(f"no compressor maps in {args.maps}", file=sys.stderr)
        return 2
    rows = accuracy_rows(maps, FAMILIES)
    text = ("# Grey-box compressor families: in-map accuracy\n\n"
            f"Written by `fits/compressor_greybox_table.py` on {datetime.date.today().isoformat()} from "
            f"{args.maps}. Model II fits; PR = relative pressure-ratio error on the map's own points [%], eff = "
            "efficiency error [percentage points]; NaN = any non-finite prediction on the points or along "
            "the fitted speed lines; nominal scales = reference quantities the map lacks (spec 01 §1.4).\n\n"
            + markdown_table(rows) + "\n")
    print(text)
    if args.out:
        atomic_write_text(args.out, text)
        print(f"written: {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
