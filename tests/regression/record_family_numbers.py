"""Write ``expected_family_numbers.json``: run ``python tests/regression/record_family_numbers.py``.

Run it only on code whose numbers are the reference (it was first run on main at c4e8ede, before the family
contract refactor of issue 28); the regression test then asserts every later change keeps them.
Optional arguments: case names to re-record (the others are kept from the existing file); ``--compare``
records ``expected_compare_numbers.json`` (the ``jturbo compare`` run of ``family_numbers.COMPARE_FAMILIES``)
instead.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]  # family_numbers, fit_cache, testpaths

import family_numbers  # noqa: E402

EXPECTED = HERE / "expected_family_numbers.json"
EXPECTED_COMPARE = HERE / "expected_compare_numbers.json"


def _write(path: Path, obj) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n")
    tmp.replace(path)


def main(argv: list[str]) -> int:
    if argv == ["--compare"]:
        t0 = time.perf_counter()
        _write(EXPECTED_COMPARE, family_numbers.compare_numbers())
        print(f"wrote {EXPECTED_COMPARE} ({time.perf_counter() - t0:.1f} s)")
        return 0
    cases = argv or family_numbers.case_names()
    old = json.loads(EXPECTED.read_text()) if EXPECTED.exists() and argv else {}
    for case in cases:
        t0 = time.perf_counter()
        old[case] = family_numbers.numbers(case)
        print(f"{case}: {time.perf_counter() - t0:.1f} s", flush=True)
    out = {c: old[c] for c in family_numbers.case_names() if c in old}
    _write(EXPECTED, out)
    print(f"wrote {EXPECTED} ({len(out)} cases)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
