"""Batch-fitting benchmark: jturbo's vmapped Levenberg-Marquardt vs loops of SciPy and vs optimistix.

Problem (issue 3 acceptance): N perturbed copies (default 256) of the real GT35V compressor map
(51 points, 7 speed lines), each fitted with the rational speed-line model of spec 02 (2.40) in the
dimensionless groups of spec 01 (2.37)-(2.39),

    Psi = (k1 + k2 Phi) / (k3 - Phi),   k_i = a_i + b_i Ma + c_i Ma^2        (9 parameters)

(spec 02 (2.41) makes k_i linear in Ma; on this map that 6-parameter form puts the pole inside the
highest speed line, so the benchmark uses the quadratic form, still a 6-12 parameter problem).
Each copy perturbs corrected flow by 1 % and pressure ratio by 0.5 % (seeded) and starts from the
reference fit (of the unperturbed map) perturbed by 1 % (seeded; 5 % already sends some starts
across the pole into other basins, for SciPy as for jturbo). Every solver gets the same initial guesses:

* jturbo ``fit_batch`` (one jit-compiled batched solve, default work queue of 64 lanes; compile time
  reported separately): headline with ``covariance=False`` (the same work as SciPy's least_squares,
  which computes no covariance), and the default with covariance, rank and conditioning by SVD,
* a Python loop of ``scipy.optimize.least_squares(method="lm")`` with a hand-written numpy
  analytic Jacobian, and with finite differences (same tolerances 1e-10),
* ``optimistix.LevenbergMarquardt`` under ``jax.vmap`` (reference implementation),
* jturbo loop variants: work queue (default), plain vmapped while loop, vmapped while loop with 2
  steps per trip, fixed iteration budget with convergence masks (budget = the slowest lane's step
  count, the most favourable case, and half of it).

Timings are repeated (``--repeats``) round-robin over all solvers (so each sees the same machine
load) and reported as median [best, worst]; ratios use medians from the same run and are also given
per repeat. Other processes may share the CPU: the load average is recorded.

    python benchmarks/batch_fit.py            # table + benchmarks/results/batch_fit.json
    python benchmarks/batch_fit.py --json     # one JSON object on stdout
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import jturbo  # noqa: F401  (float64)
import jax
import jax.numpy as jnp
import optimistix as optx
from scipy.optimize import least_squares as scipy_least_squares

from jturbo.data import sample_path
from jturbo.fitting import SolverOptions, fit_batch, least_squares

HERE = Path(__file__).resolve().parent
DATA_MAP = HERE.parent / "data" / "maps" / "canonical" / "gt35v_compressor.csv"

# air, spec 01 §1.5
R_AIR, CP_AIR, K_AIR = 287.05, 1005.0, 1.4
TOL = 1e-10
WINDOW_S = 0.4


# ----------------------------------------------------------------------------- data


def load_map():
    path = DATA_MAP if DATA_MAP.is_file() else sample_path("gt35v_compressor.csv")
    meta = {}
    for line in path.read_text().splitlines():
        if line.startswith("#") and ":" in line:
            k, v = line[1:].split(":", 1)
            meta[k.strip()] = v.strip()
    df = pd.read_csv(path, comment="#")
    return path, meta, df


def groups(N_rpm, m_corr, pr, T_ref, p_ref, D):
    """Ma (2.37), Phi (2.38), Psi (2.39) of spec 01 §1.4."""
    r = D / 2
    U = np.pi * N_rpm * r / 30
    ma = U / np.sqrt(K_AIR * R_AIR * T_ref)
    phi = m_corr * R_AIR * T_ref / ((np.pi**2 / 30) * r**3 * p_ref * N_rpm)
    psi = 2 * CP_AIR * T_ref * (pr ** ((K_AIR - 1) / K_AIR) - 1) / U**2
    return ma, phi, psi


def make_problems(n_problems: int, seed: int = 0):
    path, meta, df = load_map()
    T_ref, p_ref = float(meta["T_ref_K"]), float(meta["p_ref_Pa"])
    D = float(meta["impeller_tip_diameter_m"])
    N = df["speed_corr_rpm"].to_numpy(float)
    m = df["mass_flow_corr_kg_s"].to_numpy(float)
    pr = df["pressure_ratio"].to_numpy(float)
    rng = np.random.default_rng(seed)
    MA, PHI, PSI = [], [], []
    for _ in range(n_problems):
        mi = m * (1 + 0.01 * rng.standard_normal(m.size))
        pi = pr * (1 + 0.005 * rng.standard_normal(pr.size))
        ma, phi, psi = groups(N, mi, pi, T_ref, p_ref, D)
        MA.append(ma), PHI.append(phi), PSI.append(psi)
    ma0, phi0, psi0 = groups(N, m, pr, T_ref, p_ref, D)
    return path, (ma0, phi0, psi0), (np.array(MA), np.array(PHI), np.array(PSI))


# ----------------------------------------------------------------------------- model


def coefficients(k, ma):
    k1 = k[0] + k[1] * ma + k[2] * ma**2
    k2 = k[3] + k[4] * ma + k[5] * ma**2
    k3 = k[6] + k[7] * ma + k[8] * ma**2
    return k1, k2, k3


def psi_model(k, phi, ma):
    """spec 02 (2.40) with k_i quadratic in Ma."""
    k1, k2, k3 = coefficients(k, ma)
    return (k1 + k2 * phi) / (k3 - phi)


def residual(params, data):
    ma, phi, psi = data
    return psi_model(params, phi, ma) - psi


def np_jacobian(k, phi, ma):
    k1, k2, k3 = coefficients(k, ma)
    den = k3 - phi
    d1, d2, d3 = 1 / den, phi / den, -(k1 + k2 * phi) / den**2
    M = np.stack([np.ones_like(ma), ma, ma**2], axis=1)
    return np.concatenate([d1[:, None] * M, d2[:, None] * M, d3[:, None] * M], axis=1)


def initial_guesses(ref, n_problems, seed=1):
    """(k_ref, starts, first least_squares call: (wall s, compile s)) -- k_ref fits the unperturbed map."""
    ma0, phi0, psi0 = ref
    generic = np.array([0.2, 0.0, 0.0, -1.0, 0.0, 0.0, 0.2, 0.0, 0.0])
    t0 = time.perf_counter()
    fit = least_squares(residual, generic, (ma0, phi0, psi0), options=SolverOptions(throw=True))
    first_call = (time.perf_counter() - t0, fit.timings["compile_s"])
    k_ref = np.asarray(fit.params)
    rng = np.random.default_rng(seed)
    return k_ref, k_ref * (1 + 0.01 * rng.standard_normal((n_problems, k_ref.size))), first_call


# ----------------------------------------------------------------------------- runners


def timed(fn, repeats):
    out, ts = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return out, np.array(ts)


def spread(ts, n):
    """fits/s at min / median / max time."""
    return {"fits_per_s_median": n / float(np.median(ts)), "fits_per_s_best": n / float(ts.min()),
            "fits_per_s_worst": n / float(ts.max()), "seconds": [float(t) for t in ts]}


def scipy_loop(K0, MA, PHI, PSI, analytic: bool):
    costs, nfev = [], []
    for i in range(K0.shape[0]):
        ma, phi, psi = MA[i], PHI[i], PSI[i]
        kw = {"jac": (lambda k, phi=phi, ma=ma: np_jacobian(k, phi, ma))} if analytic else {}
        s = scipy_least_squares(lambda k, phi=phi, ma=ma, psi=psi: psi_model(k, phi, ma) - psi, K0[i],
                                method="lm", xtol=TOL, ftol=TOL, gtol=TOL, **kw)
        costs.append(s.cost)
        nfev.append(s.nfev)
    return np.array(costs), np.array(nfev)


def optimistix_solver():
    solver = optx.LevenbergMarquardt(rtol=TOL, atol=1e-12)

    def one(k0, ma, phi, psi):
        sol = optx.least_squares(lambda k, a: residual(k, a), solver, k0, args=(ma, phi, psi),
                                 max_steps=200, throw=False)
        r = residual(sol.value, (ma, phi, psi))
        return 0.5 * jnp.dot(r, r), sol.stats["num_steps"], sol.result._value

    return jax.jit(jax.vmap(one)), jax.jit(one)


def rel_diff(a, b):
    return np.abs(a - b) / np.maximum(np.abs(b), 1e-300)


def run(n_problems: int, repeats: int, quiet: bool):
    log = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    path, ref, (MA, PHI, PSI) = make_problems(n_problems)
    k_ref, K0, (ls_first_call, ls_first_compile) = initial_guesses(ref, n_problems)
    n_pts = MA.shape[1]
    log(f"{n_problems} problems, {K0.shape[1]} parameters, {n_pts} points each, map {path}")
    data = (MA, PHI, PSI)
    one = (MA[0], PHI[0], PSI[0])

    # --- compile everything first (compile times reported separately)
    first = fit_batch(residual, K0, data, options=SolverOptions(covariance=False))
    compile_s = first.timings["compile_s"]
    compile_cov_s = fit_batch(residual, K0, data).timings["compile_s"]
    budget = int(np.max(first.n_steps))
    variant_opts = {
        "vmap_while": {"queue_width": 0},
        "while_unroll2": {"unroll": 2},
        f"fixed_budget_{budget}": {"loop": "fixed", "budget": budget},
        f"fixed_budget_{budget // 2}": {"loop": "fixed", "budget": budget // 2},
    }
    variant_compile = {k: fit_batch(residual, K0, data, options=SolverOptions(covariance=False, method_options=o)).timings["compile_s"]
                       for k, o in variant_opts.items()}
    ox_batch, ox_one = optimistix_solver()
    args = (jnp.asarray(K0), jnp.asarray(MA), jnp.asarray(PHI), jnp.asarray(PSI))
    t0 = time.perf_counter()
    ox_exe = ox_batch.lower(*args).compile()
    ox_compile = time.perf_counter() - t0
    one_args = tuple(a[0] for a in args)
    ox_one_exe = ox_one.lower(*one_args).compile()
    log(f"compiled: jturbo {compile_s:.2f} s, optimistix {ox_compile:.2f} s, variants {variant_compile}")

    # --- timings, round-robin so that every solver sees the same machine load
    runners = {
        "jturbo": lambda: fit_batch(residual, K0, data, options=SolverOptions(covariance=False)),
        "jturbo_with_covariance": lambda: fit_batch(residual, K0, data),
        "scipy_lm_analytic": lambda: scipy_loop(K0, MA, PHI, PSI, True),
        "scipy_lm_fd": lambda: scipy_loop(K0, MA, PHI, PSI, False),
        "optimistix": lambda: jax.block_until_ready(ox_exe(*args)),
        **{k: (lambda o=o: fit_batch(residual, K0, data, options=SolverOptions(covariance=False, method_options=o))) for k, o in variant_opts.items()},
    }
    # fast solvers repeat their batch inside one timed window of >= WINDOW_S, so that every solver's
    # time averages the machine load over a similar interval (a 20 ms batch alone is a lottery on a
    # shared CPU); the time per batch is window / inner
    inner = {}
    for name, fn in runners.items():
        t0 = time.perf_counter()
        fn()
        inner[name] = max(1, int(round(WINDOW_S / max(time.perf_counter() - t0, 1e-6))))
    times = {k: [] for k in runners}
    cpu = {k: [] for k in runners}
    outs = {}
    kernel_ts = []
    for rep in range(repeats):
        for name, fn in runners.items():
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(inner[name]):
                outs[name] = fn()
                if name == "jturbo":
                    kernel_ts.append(outs[name].timings["run_s"])
            cpu[name].append((time.process_time() - c0) / inner[name])
            times[name].append((time.perf_counter() - t0) / inner[name])
        log(f"repeat {rep + 1}/{repeats}: " + ", ".join(f"{k} {times[k][-1] * 1e3:.0f} ms" for k in runners))
    times = {k: np.array(v) for k, v in times.items()}
    cpu = {k: np.array(v) for k, v in cpu.items()}
    single_ts, single_kernel, ox_single_ts = [], [], []
    for _ in range(max(repeats, 20)):
        t0 = time.perf_counter()
        single = least_squares(residual, K0[0], one)
        single_ts.append(time.perf_counter() - t0)
        single_kernel.append(single.timings["run_s"])
        t0 = time.perf_counter()
        jax.block_until_ready(ox_one_exe(*one_args))
        ox_single_ts.append(time.perf_counter() - t0)

    res = outs["jturbo"]
    jt_cost = np.asarray(res.cost)
    sa_cost, sa_nfev = outs["scipy_lm_analytic"]
    sf_cost, sf_nfev = outs["scipy_lm_fd"]
    ox_cost, ox_steps, ox_code = (np.asarray(a) for a in outs["optimistix"])
    variants = {"queue_64 (default)": {"fits_per_s_median": n_problems / float(np.median(times["jturbo"])),
                                       "compile_s": compile_s, "n_converged": int(np.sum(res.converged))}}
    for k, o in variant_opts.items():
        v = outs[k]
        conv = np.asarray(v.converged)
        variants[k] = dict(o, compile_s=variant_compile[k], n_converged=int(conv.sum()),
                           identical_to_while_where_converged=bool(np.allclose(
                               np.asarray(v.params)[conv], np.asarray(res.params)[conv], rtol=1e-12, atol=0)),
                           **spread(times[k], n_problems))

    med = lambda t: float(np.median(t))  # noqa: E731
    fps = {k: n_problems / med(t) for k, t in times.items()}
    fps_best = lambda k: n_problems / float(np.min(times[k]))  # noqa: E731
    out = {
        "n_problems": n_problems,
        "n_params": int(K0.shape[1]),
        "n_points": int(n_pts),
        "model": "Psi = (k1 + k2 Phi)/(k3 - Phi), k_i quadratic in Ma (spec 02 (2.40))",
        "map": str(path.name),
        "jturbo_fits_per_s": fps["jturbo"],
        "jturbo_kernel_fits_per_s": n_problems / med(kernel_ts),
        "scipy_lm_analytic_fits_per_s": fps["scipy_lm_analytic"],
        "scipy_lm_fd_fits_per_s": fps["scipy_lm_fd"],
        "optimistix_fits_per_s": fps["optimistix"],
        "ratio_vs_analytic": fps["jturbo"] / fps["scipy_lm_analytic"],
        "ratio_vs_fd": fps["jturbo"] / fps["scipy_lm_fd"],
        "ratio_vs_optimistix": fps["jturbo"] / fps["optimistix"],
        "jturbo_with_covariance_fits_per_s": fps["jturbo_with_covariance"],
        "ratio_with_covariance_vs_analytic": fps["jturbo_with_covariance"] / fps["scipy_lm_analytic"],
        "ratio_with_covariance_vs_fd": fps["jturbo_with_covariance"] / fps["scipy_lm_fd"],
        "compile_with_covariance_s": compile_cov_s,
        "ratio_vs_analytic_best": fps_best("jturbo") / fps_best("scipy_lm_analytic"),
        "ratio_vs_fd_best": fps_best("jturbo") / fps_best("scipy_lm_fd"),
        "batches_per_timed_window": inner,
        # process CPU time (all threads): robust to other processes sharing the CPU
        "cpu_s_per_fit": {k: float(np.median(v)) / n_problems for k, v in cpu.items()},
        "ratio_vs_analytic_cpu": float(np.median(cpu["scipy_lm_analytic"]) / np.median(cpu["jturbo"])),
        "ratio_vs_fd_cpu": float(np.median(cpu["scipy_lm_fd"]) / np.median(cpu["jturbo"])),
        "ratio_with_covariance_vs_analytic_cpu": float(np.median(cpu["scipy_lm_analytic"]) / np.median(cpu["jturbo_with_covariance"])),
        "ratio_with_covariance_vs_fd_cpu": float(np.median(cpu["scipy_lm_fd"]) / np.median(cpu["jturbo_with_covariance"])),
        "ratio_vs_analytic_per_repeat": [float(a / j) for a, j in zip(times["scipy_lm_analytic"], times["jturbo"])],
        "ratio_vs_fd_per_repeat": [float(a / j) for a, j in zip(times["scipy_lm_fd"], times["jturbo"])],
        "compile_s": compile_s,
        "optimistix_compile_s": ox_compile,
        "single_fit_latency_s": med(single_ts),
        "least_squares_first_call_s": ls_first_call,
        "least_squares_first_call_compile_s": ls_first_compile,
        "least_squares_cached_call_s": med(single_ts),
        "single_fit_kernel_latency_s": med(single_kernel),
        "optimistix_single_fit_latency_s": med(ox_single_ts),
        "max_rel_cost_diff": float(np.max(rel_diff(jt_cost, sa_cost))),
        "max_rel_cost_diff_vs_fd": float(np.max(rel_diff(jt_cost, sf_cost))),
        "optimistix_max_rel_cost_diff": float(np.max(rel_diff(ox_cost, sa_cost))),
        "n_converged": int(np.sum(res.converged)),
        "optimistix_n_successful": int(np.sum(ox_code == 0)),
        "jturbo_steps_mean": float(np.mean(res.n_steps)),
        "jturbo_steps_max": int(np.max(res.n_steps)),
        "scipy_analytic_nfev_mean": float(np.mean(sa_nfev)),
        "scipy_fd_nfev_mean": float(np.mean(sf_nfev)),
        "optimistix_steps_mean": float(np.mean(ox_steps)),
        "single_converged": bool(single.converged),
        "spread": {k: spread(times[k], n_problems) for k in
                   ("jturbo", "jturbo_with_covariance", "scipy_lm_analytic", "scipy_lm_fd", "optimistix")},
        "loop_variants": variants,
        "targets": {},
        "machine": {"cpu_count": os.cpu_count(), "load_avg": list(os.getloadavg()), "python": platform.python_version(),
                    "jax": jax.__version__, "optimistix": optx.__version__, "platform": platform.platform()},
        "repeats": repeats,
    }
    out["targets"] = {
        "ratio_vs_analytic>=10": out["ratio_vs_analytic"] >= 10,
        "ratio_vs_fd>=30": out["ratio_vs_fd"] >= 30,
        "max_rel_cost_diff<=1e-6": out["max_rel_cost_diff"] <= 1e-6,
    }
    return out


def table(o) -> str:
    sp = o["spread"]
    rows = [
        ("jturbo fit_batch (LM, work queue)", sp["jturbo"], f"compile {o['compile_s']:.2f} s (covariance=False, like SciPy)"),
        ("jturbo fit_batch + covariance/rank", sp["jturbo_with_covariance"], f"compile {o['compile_with_covariance_s']:.2f} s (default)"),
        ("optimistix LM (vmapped)", sp["optimistix"], f"compile {o['optimistix_compile_s']:.2f} s"),
        ("scipy lm, analytic Jacobian (loop)", sp["scipy_lm_analytic"], ""),
        ("scipy lm, finite differences (loop)", sp["scipy_lm_fd"], ""),
    ]
    lines = [
        f"{o['n_problems']} fits of {o['n_params']} parameters on {o['n_points']} points ({o['map']}), "
        f"load avg {o['machine']['load_avg'][0]:.1f} on {o['machine']['cpu_count']} CPUs",
        f"{'solver':40s} {'fits/s median':>14s} {'[best, worst]':>22s}  note",
    ]
    for name, s, note in rows:
        lines.append(f"{name:40s} {s['fits_per_s_median']:14.1f} [{s['fits_per_s_best']:9.1f}, {s['fits_per_s_worst']:9.1f}]  {note}")
    lines += [
        f"ratio vs scipy analytic: {o['ratio_vs_analytic']:.1f}x (target >= 10x: {'met' if o['targets']['ratio_vs_analytic>=10'] else 'NOT met'})",
        f"ratio vs scipy FD:       {o['ratio_vs_fd']:.1f}x (target >= 30x: {'met' if o['targets']['ratio_vs_fd>=30'] else 'NOT met'})",
        f"ratio vs optimistix:     {o['ratio_vs_optimistix']:.1f}x",
        f"with covariance (default fit_batch): {o['ratio_with_covariance_vs_analytic']:.1f}x analytic, "
        f"{o['ratio_with_covariance_vs_fd']:.1f}x FD (CPU time: {o['ratio_with_covariance_vs_analytic_cpu']:.1f}x, "
        f"{o['ratio_with_covariance_vs_fd_cpu']:.1f}x)",
        f"max rel cost diff jturbo vs scipy: {o['max_rel_cost_diff']:.2e} (<= 1e-6: {o['targets']['max_rel_cost_diff<=1e-6']}); "
        f"optimistix vs scipy: {o['optimistix_max_rel_cost_diff']:.2e}",
        f"least_squares first call {o['least_squares_first_call_s']:.2f} s (compile {o['least_squares_first_call_compile_s']:.2f} s), "
        f"cached calls: single-fit latency {o['single_fit_latency_s'] * 1e3:.2f} ms "
        f"(kernel {o['single_fit_kernel_latency_s'] * 1e3:.2f} ms), optimistix {o['optimistix_single_fit_latency_s'] * 1e3:.2f} ms",
        f"steps: jturbo mean {o['jturbo_steps_mean']:.1f} max {o['jturbo_steps_max']}; optimistix mean {o['optimistix_steps_mean']:.1f}; "
        f"scipy nfev analytic {o['scipy_analytic_nfev_mean']:.1f}, fd {o['scipy_fd_nfev_mean']:.1f}",
        f"by process CPU time (load-independent): {o['ratio_vs_analytic_cpu']:.1f}x analytic, {o['ratio_vs_fd_cpu']:.1f}x FD "
        f"(jturbo {o['cpu_s_per_fit']['jturbo'] * 1e6:.0f} us CPU per fit, scipy analytic {o['cpu_s_per_fit']['scipy_lm_analytic'] * 1e6:.0f} us)",
        f"best vs best (least loaded window): {o['ratio_vs_analytic_best']:.1f}x analytic, {o['ratio_vs_fd_best']:.1f}x FD",
        f"ratio per repeat vs analytic: {', '.join(f'{r:.1f}' for r in o['ratio_vs_analytic_per_repeat'])}; "
        f"vs FD: {', '.join(f'{r:.1f}' for r in o['ratio_vs_fd_per_repeat'])}",
        "loop variants (fits/s median):",
    ]
    for k, v in o["loop_variants"].items():
        extra = "" if "identical_to_while_where_converged" not in v else f"   same result as default: {v['identical_to_while_where_converged']}"
        lines.append(f"  {k:28s} {v['fits_per_s_median']:10.1f}   compile {v['compile_s']:.2f} s   converged {v['n_converged']}{extra}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=256, help="number of problems (default 256)")
    ap.add_argument("--repeats", type=int, default=5, help="timing repeats (default 5)")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "batch_fit.json")
    a = ap.parse_args(argv)
    o = run(a.n, a.repeats, quiet=a.json)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(o, indent=2))
    if a.json:
        print(json.dumps(o))
    else:
        print(table(o))
        print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
