"""Read what ``tools/compile_profile_plugin.py`` recorded: where the suite's time goes, per test file.

    python tools/compile_profile.py FOLDER [--top N]

Prints, per test file (most expensive first): tests, wall, trace, lower, XLA compile and persistent-cache
load seconds, cache hits/misses, in-memory releases; per worker the total wall; and the programs lowered
more than once (same module name and argument shapes) with how many tests and workers lowered them —
each repeat costs a trace and a lowering, and an XLA compile where the persistent cache missed.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

FIELDS = ("wall_s", "trace_s", "lower_s", "compile_s", "cache_load_s", "hits", "misses", "releases")


def read(folder: Path) -> list[dict]:
    rows = []
    for path in sorted(folder.glob("*.jsonl")):
        rows += [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--top", type=int, default=40)
    a = ap.parse_args(argv)
    rows = read(a.folder)
    per_file: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for r in rows:
        f = r["test"].split("::")[0]
        per_file[f]["tests"] += 1
        for k in FIELDS:
            per_file[f][k] += r[k]
    total = collections.Counter()
    for c in per_file.values():
        total.update(c)
    print(f"{'file':60s} {'tests':>5s} " + " ".join(f"{k[:-2] if k.endswith('_s') else k:>8s}" for k in FIELDS))
    for f, c in sorted(per_file.items(), key=lambda kv: -kv[1]["wall_s"])[:a.top]:
        print(f"{f[-60:]:60s} {c['tests']:5d} " + " ".join(f"{c[k]:8.1f}" for k in FIELDS))
    print(f"{'TOTAL':60s} {total['tests']:5d} " + " ".join(f"{total[k]:8.1f}" for k in FIELDS))
    workers = collections.Counter()
    for r in rows:
        workers[r["worker"]] += r["wall_s"]
    print("\nper worker wall:", {w: round(s) for w, s in sorted(workers.items())})
    seen: dict[tuple, list] = collections.defaultdict(list)
    for r in rows:
        for name, h in r["programs"]:
            seen[(name, h)].append((r["worker"], r["test"]))
    repeated = [(k, v) for k, v in seen.items() if len(v) > 1]
    repeated.sort(key=lambda kv: -len(kv[1]))
    print(f"\nprograms lowered: {sum(len(v) for v in seen.values())}, distinct {len(seen)}, "
          f"lowered more than once {len(repeated)}")
    for (name, h), v in repeated[:a.top]:
        tests = collections.Counter(t.split("::")[0] for _, t in v)
        print(f"{len(v):5d} x {name[:50]:50s} {h} workers={len({w for w, _ in v})} "
              f"files={dict(tests.most_common(3))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
