"""Constrained-solver benchmark (issue 22 acceptance 3): jturbo's vmapped SQP vs a loop of SciPy SLSQP.

For each case, a batch of instances (perturbed parameters and starts, seeded) is solved

* by jturbo: ``solve_batch`` (one jit-compiled vmapped call; exact gradients by JAX; compile time
  reported separately, wall time = median over ``--repeats`` calls of the compiled solver),
* by ``scipy.optimize.minimize(method="SLSQP")`` in a Python loop on the *same* JAX functions (jitted,
  called with numpy vectors), with finite-difference gradients (SciPy's default 2-point), ftol 1e-10.

Reported per solver: instances converged, mean iterations, model evaluations (jturbo: value
evaluations + gradient evaluations, listed apart; SciPy: calls of the objective and of each
constraint function, finite-difference calls included), wall time, and the largest relative objective
difference between the two over the instances. Other processes may share the CPU: the load average
is recorded.

A case is a :class:`Case` (a :class:`jturbo.optimize.Problem`, batched starts and parameters), registered
in :data:`CASES`; the engine studies of issue 22 run with ``--study`` (below).

    python benchmarks/optimize.py                 # table
    python benchmarks/optimize.py --json          # one JSON object on stdout
    python benchmarks/optimize.py --case hs71 --instances 64 --repeats 5
    python benchmarks/optimize.py --study bsfc_min   # an engine study (minutes: compiles the engine model)

``--study NAME``: the whole study (all its cases) by jturbo (:func:`jturbo.studies.run.run_study`: one
vmapped SQP call; wall = a second, compiled call of the solve, compile reported apart) and by a loop of
SLSQP over the cases on the same calibration problem (same scaled objective and constraints, same start)
with 2-point finite differences, on the same model compiled for one point (so SciPy pays no padding).
Model evaluations are counted in model points (:class:`jturbo.studies.served_model.ServedModel`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

import jturbo  # noqa: F401  (float64)
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree
from scipy.optimize import minimize

from jturbo.optimize import Problem, solve_batch
from jturbo.optimize.solve import flat_bounds


@dataclass
class Case:
    name: str
    problem: Problem
    starts: Any  #: pytree with a leading instance axis
    params: Any  #: pytree with a leading instance axis, or None
    description: str


def _hs71(nb: int, rng) -> Case:
    def f(u, p):
        return u[0] * u[3] * (u[0] + u[1] + u[2]) + u[2]

    def g(u, p):
        return jnp.stack([p[0] - u[0] * u[1] * u[2] * u[3]])

    def h(u, p):
        return jnp.stack([jnp.sum(u**2) - p[1]])

    params = np.stack([25.0 * (1 + 0.05 * rng.uniform(-1, 1, nb)), 40.0 * (1 + 0.05 * rng.uniform(-1, 1, nb))], axis=1)
    starts = np.clip(np.array([1.0, 5.0, 5.0, 1.0]) + rng.normal(0, 0.3, (nb, 4)), 1.0, 5.0)
    return Case("hs71", Problem(f, g, h, lower=1.0, upper=5.0), starts, params,
                "HS 71, product >= a, sphere = b (a, b +-5 %), bounds [1, 5]")


def _hs76(nb: int, rng) -> Case:
    def f(u, p):
        x1, x2, x3, x4 = u[0], u[1], u[2], u[3]
        return x1**2 + 0.5 * x2**2 + x3**2 + 0.5 * x4**2 - x1 * x3 + x3 * x4 - x1 - 3 * x2 + x3 - x4

    def g(u, p):
        x1, x2, x3, x4 = u[0], u[1], u[2], u[3]
        return jnp.stack([x1 + 2 * x2 + x3 + x4 - p[0], 3 * x1 + x2 + 2 * x3 - x4 - 4.0, 1.5 - x2 - 4 * x3])

    params = (5.0 * (1 + 0.05 * rng.uniform(-1, 1, nb)))[:, None]
    starts = rng.uniform(0.0, 1.0, (nb, 4))
    return Case("hs76", Problem(f, g, lower=0.0), starts, params,
                "HS 76, 3 linear inequalities (1 active), x >= 0 (1 active), first limit +-5 %")


def _hs35(nb: int, rng) -> Case:
    def f(u, p):
        x1, x2, x3 = u[0], u[1], u[2]
        return p[0] - 8 * x1 - 6 * x2 - 4 * x3 + 2 * x1**2 + 2 * x2**2 + x3**2 + 2 * x1 * x2 + 2 * x1 * x3

    def g(u, p):
        return jnp.stack([u[0] + u[1] + 2 * u[2] - p[1]])

    params = np.stack([np.full(nb, 9.0), 3.0 * (1 + 0.05 * rng.uniform(-1, 1, nb))], axis=1)
    starts = rng.uniform(0.0, 1.0, (nb, 3))
    return Case("hs35", Problem(f, g, lower=0.0), starts, params, "HS 35, 1 linear inequality (active), x >= 0")


#: name -> builder(instances, rng) ; the engine studies register theirs here
CASES: dict[str, Callable[[int, Any], Case]] = {"hs71": _hs71, "hs76": _hs76, "hs35": _hs35}


def _instance(tree, i):
    return None if tree is None else jax.tree_util.tree_map(lambda a: np.asarray(a)[i], tree)


def run_jturbo(case: Case, repeats: int) -> dict:
    t0 = time.perf_counter()
    res = solve_batch(case.problem, case.starts, case.params)
    jax.block_until_ready(res)
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = solve_batch(case.problem, case.starts, case.params)
        jax.block_until_ready(res)
        times.append(time.perf_counter() - t0)
    wall = float(np.median(times))
    return {
        "result": res,
        "objective": np.asarray(res.objective),
        "converged": int(np.sum(np.asarray(res.converged))),
        "iterations_mean": float(np.mean(np.asarray(res.iterations))),
        "evaluations": int(np.sum(np.asarray(res.evaluations))),
        "gradient_evaluations": int(np.sum(np.asarray(res.gradient_evaluations))),
        "wall_s": wall,
        "wall_s_all": times,
        "compile_and_first_call_s": first,
    }


def run_scipy(case: Case, repeats: int) -> dict:
    u_one = _instance(case.starts, 0)
    x_one, unravel = ravel_pytree(u_one)
    lo, hi = flat_bounds(case.problem, u_one)
    bounds = [(None if not np.isfinite(a) else a, None if not np.isfinite(b) else b) for a, b in zip(lo, hi)]
    f = jax.jit(lambda x, p: case.problem.objective(unravel(x), p))
    g = jax.jit(lambda x, p: case.problem.inequality_values(unravel(x), p))
    h = jax.jit(lambda x, p: case.problem.equality_values(unravel(x), p))
    p0 = _instance(case.params, 0)
    mi, me = np.asarray(g(x_one, p0)).size, np.asarray(h(x_one, p0)).size
    nb = np.shape(jax.tree_util.tree_leaves(case.starts)[0])[0]

    def solve_all():
        counts = {"f": 0, "g": 0, "h": 0}
        out = []
        for i in range(nb):
            p = _instance(case.params, i)
            x0 = np.asarray(ravel_pytree(_instance(case.starts, i))[0])

            def fo(x, p=p):
                counts["f"] += 1
                return float(f(x, p))

            def go(x, p=p):
                counts["g"] += 1
                return -np.asarray(g(x, p))

            def ho(x, p=p):
                counts["h"] += 1
                return np.asarray(h(x, p))

            cons = ([{"type": "ineq", "fun": go}] if mi else []) + ([{"type": "eq", "fun": ho}] if me else [])
            out.append(minimize(fo, x0, method="SLSQP", bounds=bounds, constraints=cons,
                                options={"ftol": 1e-10, "maxiter": 300}))
        return out, counts

    solve_all()  # compile the jitted functions
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out, counts = solve_all()
        times.append(time.perf_counter() - t0)
    return {
        "objective": np.array([r.fun for r in out]),
        "converged": int(sum(bool(r.success) for r in out)),
        "iterations_mean": float(np.mean([r.nit for r in out])),
        "evaluations": int(counts["f"] + counts["g"] + counts["h"]),
        "evaluations_by_function": counts,
        "wall_s": float(np.median(times)),
        "wall_s_all": times,
    }


def bench(names, instances: int, repeats: int, seed: int) -> dict:
    rows = []
    for name in names:
        case = CASES[name](instances, np.random.default_rng(seed))
        jt = run_jturbo(case, repeats)
        sp = run_scipy(case, repeats)
        rel = np.abs(jt["objective"] - sp["objective"]) / np.maximum(np.abs(sp["objective"]), 1e-12)
        rows.append({
            "case": name,
            "description": case.description,
            "instances": instances,
            "jturbo": {k: v for k, v in jt.items() if k not in ("result", "objective")},
            "scipy_slsqp_fd": {k: v for k, v in sp.items() if k != "objective"},
            "objective_max_rel_diff": float(rel.max()),
            "speedup_wall": sp["wall_s"] / jt["wall_s"],
        })
    return {
        "benchmark": "optimize",
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "loadavg": list(os.getloadavg()),
                    "jax": jax.__version__, "device": str(jax.devices()[0])},
        "repeats": repeats,
        "seed": seed,
        "cases": rows,
    }


def table(report: dict) -> str:
    head = (f"{'case':6} {'solver':14} {'conv':>7} {'iter':>6} {'evals':>8} {'grads':>7} {'wall s':>9} "
            f"{'compile s':>9} {'speedup':>8} {'|df|/f':>9}")
    lines = [head, "-" * len(head)]
    for r in report["cases"]:
        j, s, n = r["jturbo"], r["scipy_slsqp_fd"], r["instances"]
        lines.append(f"{r['case']:6} {'jturbo SQP':14} {j['converged']:>3}/{n:<3} {j['iterations_mean']:6.1f} "
                     f"{j['evaluations']:8d} {j['gradient_evaluations']:7d} {j['wall_s']:9.4f} "
                     f"{j['compile_and_first_call_s']:9.2f} {r['speedup_wall']:8.1f} {r['objective_max_rel_diff']:9.1e}")
        lines.append(f"{'':6} {'SciPy SLSQP FD':14} {s['converged']:>3}/{n:<3} {s['iterations_mean']:6.1f} "
                     f"{s['evaluations']:8d} {'-':>7} {s['wall_s']:9.4f} {'-':>9}")
    m = report["machine"]
    lines.append(f"(median of {report['repeats']} repeats; load average {m['loadavg'][0]:.1f} on {m['cpus']} CPUs; {m['device']})")
    return "\n".join(lines)


def bench_study(name: str, data_root=None, say=print, write=None) -> dict:
    """jturbo vs SciPy SLSQP (FD) on a whole engine study (module docstring); ``write``: also write the
    study's result folder there (:mod:`jturbo.studies.report`, through jturbo.io.output_folder)."""
    from jturbo.optimize import SQPOptions, calibration_problem
    from jturbo.studies import cng
    from jturbo.studies.run import build_model, calibration_model, run_study
    from jturbo.studies.spec import load_study

    spec = load_study(name, data_root=data_root)
    nc = len(spec.cases)
    model, sm = build_model(spec, nc, say)
    run = run_study(spec, say, served=sm)
    if write is not None:
        from pathlib import Path

        from jturbo.io.output_folder import output_folder
        from jturbo.studies.report import write_result_folder

        with output_folder(Path(write), inputs=[spec.compressor_map, spec.turbine_map],
                           command=f"benchmarks/optimize.py --study {name} --write {write}") as tmp:
            write_result_folder(tmp, run.result, run.histories, spec.resolved_source())
        say(f"study result folder written to {write}")
    cp, params = run.problem, run.params
    options = SQPOptions(tol=spec.tol, max_iter=spec.max_iter)
    n0 = (sm.points_evaluated, sm.points_differentiated)
    t0 = time.perf_counter()
    res = cp.solve(params, options=options)
    jax.block_until_ready(res)
    wall_jt = time.perf_counter() - t0
    jt = {"converged": int(np.sum(np.asarray(res.converged))), "iterations": np.asarray(res.iterations).tolist(),
          "points_evaluated": sm.points_evaluated - n0[0], "points_differentiated": sm.points_differentiated - n0[1],
          "calls": None, "wall_s": wall_jt, "compile_and_first_solve_s": run.result["timing_s"]["solve"],
          "objective": [c["objective_opt"] for c in run.result["cases"]],
          "kkt": np.asarray(res.kkt_residual).tolist()}
    say("SciPy: compiling the model for one point")
    sm1 = cng.served(model, 1)
    cp1 = calibration_problem(spec.optimisation, calibration_model(sm1), cng.CONTROLS, jnp.zeros(3), path=spec.path)
    prob = cp1.problem()
    names = cp1.control_names
    scale = np.array([c.scale for c in cp1.controls])
    bounds = [(c.lower / c.scale, c.upper / c.scale) for c in cp1.controls]
    f = jax.jit(lambda u, p: prob.objective(u, p))
    g = jax.jit(lambda u, p: prob.inequality(u, p))
    keys = ("model", "base", "f_scale", "limit", "scale")

    def p_of(i):
        return {k: jax.tree_util.tree_map(lambda a: np.asarray(a)[i], params[k]) for k in keys}

    def u_of(x):
        return {n: x[j] * scale[j] for j, n in enumerate(names)}

    f(u_of(np.array([c.lower / c.scale for c in cp1.controls])), p_of(0))  # compile (one point)
    g(u_of(np.array([c.lower / c.scale for c in cp1.controls])), p_of(0))
    n1 = sm1.points_evaluated
    t0 = time.perf_counter()
    out = []
    for i in range(nc):
        p = p_of(i)
        x0 = np.array([params["base"][n][i] for n in names]) / scale
        out.append(minimize(lambda x: float(f(u_of(x), p)), x0, method="SLSQP", bounds=bounds,
                            constraints=[{"type": "ineq", "fun": lambda x: -np.asarray(g(u_of(x), p))}],
                            options={"ftol": 1e-10, "maxiter": 300}))
    wall_sp = time.perf_counter() - t0
    obj_sp = [float(r.fun) * float(params["f_scale"][i]) for i, r in enumerate(out)]
    sp = {"converged": int(sum(bool(r.success) for r in out)), "iterations": [int(r.nit) for r in out],
          "points_evaluated": sm1.points_evaluated - n1, "wall_s": wall_sp, "objective": obj_sp,
          "messages": [str(r.message) for r in out],
          "controls": [{n: float(r.x[j] * scale[j]) for j, n in enumerate(names)} for r in out]}
    rel = [abs(a - b) / abs(b) for a, b in zip(jt["objective"], obj_sp)]
    return {"benchmark": "optimize-study", "study": name, "cases": [c["name"] for c in spec.cases],
            "jturbo": jt, "scipy_slsqp_fd": sp, "objective_rel_diff": rel, "speedup_wall": wall_sp / wall_jt,
            "result": run.result,
            "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "loadavg": list(os.getloadavg()),
                        "jax": jax.__version__, "device": str(jax.devices()[0])}}


def study_table(r: dict) -> str:
    j, s = r["jturbo"], r["scipy_slsqp_fd"]
    n = len(r["cases"])
    lines = [f"study {r['study']} ({n} cases)",
             f"  jturbo SQP (vmapped): converged {j['converged']}/{n}, iterations {j['iterations']}, model points "
             f"{j['points_evaluated']} (of which differentiated {j['points_differentiated']}), wall {j['wall_s']:.2f} s "
             f"(compile + first solve {j['compile_and_first_solve_s']:.1f} s)",
             f"  SciPy SLSQP FD (loop): converged {s['converged']}/{n}, iterations {s['iterations']}, model points "
             f"{s['points_evaluated']}, wall {s['wall_s']:.2f} s",
             f"  speedup {r['speedup_wall']:.1f}x; objective rel. diff per case "
             + ", ".join(f"{d:.1e}" for d in r["objective_rel_diff"]),
             f"  (load average {r['machine']['loadavg'][0]:.1f} on {r['machine']['cpus']} CPUs)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", action="append", choices=sorted(CASES), help="a case (repeatable; default: all)")
    ap.add_argument("--instances", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=22)
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--study", help="an engine study instead of the HS cases: bsfc_min")
    ap.add_argument("--write", metavar="DIR", help="with --study: also write the study's result folder to DIR")
    args = ap.parse_args(argv)
    if args.study:
        from jturbo.runtime import enable_cache

        enable_cache()
        t0 = time.perf_counter()
        report = bench_study(args.study, say=lambda m: print(f"[{time.perf_counter() - t0:7.1f} s] {m}",
                                                             file=sys.stderr, flush=True), write=args.write)
        if args.json:
            json.dump(report, sys.stdout, indent=1)
            sys.stdout.write("\n")
        else:
            print(study_table(report))
        return 0
    report = bench(args.case or list(CASES), args.instances, args.repeats, args.seed)
    if args.json:
        json.dump(report, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(table(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
