"""Whole-command wall time of ``jturbo compare`` (all registered families x all protocols, GT35V map).

    python benchmarks/compare.py [--map PATH] [--repeats N] [--keep-cache DIR] [--old REV]

- cold: a fresh process with an EMPTY persistent compilation cache (``JTURBO_JAX_CACHE`` pointed at a new
  folder): every solver is traced and compiled;
- warm: fresh processes with that cache filled by the cold run (the normal case from the second
  ``jturbo compare`` on): compiled executables are loaded, tracing remains.

Each run is the real command line (``python -m jturbo compare MAP --out DIR --json``, figures and
report included) in a subprocess; the table gives wall time and the CPU time of the subprocess and its
helper process (user + system; on a shared machine the CPU time is the steadier number). A second
table measures the batched ``loso`` refits of :mod:`jturbo.lab.batched` against one-by-one fits, for a family that keeps the base
contract's joint fit (a small analytic Model II family defined here), in one process: first call
(compile + run) and repeated calls (run only).

Old vs new (issue 28: a refactor must not make ``jturbo compare`` slower): ``--old REV`` also measures the
code of git revision REV (exported with ``git archive`` into a temporary folder, nothing in the repository
changes), side by side in the same run: each tree gets its own cold run and cache, then the warm runs
alternate old, new, old, new ..., so that a change of the machine's load hits both alike. The table then has
one row per tree and run, and a last line with the ratio of the median warm times (new / old).

Targets (issue 7, 2-core CPU): warm <= 15 s, cold <= 60 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_MAP = REPO / "data" / "maps" / "canonical" / "gt35v_compressor.csv"
TARGETS = {"cold": 60.0, "warm": 15.0}


def run_command(map_path: Path, cache: Path, out: Path, tree: Path = REPO) -> dict:
    """One ``jturbo compare`` of the code in ``tree`` (its folder first on PYTHONPATH) with cache ``cache``."""
    env = dict(os.environ, JTURBO_JAX_CACHE=str(cache), JTURBO_CACHE_DIR=str(cache), PYTHONPATH=str(tree))
    env.pop("JTURBO_NO_CACHE", None)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "jturbo", "compare", str(map_path), "--out", str(out), "--json"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tree)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"jturbo compare failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    d = json.loads(proc.stdout)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    fams = sorted({r["family"] for r in d["metrics"]})
    return {"wall_s": wall, "cpu_s": cpu, "families": fams, "n_rows": len(d["metrics"]),
            "failures": len(d["failures"])}


# ---- batched vs looped refits (base-contract family) ------------------------------------------------
def batch_table(map_path: Path) -> list[dict]:
    from dataclasses import dataclass
    from typing import ClassVar

    import jax.numpy as jnp
    import numpy as np

    import jturbo  # noqa: F401
    from jturbo.compressor import scales as sc
    from jturbo.compressor.base import AbstractCompressorFamily
    from jturbo.io import read_map
    from jturbo.lab import batched
    from jturbo.lab.protocols import plan

    @dataclass(frozen=True)
    class Quadratic(AbstractCompressorFamily):
        """Pi = 1 + Ma² (a0 + a1 Ma) - b (m / 0.1 kg/s)², eta quadratic in m/(0.1 Ma): base joint fit."""

        name: ClassVar[str] = "quadratic_bench"

        def init_params(self, m, scales):
            return {"flow": {"a": np.array([0.8, 0.2]), "b": np.asarray(0.5)},
                    "eff": {"c": np.array([0.5, 0.2, -0.05])}}

        def pressure_ratio(self, params, scales, speed, mass_flow):
            ma = sc.mach(scales, speed)
            f = params["flow"]
            return 1.0 + ma**2 * (f["a"][0] + f["a"][1] * ma) - f["b"] * (mass_flow / 0.1) ** 2

        def efficiency(self, params, scales, speed, mass_flow):
            x = mass_flow / (0.1 * sc.mach(scales, speed))
            c = params["eff"]["c"]
            return c[0] + c[1] * x + c[2] * x**2

        def flow_limits(self, params, scales, speed):
            ma = sc.mach(scales, speed)
            f = params["flow"]
            hi = 0.1 * jnp.sqrt(jnp.maximum(ma**2 * (f["a"][0] + f["a"][1] * ma), 0.0) / f["b"])
            return jnp.zeros_like(hi), hi

    m = read_map(map_path)
    fam = Quadratic()
    problems = [(m, s.fit) for s in plan(m, "loso").splits]
    rows = []
    for mode in ("batched", "loop"):
        times = []
        for rep in range(4):
            t0 = time.perf_counter()
            if mode == "batched":
                fits = batched.fit_joint_batch(fam, problems)
            else:
                fits = [fam.fit(m.select(mask)) for _, mask in problems]
            times.append(time.perf_counter() - t0)
        rows.append({"mode": mode, "fits": len(problems), "first_s": times[0], "repeat_s": min(times[1:]),
                     "converged": all(f.converged for f in fits)})
    return rows


def export_revision(rev: str, dest: Path) -> Path:
    """The files of git revision ``rev`` of this repository in ``dest`` (``git archive``; read-only on the repo)."""
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", "--format=tar", rev], cwd=REPO, capture_output=True)
    if archive.returncode != 0:
        raise SystemExit(f"git archive {rev} failed: {archive.stderr.decode(errors='replace')[-500:]}")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def old_vs_new(map_path: Path, rev: str, repeats: int) -> list[tuple[str, str, dict]]:
    """Cold run of each tree, then ``repeats`` warm runs alternating old and new: (tree, run, result) rows
    (each row is also printed as soon as it is measured, so a run cut short still says what it saw)."""
    rows = []

    def measure(name, run, tree, cache, out):
        r = run_command(map_path, cache, out, tree)
        rows.append((name, run, r))
        print(f"  measured {name} {run}: {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s cpu", flush=True)

    with tempfile.TemporaryDirectory(prefix="jturbo-bench-") as tmp:
        tmp = Path(tmp)
        trees = {"old": export_revision(rev, tmp / "old"), "new": REPO}
        for name, tree in trees.items():
            measure(name, "cold", tree, tmp / f"cache-{name}", tmp / f"{name}-cold")
        for k in range(repeats):
            for name, tree in trees.items():
                measure(name, f"warm {k + 1}", tree, tmp / f"cache-{name}", tmp / f"{name}-warm{k}")
    return rows


def print_old_vs_new(map_path: Path, rev: str, rows) -> None:
    print(f"jturbo compare {map_path.name}: old = {rev}, new = working tree; {os.cpu_count()} CPU(s), "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'tree':<5} {'run':<8} {'wall [s]':>9} {'cpu [s]':>8} {'rows':>5} {'failures':>8}")
    for tree, name, r in rows:
        print(f"{tree:<5} {name:<8} {r['wall_s']:>9.1f} {r['cpu_s']:>8.1f} {r['n_rows']:>5d} {r['failures']:>8d}")
    warm = {t: [r for tt, n, r in rows if tt == t and n != "cold"] for t in ("old", "new")}
    if warm["old"] and warm["new"]:
        w = {t: _median([r["wall_s"] for r in warm[t]]) for t in warm}
        c = {t: _median([r["cpu_s"] for r in warm[t]]) for t in warm}
        print(f"median warm: old {w['old']:.1f} s wall / {c['old']:.1f} s cpu, new {w['new']:.1f} s wall / "
              f"{c['new']:.1f} s cpu; new/old = {w['new'] / w['old']:.2f} (wall), {c['new'] / c['old']:.2f} (cpu)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", type=Path, default=DEFAULT_MAP)
    ap.add_argument("--repeats", type=int, default=2, help="warm runs (default 2)")
    ap.add_argument("--keep-cache", type=Path, default=None, help="use (and keep) this cache folder")
    ap.add_argument("--no-batch-table", action="store_true")
    ap.add_argument("--old", metavar="REV", default=None,
                    help="also measure git revision REV, side by side (old vs new warm time)")
    args = ap.parse_args(argv)
    if args.old:
        print_old_vs_new(args.map, args.old, old_vs_new(args.map, args.old, args.repeats))
        return 0
    with tempfile.TemporaryDirectory(prefix="jturbo-bench-") as tmp:
        tmp = Path(tmp)
        cache = args.keep_cache or tmp / "cache"
        if args.keep_cache and cache.exists() and any(cache.iterdir()):
            raise SystemExit(f"{cache} is not empty: a cold run needs an empty cache")
        rows = [("cold", run_command(args.map, cache, tmp / "cold"))]
        for k in range(args.repeats):
            rows.append((f"warm {k + 1}", run_command(args.map, cache, tmp / f"warm{k}")))
    fams = rows[0][1]["families"]
    print(f"jturbo compare {args.map.name}: {len(fams)} families ({', '.join(fams)}) x all protocols, "
          f"{os.cpu_count()} CPU(s), load average {os.getloadavg()[0]:.1f}")
    print(f"{'run':<8} {'wall [s]':>9} {'cpu [s]':>8} {'target [s]':>10} {'rows':>5} {'failures':>8}")
    for name, r in rows:
        target = TARGETS["cold" if name == "cold" else "warm"]
        print(f"{name:<8} {r['wall_s']:>9.1f} {r['cpu_s']:>8.1f} {target:>10.0f} {r['n_rows']:>5d} {r['failures']:>8d}")
    if not args.no_batch_table:
        print()
        print("loso refits of a base-contract family (jturbo.lab.batched vs one fit after the other):")
        print(f"{'mode':<8} {'fits':>4} {'first call [s]':>15} {'repeat [s]':>11} {'converged':>9}")
        for r in batch_table(args.map):
            print(f"{r['mode']:<8} {r['fits']:>4d} {r['first_s']:>15.2f} {r['repeat_s']:>11.3f} {str(r['converged']):>9}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
