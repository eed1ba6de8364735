"""Wastegate actuator: SYNTHETIC reference experiments -> identification -> compensator -> boost PID.

    python identification/wastegate_identify.py --out OUT [--quick] [--solver-study] [--force]

1. generates the reference experiments (PWM steps, ramp + step, slow up-down ramp, 13.9 -> 11.1 V
   supply drop; 1 kHz, sensor noise and quantisation) and writes them as time-series CSV files, all
   labelled synthetic (``OUT/data/``);
2. identifies all actuator parameters jointly, with standard errors, and compares them with the
   reference values (acceptance: within 5 % or 3 standard errors);
3. tests whether Dahl hysteresis is needed - on these data (it is not) and on a counterpart generated
   with Dahl friction (it is; the Dahl model is then fitted);
4. checks the voltage compensator (4.12) with the identified model as the inverse model;
5. designs the gain-scheduled lambda-tuned PID on the identified actuator and the nominal boost model
   and runs the 80 Hz closed loop against a plant whose boost model differs (gain +6 %, lag +15 %):
   reference steps and the voltage disturbance, with and without compensator;
6. writes figures in the style of thesis Figures 4.9, 4.11-4.13, 4.15 (the control structure, with jturbo's
   reference-model block dashed), 4.16-4.17 and ``OUT/summary.json``. Thesis Fig. 4.14 (LP-wastegate open
   vs closed in a two-stage engine) needs the mean-value engine model and is not drawn here.

``--solver-study`` adds the measured comparison of explicit (Tsit5, Dopri5, Bosh3) and implicit
(Kvaerno5) solvers on the experiments. Everything here is synthetic: there is no public measured
actuator data.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def _table(fit, ref):
    rows = []
    for k, v in fit.params.items():
        r = ref.get(k)
        sd = fit.param_std[k]
        if r is None:
            rows.append((k, v, None, sd, None, None))
            continue
        tol = max(0.05 * abs(r), 3 * sd)
        rows.append((k, v, r, sd, abs(v - r) / abs(r), abs(v - r) <= tol))
    return rows


def _print_table(rows, title):
    print(f"\n{title}")
    print(f"{'parameter':15s} {'identified':>12s} {'reference':>10s} {'std':>10s} {'rel.err':>8s}  ok")
    for k, v, r, sd, rel, ok in rows:
        rs = f"{r:10.4g}" if r is not None else f"{'-':>10s}"
        rel_s = f"{100 * rel:7.2f}%" if rel is not None else f"{'-':>8s}"
        print(f"{k:15s} {v:12.5g} {rs} {sd:10.3g} {rel_s}  {'' if ok is None else ('yes' if ok else 'NO')}")


def solver_study(experiments, params, consts):
    import jax
    import jax.numpy as jnp

    from jturbo.actuator.reference import TRUTH_OPTIONS
    from jturbo.actuator.wastegate import SolverOptions, simulate, static_state

    out = []
    p = {k: jnp.asarray(v) for k, v in params.items()}
    for ts in experiments:
        t, pwm, volt, pamb = (np.asarray(ts[k]) for k in ("time_s", "pwm_pct", "supply_voltage_V", "p_ambient_Pa"))
        y0 = static_state(p, consts, pwm[0], volt[0], pamb[0], 32.0)
        truth, _ = simulate(p, consts, t, pwm, volt, pamb, y0, t, options=TRUTH_OPTIONS)
        for solver in ("tsit5", "dopri5", "bosh3", "kvaerno5"):
            opt = SolverOptions(solver=solver, max_steps=20_000)
            f = jax.jit(lambda p, o=opt: simulate(p, consts, t, pwm, volt, pamb, y0, t, options=o))
            ys, n = f(p)
            ys.block_until_ready()
            t0 = time.perf_counter()
            ys, n = f(p)
            ys.block_until_ready()
            dt = time.perf_counter() - t0
            ok = bool(np.all(np.isfinite(np.asarray(ys))))
            err = np.max(np.abs(np.asarray(ys - truth)[:, :3]), axis=0) if ok else [np.nan] * 3
            row = {"experiment": ts.meta["experiment"], "solver": solver, "steps": int(n), "run_s": dt,
                   "ok": ok, "max_err_p_tank_Pa": float(err[0]) * 1e3, "max_err_p_act_Pa": float(err[1]) * 1e3,
                   "max_err_x_mm": float(err[2])}
            out.append(row)
            print(f"  {row['experiment']:12s} {solver:9s} steps {row['steps']:6d}  {1e3 * dt:8.1f} ms  ok={ok}  "
                  f"max err p_act {row['max_err_p_act_Pa']:.3g} Pa, x {row['max_err_x_mm']:.3g} mm")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="output folder")
    ap.add_argument("--quick", action="store_true", help="4 s experiments, 10 ms residual step")
    ap.add_argument("--solver-study", action="store_true", help="compare explicit and implicit solvers")
    ap.add_argument("--force", action="store_true", help="replace existing outputs")
    args = ap.parse_args(argv)

    import jax.numpy as jnp

    from jturbo.actuator import boost_plant as B
    from jturbo.actuator import closed_loop as CL
    from jturbo.actuator import identify as I
    from jturbo.actuator import plot as AP
    from jturbo.actuator import reference as R
    from jturbo.io.atomic import atomic_write_text
    from jturbo.io.timeseries import write_timeseries
    from jturbo.plot import save_figure

    out = args.out
    (out / "data").mkdir(parents=True, exist_ok=True)
    summary_path = out / "summary.json"
    if summary_path.exists() and not args.force:
        print(f"{summary_path} exists (use --force)", file=sys.stderr)
        return 2
    duration = 4.0 if args.quick else 8.0
    step = 0.01 if args.quick else 0.005
    consts = R.REFERENCE_CONSTANTS
    timings = {}
    summary = {"synthetic": True, "note": "all data are SYNTHETIC (jturbo.actuator.reference)",
               "duration_s": duration, "output_step_s": step}

    def fig(f, name):
        save_figure(f, out / name, overwrite=args.force)

    # 1. experiments
    t0 = time.perf_counter()
    exps = R.reference_experiments(duration_s=duration, seed=0)
    exps_dahl = R.reference_experiments(duration_s=duration, seed=100, dahl=True)
    for ts in exps + exps_dahl:
        tag = "dahl_" if ts.meta["dahl_friction"] == "yes" else ""
        write_timeseries(ts, out / "data" / f"synthetic_{tag}{ts.meta['experiment']}.csv", overwrite=args.force)
    timings["generate_s"] = time.perf_counter() - t0

    # 2. identification
    t0 = time.perf_counter()
    fit = I.identify(exps, output_step_s=step)
    timings["identify_s"] = time.perf_counter() - t0
    rows = _table(fit, R.REFERENCE_PARAMS)
    _print_table(rows, f"identification from {len(exps)} SYNTHETIC experiments ({duration:g} s each): "
                       f"converged={fit.converged} ({fit.termination}), rmse " +
                 ", ".join(f"{k} {v:.4g}" for k, v in fit.rmse.items()))
    summary["identification"] = {**fit.to_dict(), "all_within_tolerance": bool(all(r[5] for r in rows)),
                                 "relative_errors": {r[0]: r[4] for r in rows}}

    # 3. hysteresis
    t0 = time.perf_counter()
    h0 = I.hysteresis_test(fit)
    # the frictionless fit of friction data only has to be good enough for the score test (it cannot
    # fit them anyway); the full Dahl fit that follows starts from it
    fit_d0 = I.identify(exps_dahl, params0=fit.params, output_step_s=step, max_steps=40)
    h1 = I.hysteresis_test(fit_d0, refit=True)
    timings["hysteresis_s"] = time.perf_counter() - t0
    print(f"\nhysteresis test, reference data: needed={h0.needed} (F={h0.F:.3g}, p={h0.p_value:.3g}, "
          f"F_c one-step {h0.fc_one_step_N:.3g} +- {h0.fc_std_N:.2g} N)")
    print(f"hysteresis test, Dahl data:      needed={h1.needed} (F={h1.F:.3g}, p={h1.p_value:.3g}, "
          f"dAIC={h1.delta_aic:.1f}); full Dahl fit: " +
          (", ".join(f"{k}={h1.fit_with.params[k]:.4g}+-{h1.fit_with.param_std[k]:.2g}" for k in I.DAHL_PARAMS)
           if h1.fit_with is not None else "-"))
    summary["hysteresis_reference_data"] = h0.to_dict()
    summary["hysteresis_dahl_data"] = h1.to_dict()
    if h1.fit_with is not None:
        _print_table(_table(h1.fit_with, R.REFERENCE_DAHL_PARAMS), "Dahl model fitted to the Dahl data")
        summary["dahl_fit"] = h1.fit_with.to_dict()

    # figures of the identification
    for ts, pt0 in zip(exps, fit.p_tank0_kPa):
        sim = I.predict_series(fit.params, ts, p_tank0_kPa=pt0, dahl=False)
        fig(AP.plot_validation(ts, sim), f"fig_4_12_validation_{ts.meta['experiment']}.png")
    fig(AP.plot_static_maps(fit.params, consts, reference=R.REFERENCE_PARAMS), "fig_4_11_static_maps.png")
    k_up = [i for i, ts in enumerate(exps) if ts.meta["experiment"] == "updown_ramp"][0]
    fig(AP.plot_hysteresis(exps[k_up], I.predict_series(fit.params, exps[k_up], p_tank0_kPa=fit.p_tank0_kPa[k_up],
                                                        dahl=False)), "fig_4_09_hysteresis_reference.png")
    if h1.fit_with is not None:
        fd = h1.fit_with
        fig(AP.plot_hysteresis(exps_dahl[k_up],
                               I.predict_series(fit_d0.params, exps_dahl[k_up], p_tank0_kPa=fit_d0.p_tank0_kPa[k_up],
                                                dahl=False),
                               sim_dahl=I.predict_series(fd.params, exps_dahl[k_up], p_tank0_kPa=fd.p_tank0_kPa[k_up],
                                                         dahl=True),
                               title="Hysteresis check on data WITH Dahl friction"), "fig_4_09_hysteresis_dahl.png")

    # 4. compensator (identified model inverts, reference actuator is the plant)
    t0 = time.perf_counter()
    model = {k: jnp.asarray(v) for k, v in fit.params.items()}
    plant = {k: jnp.asarray(v) for k, v in R.REFERENCE_PARAMS.items()}
    comp = CL.compensator_experiment(model, plant, consts, R.DEMO_POSITION_MM)
    timings["compensator_s"] = time.perf_counter() - t0
    keys = [k for k in comp if k.startswith(("shift_", "p_act_shift_", "x_before"))] + ["pwm12"]
    summary["compensator"] = {k: float(comp[k]) for k in keys}
    print(f"\ncompensator at {R.DEMO_POSITION_MM} mm: uncompensated shift {comp['shift_uncompensated_pct_stroke']:.2f} % "
          f"of stroke ({comp['p_act_shift_uncompensated_Pa']:.0f} Pa), compensated "
          f"{comp['shift_compensated_pct_stroke']:.3f} % ({comp['p_act_shift_compensated_Pa']:.0f} Pa)")
    fig(AP.plot_compensator(comp), "fig_4_13_compensator.png")

    # 5. controller
    t0 = time.perf_counter()
    design = CL.design_gain_schedule(model, consts, B.REFERENCE_BOOST)
    timings["design_s"] = time.perf_counter() - t0
    summary["gain_schedule"] = {
        "p_grid_kPa": np.asarray(design.schedule.p_grid).tolist(), "n_grid_rpm": np.asarray(design.schedule.n_grid).tolist(),
        "p_op_kPa": design.p_op.tolist(), "pwm_op_pct": design.pwm_op.tolist(),
        "fopdt_K_kPa_per_pct": design.fopdt[..., 0].tolist(), "fopdt_T_s": design.fopdt[..., 1].tolist(),
        "fopdt_L_s": design.fopdt[..., 2].tolist(), "K": np.asarray(design.schedule.K).tolist(),
        "Ti_s": np.asarray(design.schedule.Ti).tolist(), "Td_s": np.asarray(design.schedule.Td).tolist()}
    fig(AP.plot_fopdt_fits(design), "fig_fopdt_grid.png")
    fig(AP.plot_control_structure(), "fig_4_15_control_structure.png")
    plant_boost = B.REFERENCE_BOOST._replace(dp_ref_kPa=B.REFERENCE_BOOST.dp_ref_kPa * 1.06,
                                             tau_ref_s=B.REFERENCE_BOOST.tau_ref_s * 1.15)
    t0 = time.perf_counter()
    ref, idx = CL.step_reference([150.0, 200.0, 240.0, 180.0, 150.0, 220.0], 4.0)
    res = CL.simulate_boost_loop(plant, consts, plant_boost, design.schedule, ref, 1800.0)
    metrics = CL.step_metrics(res, idx)
    K = ref.size
    tv, v = CL.voltage_series(K / 80.0, t_drop=6.0, t_back=14.0)
    ref2 = np.full(K, 200.0)
    rc = CL.simulate_boost_loop(plant, consts, plant_boost, design.schedule, ref2, 1800.0, volt_t=tv, volt=v)
    ru = CL.simulate_boost_loop(plant, consts, plant_boost, design.schedule, ref2, 1800.0, volt_t=tv, volt=v,
                                compensate=False)
    timings["closed_loop_s"] = time.perf_counter() - t0
    w = rc.t >= 3.0
    summary["closed_loop"] = {
        "plant_boost": plant_boost._asdict(), "n_rpm": 1800.0,
        "steps": [m._asdict() for m in metrics],
        "voltage_mean_abs_error_kPa_compensated": float(np.mean(np.abs(rc.p_boost[w] - 200.0))),
        "voltage_mean_abs_error_kPa_uncompensated": float(np.mean(np.abs(ru.p_boost[w] - 200.0))),
        "voltage_max_abs_error_kPa_compensated": float(np.max(np.abs(rc.p_boost[w] - 200.0))),
    }
    print("\nboost steps at 1800 rpm (plant boost gain +6 %, lag +15 % vs the design model):")
    for m in metrics:
        print(f"  {m.r0:5.0f} -> {m.r1:5.0f} kPa: overshoot {m.overshoot_kPa:5.2f}, undershoot {m.undershoot_kPa:5.2f}, "
              f"settled error {m.settle_error_kPa:5.2f} kPa")
    cl = summary["closed_loop"]
    print(f"voltage disturbance: mean |error| {cl['voltage_mean_abs_error_kPa_compensated']:.3f} kPa with, "
          f"{cl['voltage_mean_abs_error_kPa_uncompensated']:.3f} kPa without compensator")
    fig(AP.plot_boost_steps(res), "fig_4_16_boost_steps.png")
    fig(AP.plot_boost_voltage(rc, ru), "fig_4_17_voltage_disturbance.png")

    if args.solver_study:
        print("\nsolver study (reference parameters, default tolerances 1e-6, against rtol 1e-9):")
        summary["solver_study"] = solver_study(exps, R.REFERENCE_PARAMS, consts)
    summary["timings_s"] = timings
    atomic_write_text(summary_path, json.dumps(summary, indent=2, default=float) + "\n", overwrite=args.force)
    print(f"\nwrote {summary_path} and figures in {out}")
    return 0 if fit.converged else 1


if __name__ == "__main__":
    sys.exit(main())
