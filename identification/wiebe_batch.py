"""Wiebe identification over many operating points and stepwise regression of the Wiebe parameters
(spec 04 §4.3, thesis §3.3).

Step 1 fits a Wiebe per operating point (all points in ONE vmapped batch); step 2 expresses each
fitted parameter as a multiple linear regression on the operating variables, the terms chosen by
stepwise selection over a library (variables, centred squares and products, inverses), and writes a
Table 3.2-style report.

Inputs, one of:

``--manifest FILE.csv``
    one row per trace: ``trace`` (path), ``engine`` (path), then one column per operating variable
    (e.g. ``rpm,EGR,theta_inj,p_boost``). Paths are relative to the manifest. Each trace is fitted
    through the single-zone model to its pressure (``--target pressure``, window IVC...EVO or
    ``--window``) or a Wiebe is fitted to its apparent burned fraction (``--target burned``).
``--synthetic N``
    N operating points drawn at random (``--seed``) from the thesis' ranges (1100-2000 rpm, EGR 0-25 %,
    spark advance 10-30 deg BTDC, boost 1.2-2.5 bar, plus a nuisance variable that nothing depends on),
    with Wiebe parameters from known regressions of the thesis' forms (3.2)-(3.3) (the exact powers are
    illegible in the source; the ones used are printed in the report)::

        n       = 1.0 + 2600/rpm - 1.6 EGR - 0.0459 theta_s
        dtheta  = 11.0 + 0.0154 rpm + 60 EGR + 18/p_b            [deg]
        theta_s = spark advance (an input), a = ln 1000 (fixed: a and dtheta are not separately identifiable)

    Burned-fraction curves (``--target burned``, noise ``--noise`` in burned fraction) or single-zone
    pressure traces (``--target pressure``, IVECO Cursor 8 geometry of thesis Table 3.1 with an assumed
    200 mm rod, noise ``--noise`` in kPa) are generated from them and fitted; the regression then
    recovers the known terms from the *fitted* parameters.

Writes into ``--out DIR``: ``fits.csv`` (operating variables, fitted parameters, fit errors),
``regression.md`` (Table 3.2-style table and per-parameter coefficient tables), ``regression.csv``.
Regressed parameters: the form exponent ``n``, the duration, and (manifest data) the start of
combustion ``theta_soc``.
Prints the Markdown report.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import jturbo  # noqa: F401  (float64)
from jturbo.combustion import heat_release as hr
from jturbo.combustion import stepwise as sw
from jturbo.combustion.fit import (Estimate, fit_burned_fraction_batch, fit_pressure_batch, synthetic_trace,
                                   wiebe_to_dict)
from jturbo.combustion.single_zone import SingleZoneParams
from jturbo.combustion.wiebe import A_DEFAULT, SingleWiebe, burned_fraction
from jturbo.errors import JturboError
from jturbo.io.traces import read_engine, read_trace
from jturbo.traces import EngineGeometry

#: the synthetic truth (thesis forms (3.2), (3.3)); variable names as in the generated data
TRUE_TERMS = {"n": {"1/rpm": 2600.0, "EGR": -1.6, "theta_s": -0.0459, "(intercept)": 1.0},
              "duration": {"rpm": 0.0154, "EGR": 60.0, "1/p_b": 18.0, "(intercept)": 11.0}}
VARIABLES = ("rpm", "EGR", "theta_s", "p_b", "T_cool")
#: IVECO Cursor 8 (thesis Table 3.1) with an assumed 200 mm connecting rod
CURSOR8 = EngineGeometry(0.115, 0.125, 0.200, 11.0)


def synthetic_points(n_points: int, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    d = pd.DataFrame({"rpm": rng.uniform(1100, 2000, n_points), "EGR": rng.uniform(0.0, 0.25, n_points),
                      "theta_s": rng.uniform(-30.0, -10.0, n_points), "p_b": rng.uniform(1.2, 2.5, n_points),
                      "T_cool": rng.uniform(80.0, 100.0, n_points)})
    for resp, terms in TRUE_TERMS.items():
        v = np.full(n_points, terms["(intercept)"])
        for t, k in terms.items():
            if t == "(intercept)":
                continue
            v = v + k * (1.0 / d[t[2:]] if t.startswith("1/") else d[t])
        d[f"{resp}_true"] = v
    return d


def synthetic_curves(points: pd.DataFrame, noise: float, seed: int):
    rng = np.random.default_rng(seed + 1)
    theta = np.arange(-40.0, 120.0 + 1e-9, 0.5)
    curves = []
    for _, r in points.iterrows():
        w = SingleWiebe(r.theta_s, r.duration_true, r.n_true, A_DEFAULT)
        curves.append((theta, np.asarray(burned_fraction(w, theta)) + rng.normal(0.0, noise, theta.size)))
    return curves


def synthetic_traces(points: pd.DataFrame, noise_kPa: float, seed: int):
    theta = np.arange(-150.0, 130.0 + 1e-9, 1.0)
    traces = []
    for k, r in points.reset_index(drop=True).iterrows():
        w = SingleWiebe(r.theta_s, r.duration_true, r.n_true, A_DEFAULT)
        p = SingleZoneParams(w, 2500.0 * r.p_b / 2.0, 11.0, r.p_b * 1.0e5, 0.0, 0.0, 1.0, 1.35)
        traces.append(synthetic_trace(p, CURSOR8, r.rpm, theta, noise_Pa=noise_kPa * 1e3, seed=seed + 100 + k,
                                      T_start_K=330.0, T_wall_K=450.0, name=f"synthetic {k}"))
    return traces


def fit_points(curves_or_traces, target: str, window) -> tuple[pd.DataFrame, dict]:
    t0 = time.perf_counter()
    if target == "burned":
        ws, res, metrics = fit_burned_fraction_batch([c[0] for c in curves_or_traces],
                                                     [c[1] for c in curves_or_traces], model="single")
        rows = [{**wiebe_to_dict(w), **m} for w, m in zip(ws, metrics)]
    else:
        res, params, metrics = fit_pressure_batch(curves_or_traces, model="single", window_deg=window,
                                                  estimate=Estimate(tdc=False, pegging=False))
        rows = [{**wiebe_to_dict(p.wiebe), "q_total_J": p.q_total_J, "compression_ratio_eff": p.compression_ratio,
                 "rmse_kPa": m["rmse_Pa"] / 1e3, "r2": m["r2"], "converged": m["converged"]}
                for p, m in zip(params, metrics)]
    info = {"fit_s": time.perf_counter() - t0, "compile_s": float(res.timings.get("compile_s", 0.0)),
            "run_s": float(res.timings.get("run_s", 0.0)), "n_fits": len(rows)}
    # the Wiebe start is reported as theta_soc so that it cannot clash with an operating variable theta_s
    return pd.DataFrame(rows).rename(columns={"theta_s": "theta_soc"}), info


def regress(table: pd.DataFrame, variables, responses, *, correction="bonferroni", p_enter=0.05, p_remove=0.10):
    X = sw.build_terms(table, sw.term_library(list(variables), centers=table[list(variables)].mean()))
    return [sw.stepwise(X, table[r], response=r, correction=correction, p_enter=p_enter, p_remove=p_remove)
            for r in responses]


def load_manifest(path: Path, target: str, window):
    man = pd.read_csv(path)
    for col in ("trace", "engine"):
        if col not in man.columns:
            raise JturboError(f"{path}: manifest needs a '{col}' column")
    variables = [c for c in man.columns if c not in ("trace", "engine")]
    if not variables:
        raise JturboError(f"{path}: manifest has no operating-variable columns")
    base = path.parent
    traces = [read_trace(base / r.trace, engine=read_engine(base / r.engine)) for r in man.itertuples()]
    if target == "burned":
        items = []
        for tr in traces:
            a = hr.analyze_trace(tr)
            m = (a.theta_deg >= window[0]) & (a.theta_deg <= window[1]) if window else slice(None)
            items.append((a.theta_deg[m], a.burned_fraction[m]))
        return items, man[variables], variables
    return traces, man[variables], variables


def report(regs, table: pd.DataFrame, info: dict, synthetic: bool) -> str:
    lines = ["# Wiebe identification and stepwise regression", "",
             f"{info['n_fits']} fits in one vmapped batch: {info['fit_s']:.2f} s "
             f"(compile {info['compile_s']:.2f} s, run {info['run_s']:.2f} s).", ""]
    if "rmse" in table:
        lines.append(f"Burned-fraction fit RMSE: median {table['rmse'].median():.4f}, max {table['rmse'].max():.4f}.")
    if "rmse_kPa" in table:
        lines.append(f"Pressure fit RMSE: median {table['rmse_kPa'].median():.2f} kPa, max {table['rmse_kPa'].max():.2f} kPa.")
    lines += ["", "## Regression table (thesis Table 3.2 layout)", "", sw.to_markdown(sw.regression_table(regs)), ""]
    for r in regs:
        lines += [sw.coefficient_report(r), ""]
    if synthetic:
        lines += ["## Synthetic truth", ""]
        for resp, terms in TRUE_TERMS.items():
            parts = [f"{terms['(intercept)']:g}"] + [f"{'-' if v < 0 else '+'} {abs(v):g} ({t})"
                                                    for t, v in terms.items() if t != "(intercept)"]
            lines.append(f"- {resp} = " + " ".join(parts))
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--manifest", type=Path, help="CSV with trace, engine and operating-variable columns")
    src.add_argument("--synthetic", type=int, metavar="N", help="generate N synthetic operating points")
    ap.add_argument("--target", choices=("burned", "pressure"), default="burned")
    ap.add_argument("--window", nargs=2, type=float, default=None, metavar=("DEG0", "DEG1"))
    ap.add_argument("--noise", type=float, default=None,
                    help="synthetic noise: burned fraction (default 0.005) or kPa (default 5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if args.synthetic is not None:
        points = synthetic_points(args.synthetic, args.seed)
        if args.target == "burned":
            items = synthetic_curves(points, 0.005 if args.noise is None else args.noise, args.seed)
            window = None
        else:
            items = synthetic_traces(points, 5.0 if args.noise is None else args.noise, args.seed)
            window = tuple(args.window) if args.window else (-150.0, 130.0)
        ops, variables = points, list(VARIABLES)  # the *_true columns go into fits.csv for comparison
    else:
        window = tuple(args.window) if args.window else None
        items, ops, variables = load_manifest(args.manifest, args.target, window)
        if args.target == "pressure" and window is None:
            window = (-120.0, 120.0)
    fits, info = fit_points(items, args.target, window)
    table = pd.concat([ops.reset_index(drop=True), fits], axis=1)
    responses = ["n", "duration"] + (["theta_soc"] if args.synthetic is None else [])
    n_terms_max = len(table) - 3
    if n_terms_max < 2:
        raise JturboError(f"{len(table)} operating points are too few for a regression")
    regs = regress(table, variables, responses)
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "fits.csv", index=False)
    sw.regression_table(regs).to_csv(args.out / "regression.csv")
    text = report(regs, table, info, args.synthetic is not None)
    (args.out / "regression.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
