"""Write ``tests/module_times.txt`` (the test modules' measured times, heaviest first) from a pytest log.

    python -m pytest -n 2 --dist loadfile -q -m "not manual" --durations=0 > run.log
    python tools/module_times.py run.log            # writes tests/module_times.txt
    python tools/module_times.py run.log --out F

The suite's ``conftest.py`` runs the modules in this order (the heaviest first, the unlisted ones after, in
collection order) so that ``pytest-xdist``'s ``--dist loadfile`` hands the long modules out first and the
two workers finish together (longest-processing-time-first scheduling). Without it xdist orders modules by
their number of tests, which sends the one-test notebook modules (30-110 s each) to the end of the run.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "tests" / "module_times.txt"
LINE = re.compile(r"^\s*([\d.]+)s (?:call|setup|teardown)\s+(tests/\S+?\.py)::")
#: modules below this many seconds are left out of the file (their order does not matter)
MIN_SECONDS = 5.0


def module_times(log: str) -> dict[str, float]:
    """{module path: summed call + setup + teardown seconds} of the ``--durations`` lines in ``log``."""
    times: dict[str, float] = defaultdict(float)
    for line in log.splitlines():
        if m := LINE.match(line):
            times[m[2]] += float(m[1])
    return dict(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", help="output of a pytest run with --durations=0")
    ap.add_argument("--out", default=str(OUT), help="file to write (default: %(default)s)")
    a = ap.parse_args(argv)
    times = module_times(Path(a.log).read_text())
    if not times:
        print(f"{a.log}: no --durations lines found", file=sys.stderr)
        return 2
    rows = sorted(((t, p) for p, t in times.items() if t >= MIN_SECONDS), reverse=True)
    head = ["# seconds  module (measured with --durations; the heaviest first; written by tools/module_times.py)"]
    Path(a.out).write_text("\n".join(head + [f"{t:8.1f}  {p}" for t, p in rows]) + "\n")
    print(f"written: {a.out} ({len(rows)} modules, {sum(t for t, _ in rows):.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
