"""Actuator identification on hardware the model does not know (issue 27): accuracy and time.

    python benchmarks/actuator.py [--quick] [--plants A B] [--durations 18 30 40] [--starts N] [--json]

For each test plant of ``tests/actuator/actuator_test_plants.py`` (structurally different from spec 05)
three noisy experiments (PWM steps, slow up-down ramp, supply-voltage drop; 1 kHz; 0.02 mm and 150 Pa
noise) of ``--durations`` seconds (default 18, 30 and 40 s: 18 k-40 k samples, as in the issue; --quick:
6 s each) are identified with the flexible model (:func:`jturbo.actuator.identify_flexible.identify_flexible`,
windows of 2 s, Bosh3 at 2 ms, decimated residuals, multistart). Printed per plant:

- the free-run RMSE of each channel against the noise estimated from the data (target <= 3 x) and the
  ``adequate`` verdict;
- wall time of the whole identification (target <= 60 s), split into compile and run;
- the old path's cost for comparison: one Levenberg-Marquardt Jacobian of the spec-05 model through the
  whole experiments with the default adaptive Tsit5 (what ``jturbo actuator identify`` iterates on, 23 min
  for a fit in the issue) against one Jacobian of the new path (windows, Bosh3), both timed after
  compilation, and their ratio.

Times depend on the machine's load (a shared 2-core machine runs several jobs at once): compare numbers
from one run only. ``--json`` prints one object with the per-plant rows.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "actuator"))


def _time_jacobian(residual, tree, names, data, repeats=2):
    import jax
    import jax.numpy as jnp

    def f(theta):
        model = {k: theta[i] for i, k in enumerate(names)}
        return residual({"model": model, "p_tank0": tree["p_tank0"]}, data)

    J = jax.jit(jax.jacfwd(f))
    th = jnp.asarray([float(tree["model"][k]) for k in names])
    t0 = time.perf_counter()
    jax.block_until_ready(J(th))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(J(th))
        runs.append(time.perf_counter() - t0)
    return first - min(runs), min(runs)


def bench_plant(name, durations, *, starts, max_steps, old=True):
    import jax.numpy as jnp

    from actuator_test_plants import KINDS, NOISE, plant_experiment
    from jturbo.actuator import identify as I
    from jturbo.actuator.identify_flexible import FLEX_OPTIONS, identify_flexible
    from jturbo.actuator.segments import windowed_dataset
    from jturbo.actuator.wastegate import FLEX_PARAMS

    t0 = time.perf_counter()
    exps = [plant_experiment(name, k, duration_s=d, seed=100 + i) for i, (k, d) in enumerate(zip(KINDS, durations))]
    t_sim = time.perf_counter() - t0
    n_samples = sum(ts.n for ts in exps)
    print(f"plant {name}: {n_samples} samples ({', '.join(f'{d:g} s' for d in durations)}), simulated in "
          f"{t_sim:.1f} s", file=sys.stderr)
    t0 = time.perf_counter()
    fit = identify_flexible(exps, n_starts=starts, max_steps=max_steps,
                            progress=lambda m: print(f"  {m}", file=sys.stderr, flush=True))
    t_fit = time.perf_counter() - t0
    a = fit.adequacy
    row = {"plant": name, "samples": n_samples, "identify_s": t_fit, "timings": fit.timings,
           "converged": fit.converged, "termination": fit.termination, "adequate": a.adequate,
           "rmse": a.rmse, "noise_estimate": a.noise, "noise_true": NOISE, "rmse_over_noise": a.ratio}
    if old:
        # one Jacobian of each path, compiled first, at the flexible fit's data / a spec-05 start
        data_w, _, pt_w = windowed_dataset(exps)
        res_new = I.make_residual(dahl=False, options=FLEX_OPTIONS)
        tree_new = {"model": {k: jnp.asarray(fit.params[k]) for k in FLEX_PARAMS}, "p_tank0": jnp.asarray(pt_w)}
        c_new, j_new = _time_jacobian(res_new, tree_new, FLEX_PARAMS, data_w)
        data_o, _ = I.prepare_dataset(exps, output_step_s=0.005)
        p0 = I.initial_params(exps)
        names = I.param_names(False)
        res_old = I.make_residual(dahl=False)
        tree_old = {"model": {k: jnp.asarray(p0[k]) for k in names}, "p_tank0": I.initial_tank_pressure(data_o)}
        c_old, j_old = _time_jacobian(res_old, tree_old, names, data_o)
        row.update(jacobian_new_s=j_new, jacobian_old_s=j_old, jacobian_ratio_old_over_new=j_old / j_new,
                   compile_new_s=c_new, compile_old_s=c_old)
        print(f"  one Jacobian: old path {j_old:.2f} s, new path {j_new:.2f} s", file=sys.stderr)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="6 s experiments")
    ap.add_argument("--plants", nargs="+", default=["A", "B"], choices=["A", "B"])
    ap.add_argument("--durations", nargs=3, type=float, default=None, metavar="S")
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--max-steps", type=int, default=60)
    ap.add_argument("--no-old", action="store_true", help="skip the old-path Jacobian timing")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    import jturbo  # noqa: F401  (float64)

    durations = args.durations or ([6.0, 6.0, 6.0] if args.quick else [18.0, 30.0, 40.0])
    rows = [bench_plant(p, durations, starts=args.starts, max_steps=args.max_steps, old=not args.no_old)
            for p in args.plants]
    chans = ("position_mm", "p_actuator_Pa", "p_tank_Pa")
    print(f"{'plant':5} {'samples':>8} " + " ".join(f"{c + ' /noise':>20}" for c in chans)
          + f" {'adequate':>8} {'identify s':>10} {'CPU s':>7} {'target s':>8} {'Jac old/new':>11}")
    for r in rows:
        ratio = r.get("jacobian_ratio_old_over_new")
        print(f"{r['plant']:5} {r['samples']:8d} "
              + " ".join(f"{r['rmse'][c]:10.4g} /{r['rmse_over_noise'][c]:5.2f}x   " for c in chans)
              + f" {str(r['adequate']):>8} {r['identify_s']:10.1f} {r['timings']['cpu_s']:7.1f} {60:8d} "
              + (f"{ratio:11.2f}" if ratio is not None else f"{'-':>11}"))
    print("targets: RMSE <= 3 x noise per channel; identification <= 60 s")
    if args.json:
        print(json.dumps(rows, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
