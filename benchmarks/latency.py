"""Interactive latency (issue 26): one jturbo command, as a whole process, against the few lines of
SciPy a user would otherwise write; cold and warm persistent compilation cache.

    python benchmarks/latency.py [--quick] [--repeats N] [--map PATH] [--json]

Every case is a fresh process (``subprocess``; wall time, CPU time and peak RSS of that process from
``os.wait4``). Round 0 is *cold*: each jturbo case gets its own EMPTY cache folder
(``JTURBO_CACHE_DIR``). Rounds 1..N are *warm*: the same folders, filled by the cold round. The
reference processes (``import jax``, the SciPy script) run in every round, interleaved with the jturbo
cases, so that a ratio compares processes that ran in the same minutes of a (possibly loaded) machine;
the reference time of a ratio is the median over all rounds, the jturbo time the cold run or the median
of the warm runs. Wall-time ratios are the targets; CPU-time ratios are printed too (steadier on a
shared machine).

Cases:

- ``import_jax`` / ``import_jturbo``: ``python -c "import jax"`` / ``"import jturbo"``;
- ``scipy_canova`` (reference): :data:`SCIPY_CANOVA`, pandas + ``scipy.optimize.least_squares`` on the
  same Canova law (spec 02 (2.37)-(2.44): flow law on the pressure ratio, then the corrected-power
  efficiency law, c0 = 0) as ``jturbo fit --family canova``; it reaches the same in-map errors (both
  are printed);
- ``info``, ``fit_canova``, ``fit_ellipse``, ``fit_mls`` and, without ``--quick``, ``fit_mlp`` and
  ``wiebe`` (double Wiebe through the pressure, small-diesel trace of the repository's ``data/``).

``jturbo actuator identify`` is not timed: the reference experiments are only written by the
identification chain (``identification/wastegate_identify.py``, minutes), and the SciPy identification
(``solve_ivp`` + ``least_squares``) of the same actuator model is not written here; its ratio is ``null``.

Where the time of a jturbo process goes: each jturbo case runs ``jturbo.cli.main`` in a small wrapper
(:data:`WRAPPER`, otherwise what ``python -m jturbo`` does, including the ``os._exit``) that listens to
``jax.monitoring`` and reports, summed over the process: ``import_s`` (jax + ``jturbo.cli``),
``trace_s`` (jaxpr tracing, ``/jax/core/compile/jaxpr_trace_duration``; nested jits are counted inside
their caller too, so this can exceed the real share), ``lower_s`` (jaxpr -> MLIR), ``compile_s``
(XLA compilation, backend compile minus cache loads), ``cache_load_s`` (reading executables from the
persistent cache), ``hits``/``misses`` of the cache, and ``rest_s`` = the command's time minus
trace/lower/compile/load: execution, Python overhead, reading the map, argparse's imports of the
command modules. ``startup_s`` is the process wall time outside the wrapper's clock (interpreter start
and exit).

``--json`` prints one object: ``ratio_fit_canova_warm``, ``ratio_fit_canova_cold``,
``ratio_fit_ellipse_warm``, ``ratio_fit_mls_warm``, ``wiebe_warm_s``, ``ratio_actuator_warm``,
``ratio_import`` (jturbo time / reference time; ``null`` where a case was skipped), ``cpu_ratios``,
``targets``, and ``cases`` (every raw time). Targets (issue 26): canova warm <= 1.0, cold <= 3.0,
ellipse and mls warm <= 2.0, wiebe warm <= 5 s, actuator <= 0.2, import <= 1.5.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data"  # the repository's copy of the shared data set (tools/sync_data.py)
DEFAULT_MAP = DATA / "maps" / "canonical" / "gt35v_compressor.csv"
WIEBE = DATA / "engine" / "small_diesel_3396rpm_wiebepy"

TARGETS = {"ratio_fit_canova_warm": 1.0, "ratio_fit_canova_cold": 3.0, "ratio_fit_ellipse_warm": 2.0,
           "ratio_fit_mls_warm": 2.0, "wiebe_warm_s": 5.0, "ratio_actuator_warm": 0.2, "ratio_import": 1.5}

#: the SciPy script a user would write for a Canova fit of a canonical compressor map (argv[1]); it
#: prints the in-map errors as JSON. Same law, reference state and tip radius as jturbo's canova family.
SCIPY_CANOVA = r'''
import json, sys
import numpy as np
import pandas as pd
from scipy.optimize import least_squares

df = pd.read_csv(sys.argv[1], comment="#")
N, m, pr, eta = (df[c].to_numpy(float) for c in
                 ("speed_corr_rpm", "mass_flow_corr_kg_s", "pressure_ratio", "efficiency"))
T, p, r = 298.0, 1e5, 0.038                     # the map's reference state, tip radius (D = 76 mm)
R, cp = 287.05, 1005.0
k = cp / (cp - R)
U = np.pi * N * r / 30.0
Ma = U / np.sqrt(k * R * T)
Phi = m * R * T / ((np.pi**2 / 30.0) * r**3 * p * N)

def pr_of(x):                                   # Psi = (k1 + k2 Phi)/(k3 - Phi), k_i = k_i1 + k_i2 Ma
    k1, k2, k3 = (x[2 * i] + x[2 * i + 1] * Ma for i in range(3))
    psi = (k1 + k2 * Phi) / (k3 - Phi)
    return (1.0 + psi * U**2 / (2.0 * cp * T)) ** (k / (k - 1.0))

flow = least_squares(lambda x: pr_of(x) / pr - 1.0, [0.5, 0.0, -1.0, 0.0, 1.2 * Phi.max(), 0.0], method="lm")
pi_fit = pr_of(flow.x)
w_is = m * T * cp * (pi_fit ** ((k - 1.0) / k) - 1.0)

def eta_of(c):                                  # P = b1 m^3 + b2 m^2 + b3 m + P0, b = c1 Ma + c2 Ma^2 + c3 Ma^3
    b = [np.polyval([*c[3 * i:3 * i + 3][::-1], 0.0], Ma) for i in range(4)]
    return w_is / (((b[0] * m + b[1]) * m + b[2]) * m + b[3])

P_meas = m * T * cp * (pr ** ((k - 1.0) / k) - 1.0) / eta
A = np.stack([Ma**j * m**q for q in (3, 2, 1, 0) for j in (1, 2, 3)], axis=1)
c0 = np.linalg.lstsq(A, P_meas, rcond=None)[0]  # start: linear fit of the measured power
eff = least_squares(lambda c: eta_of(c) - eta, c0, method="lm", x_scale="jac")
e_pr = 100 * (pi_fit - pr) / pr
e_eta = 100 * (eta_of(eff.x) - eta)
print(json.dumps({"rms_pr_pct": float(np.sqrt(np.mean(e_pr**2))),
                  "rms_eff_pts": float(np.sqrt(np.mean(e_eta**2))),
                  "converged": bool(flow.success and eff.success)}))
'''

#: runs ``jturbo.cli.main(sys.argv[1:])`` as ``python -m jturbo`` does, and writes where the time went
#: (jax.monitoring) to the file named by $JTURBO_LATENCY_STATS
WRAPPER = r'''
import json, os, sys, time
t0 = time.perf_counter()
import jax
from jax import monitoring
acc, n = {}, {}
monitoring.register_event_duration_secs_listener(
    lambda event, secs, **kw: acc.__setitem__(event, acc.get(event, 0.0) + secs))
monitoring.register_event_listener(lambda event, **kw: n.__setitem__(event, n.get(event, 0) + 1))
from jturbo.cli import main
t1 = time.perf_counter()
code = main(sys.argv[1:])
t2 = time.perf_counter()
backend = acc.get("/jax/core/compile/backend_compile_duration", 0.0)
load = acc.get("/jax/compilation_cache/cache_retrieval_time_sec", 0.0)
trace = acc.get("/jax/core/compile/jaxpr_trace_duration", 0.0)
lower = acc.get("/jax/core/compile/jaxpr_to_mlir_module_duration", 0.0)
stats = {"import_s": t1 - t0, "command_s": t2 - t1, "trace_s": trace, "lower_s": lower,
         "compile_s": backend - load, "cache_load_s": load,
         "rest_s": (t2 - t1) - trace - lower - backend,
         "hits": n.get("/jax/compilation_cache/cache_hits", 0),
         "misses": n.get("/jax/compilation_cache/cache_misses", 0), "inside_s": t2 - t0}
with open(os.environ["JTURBO_LATENCY_STATS"], "w") as f:
    json.dump(stats, f)
for s in (sys.stdout, sys.stderr):
    s.flush()
os._exit(code)
'''


def run_process(cmd: list[str], env: dict, cwd: Path) -> dict:
    """Run ``cmd``; its wall time, CPU time (user + system) and peak RSS [MiB] (os.wait4), output."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=out, stderr=err, env=env, cwd=cwd)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)  # reaped here: Popen must not wait again
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(errors="replace"), err.read().decode(errors="replace")
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, cmd))} failed ({p.returncode}):\n{stderr[-3000:]}")
    return {"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "rss_mib": ru.ru_maxrss / 1024.0,
            "stdout": stdout}


def cases(map_path: Path, quick: bool, work: Path) -> list[dict]:
    """(name, kind, argv): kind "ref" (reference process), "jturbo" (through :data:`WRAPPER`, own cache)."""
    script = work / "scipy_canova.py"
    script.write_text(SCIPY_CANOVA)
    out = [
        {"name": "import_jax", "kind": "ref", "argv": ["-c", "import jax"]},
        {"name": "import_jturbo", "kind": "ref", "argv": ["-c", "import jturbo"]},
        {"name": "scipy_canova", "kind": "ref", "argv": [str(script), str(map_path)]},
        {"name": "info", "kind": "jturbo", "argv": ["info", str(map_path), "--json"]},
    ]
    families = ("canova", "ellipse", "mls") if quick else ("canova", "ellipse", "mls", "mlp")
    out += [{"name": f"fit_{f}", "kind": "jturbo", "argv": ["fit", str(map_path), "--family", f, "--json"]}
            for f in families]
    if not quick:
        out.append({"name": "wiebe", "kind": "jturbo", "out": True,
                    "argv": ["wiebe", str(WIEBE / "pressure_trace.csv"), "--engine", str(WIEBE / "engine.csv"),
                             "--model", "double", "--target", "pressure", "--json"]})
    return out


def run_case(case: dict, work: Path, round_no: int) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    for name in ("JTURBO_NO_CACHE", "JTURBO_JAX_CACHE", "JTURBO_JAX_CACHE_DIR", "JAX_COMPILATION_CACHE_DIR"):
        env.pop(name, None)
    if case["kind"] == "ref":
        env["JTURBO_NO_CACHE"] = "1"  # `import jturbo` writes nothing anyway; the SciPy script has no cache
        return run_process([sys.executable, *case["argv"]], env, work)
    env["JTURBO_CACHE_DIR"] = str(work / "cache" / case["name"])
    stats = work / f"{case['name']}-{round_no}.json"
    env["JTURBO_LATENCY_STATS"] = str(stats)
    argv = list(case["argv"])
    if case.get("out"):
        out = work / f"out-{case['name']}-{round_no}"
        argv += ["--out", str(out)]
    r = run_process([sys.executable, "-c", WRAPPER, *argv], env, work)
    r["split"] = json.loads(stats.read_text())
    r["split"]["startup_s"] = r["wall_s"] - r["split"]["inside_s"]
    return r


def fit_error(stdout: str) -> float | None:
    """The pressure-ratio RMS error [%] in a ``jturbo fit --json`` or SciPy-script output."""
    d = json.loads(stdout)
    if "rms_pr_pct" in d:
        return d["rms_pr_pct"]
    return next((m["rms_pct"] for m in d.get("metrics", []) if m["output"] == "pressure_ratio"), None)


def measure(map_path: Path, quick: bool, repeats: int, work: Path, progress=print) -> dict:
    todo = cases(map_path, quick, work)
    runs = {c["name"]: [] for c in todo}
    for round_no in range(repeats + 1):
        for c in todo:
            r = run_case(c, work, round_no)
            r["round"] = round_no
            runs[c["name"]].append(r)
            progress(f"round {round_no} ({'cold' if round_no == 0 else 'warm'}) {c['name']}: "
                     f"{r['wall_s']:.2f} s wall, {r['cpu_s']:.2f} s CPU")
    out = {}
    for name, rs in runs.items():
        kind = next(c["kind"] for c in todo if c["name"] == name)
        warm = rs[1:] if kind == "jturbo" else rs
        d = {"kind": kind,
             "walls_s": [r["wall_s"] for r in rs], "cpus_s": [r["cpu_s"] for r in rs],
             "rss_mib": max(r["rss_mib"] for r in rs),
             "warm_wall_s": statistics.median(r["wall_s"] for r in warm),
             "warm_cpu_s": statistics.median(r["cpu_s"] for r in warm)}
        if kind == "jturbo":
            d.update(cold_wall_s=rs[0]["wall_s"], cold_cpu_s=rs[0]["cpu_s"], cold_split=rs[0]["split"],
                     warm_split=rs[-1]["split"])
        if name.startswith("fit_") or name == "scipy_canova":
            d["rms_pr_pct"] = fit_error(rs[-1]["stdout"])
        out[name] = d
    return out


def ratios(c: dict) -> dict:
    ref = c["scipy_canova"]

    def ratio(name, which, key="wall"):
        if name not in c:
            return None
        return c[name][f"{which}_{key}_s"] / ref[f"warm_{key}_s"]

    d = {"ratio_fit_canova_warm": ratio("fit_canova", "warm"),
         "ratio_fit_canova_cold": ratio("fit_canova", "cold"),
         "ratio_fit_ellipse_warm": ratio("fit_ellipse", "warm"),
         "ratio_fit_mls_warm": ratio("fit_mls", "warm"),
         "wiebe_warm_s": c["wiebe"]["warm_wall_s"] if "wiebe" in c else None,
         "ratio_actuator_warm": None,
         "ratio_import": c["import_jturbo"]["warm_wall_s"] / c["import_jax"]["warm_wall_s"]}
    d["cpu_ratios"] = {
        "fit_canova_warm": ratio("fit_canova", "warm", "cpu"), "fit_canova_cold": ratio("fit_canova", "cold", "cpu"),
        "fit_ellipse_warm": ratio("fit_ellipse", "warm", "cpu"), "fit_mls_warm": ratio("fit_mls", "warm", "cpu"),
        "import": c["import_jturbo"]["warm_cpu_s"] / c["import_jax"]["warm_cpu_s"]}
    return d


def table(c: dict) -> str:
    head = ("| case | cold wall [s] | cold CPU [s] | warm wall [s] | warm CPU [s] | RSS [MiB] | warm split: "
            "startup / import / trace / lower / compile / cache load / rest [s] (last warm run) | "
            "hits/misses (cold; warm) |")
    rows = [head, "|" + "---|" * 8]
    for name, d in c.items():
        if d["kind"] == "ref":
            rows.append(f"| {name} (reference, every round) | - | - | {d['warm_wall_s']:.2f} | "
                        f"{d['warm_cpu_s']:.2f} | {d['rss_mib']:.0f} | - | - |")
            continue
        s = d["warm_split"]
        split = " / ".join(f"{s[k]:.2f}" for k in ("startup_s", "import_s", "trace_s", "lower_s", "compile_s",
                                                   "cache_load_s", "rest_s"))
        hm = f"{d['cold_split']['hits']}/{d['cold_split']['misses']}; {s['hits']}/{s['misses']}"
        rows.append(f"| {name} | {d['cold_wall_s']:.2f} | {d['cold_cpu_s']:.2f} | {d['warm_wall_s']:.2f} | "
                    f"{d['warm_cpu_s']:.2f} | {d['rss_mib']:.0f} | {split} | {hm} |")
    return "\n".join(rows) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="skip the slow cases (fit mlp, wiebe)")
    ap.add_argument("--repeats", type=int, default=None, help="warm rounds (default 3, --quick 2)")
    ap.add_argument("--map", type=Path, default=DEFAULT_MAP)
    ap.add_argument("--json", action="store_true", help="print one JSON object (the table goes to stderr)")
    args = ap.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (2 if args.quick else 3)
    if repeats < 1:
        raise SystemExit("--repeats must be >= 1 (the warm rounds)")
    if not args.quick and not WIEBE.is_dir():
        raise SystemExit(f"{WIEBE} not found (the wiebe case needs the repository's data/); use --quick")
    work = Path(tempfile.mkdtemp(prefix="jturbo-latency-"))
    try:
        c = measure(args.map, args.quick, repeats, work, progress=lambda s: print(s, file=sys.stderr))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for d in c.values():
        d.pop("stdout", None)
    r = ratios(c)
    report = {**r, "targets": TARGETS, "quick": args.quick, "repeats": repeats, "map": str(args.map),
              "cpu_count": os.cpu_count(), "load_avg": os.getloadavg(), "cases": c}
    text = table(c) + "".join(
        f"{k}: {'-' if r[k] is None else format(r[k], '.2f')} (target <= {TARGETS[k]})\n" for k in TARGETS)
    text += (f"pressure-ratio RMS [%]: SciPy {c['scipy_canova']['rms_pr_pct']:.4f}, "
             f"jturbo canova {c['fit_canova']['rms_pr_pct']:.4f}\n")
    if args.json:
        print(text, file=sys.stderr, end="")
        print(json.dumps(report))
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
