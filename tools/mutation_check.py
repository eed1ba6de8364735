"""Mutation check: does the suite notice when one fitted model is 5 % wrong?

    python tools/mutation_check.py                    # every target of TARGETS (tens of minutes on 2 cores)
    python tools/mutation_check.py canova wiebe       # only these
    python tools/mutation_check.py --factor 0.95 mls
    python tools/mutation_check.py --list             # the targets and the tests each one runs

For each target it runs that target's accuracy tests (:data:`TARGETS`: the family's own test file, its
every-map test, its notebook numbers where they are cheap; never the family-contract regression guard,
which records parameters to 1e-9 and would catch any change trivially) once with the model mutated by the
pytest plugin ``tools/mutation_plugin.py`` (every fitted parameter x ``--factor``; for ``wiebe`` the
reported fit; for ``compensator`` its reference voltage; ``ranking`` swaps the lab's first two
families), and prints a table: how many tests ran, how many failed. A target whose mutation no test
notices (0 failed) is listed as SURVIVED and the command exits 1. The result of the last full run is in
``docs/notes/2026-12-22-guard-tests.md``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
T = "tests/compressor/"
EVERY_MAP_DD = T + "test_every_map_data_driven.py::test_mls_and_hybrid_on_every_canonical_compressor_map"
EVERY_MAP_MLP = T + "test_every_map_data_driven.py::test_mlp_on_every_canonical_compressor_map"
GREYBOX = [T + "test_real_maps_greybox.py"]
TURBINE = ["tests/turbine/test_turbine_real_maps.py"]

#: target -> pytest arguments (accuracy tests only: no regression guard)
TARGETS: dict[str, list[str]] = {
    "canova": GREYBOX + [T + "test_canova.py"],
    "canova_staged": GREYBOX,
    "jensen_kristensen": GREYBOX + [T + "test_jensen_kristensen.py"],
    "mueller": GREYBOX + [T + "test_mueller.py"],
    "ellipse": [T + "test_ellipse.py"],
    "zslm": [T + "test_zslm.py"],
    "mls": [T + "test_mls.py", EVERY_MAP_DD],
    "hybrid": [T + "test_hybrid.py", EVERY_MAP_DD],
    "mlp": [T + "test_mlp.py", T + "test_mlp_lm.py", EVERY_MAP_MLP],
    "mlp_model1": [T + "test_mlp.py", T + "test_mlp_lm.py"],
    "canova_turbine": TURBINE + ["tests/turbine/test_turbine_canova.py"],
    "canova_turbine_staged": TURBINE + ["tests/turbine/test_turbine_canova.py"],
    "jk_effective_area": TURBINE,
    "vgt_nozzle": ["tests/turbine/test_turbine_nozzles.py"],
    "mlp_turbine": ["tests/turbine/test_turbine_mlp.py"] + TURBINE,
    "wiebe": ["tests/combustion/test_wiebe_fit.py"],
    "compensator": ["tests/actuator/test_actuator_control.py",
                    "tests/mvem/test_boost_loop.py::test_voltage_drop_compensated_mean_error_within_1_kPa"],
    "ranking": ["tests/lab/test_ranking_rule.py", "tests/lab/test_degenerate.py"],
}
SUMMARY = re.compile(r"(\d+) (passed|failed|error|errors|skipped|xfailed|xpassed|deselected)")


def run_target(target: str, factor: float) -> dict:
    env = dict(os.environ, JTURBO_MUTATE=target, JTURBO_MUTATE_FACTOR=str(factor),
               PYTHONPATH=os.pathsep.join([str(REPO / "tools"), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "mutation_plugin", "-p", "no:cacheprovider",
           "-m", "not manual", "-o", "addopts=", *TARGETS[target]]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    tail = (out.stdout.strip().splitlines() or [""])[-1]
    counts = {k: int(n) for n, k in SUMMARY.findall(tail)}
    failed = counts.get("failed", 0) + counts.get("error", 0) + counts.get("errors", 0)
    return {"target": target, "ran": failed + counts.get("passed", 0), "failed": failed,
            "wall_s": time.perf_counter() - t0, "summary": tail}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("targets", nargs="*", help=f"targets (default: all): {', '.join(TARGETS)}")
    ap.add_argument("--factor", type=float, default=1.05, help="parameter factor (default %(default)s)")
    ap.add_argument("--list", action="store_true", help="print the targets and their tests, run nothing")
    a = ap.parse_args(argv)
    targets = a.targets or list(TARGETS)
    unknown = [t for t in targets if t not in TARGETS]
    if unknown:
        ap.error(f"unknown target(s) {', '.join(unknown)}; known: {', '.join(TARGETS)}")
    if a.list:
        for t in targets:
            print(f"{t}: {' '.join(TARGETS[t])}")
        return 0
    print(f"| target | tests run | failed (mutation x {a.factor}) | verdict | wall [s] |\n|---|---|---|---|---|")
    survived = []
    for t in targets:
        r = run_target(t, a.factor)
        verdict = "caught" if r["failed"] else ("SURVIVED" if r["ran"] else f"NO TESTS RAN ({r['summary']})")
        if not r["failed"]:
            survived.append(t)
        print(f"| {t} | {r['ran']} | {r['failed']} | {verdict} | {r['wall_s']:.0f} |", flush=True)
    if survived:
        print(f"not caught: {', '.join(survived)}", file=sys.stderr)
    return 1 if survived else 0


if __name__ == "__main__":
    raise SystemExit(main())
