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

Verdict. Each identification (the frictionless fit of step 2 and the Dahl fit of step 3) ends with one
line: how many parameters are recovered (criterion: ``|identified - reference| <= max(5 % of the
reference, 3 standard errors)``; parameters held fixed are not judged), which are not and by how much,
and ``identification PASSED`` or ``FAILED on this synthetic experiment``. A parameter that misses the
criterion is not automatically a failure of the fit: the linearised standard error understates the
uncertainty of a parameter the experiment hardly excites. The verdict therefore also compares the
noise-normalised residual sum of squares at the *reference* parameters (initial tank pressure 32 kPa,
as generated) with that of the fit: if ``RSS(reference) - RSS(fit)`` is below the 99 % quantile of
chi-square with as many degrees of freedom as free parameters, the data cannot tell the reference from
the estimate - the missed parameters are *not identifiable from this experiment*, the verdict says so
and PASSES; if the reference fits better than the estimate, the fit stopped in a local minimum
(FAILED); otherwise the estimate is biased (FAILED). Progress (each stage, each experiment written,
each fit with its cost and time) goes to stderr.

Exit code: 0 when every identification verdict passed and the fit converged; 1 otherwise (all results
are still written); 2 when ``OUT/summary.json`` exists without ``--force``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

#: recovery criterion: |identified - reference| <= max(REL_TOL |reference|, STD_TOL standard errors)
REL_TOL = 0.05
STD_TOL = 3.0
#: the reference is "as good as the estimate" when RSS(reference) - RSS(fit) is below this chi-square quantile
CHI2_LEVEL = 0.99


def _table(fit, ref):
    """Rows (name, identified, reference, std, relative error, ok); ok None: no reference, or held fixed."""
    rows = []
    free = set(getattr(fit, "free_names", fit.params))
    for k, v in fit.params.items():
        r = ref.get(k)
        sd = fit.param_std[k]
        if r is None:
            rows.append((k, v, None, sd, None, None))
            continue
        rel = abs(v - r) / abs(r)
        if k not in free:
            rows.append((k, v, r, sd, rel, None))
            continue
        tol = max(REL_TOL * abs(r), STD_TOL * sd)
        rows.append((k, v, r, sd, rel, abs(v - r) <= tol))
    return rows


def _correlations(fit) -> dict:
    """name -> (most correlated other parameter, correlation), from the fit's covariance (free parameters)."""
    cov = getattr(fit, "covariance", None)
    if cov is None:
        return {}
    names = list(fit.free_names)
    c = np.asarray(cov, float)[: len(names), : len(names)]
    sd = np.sqrt(np.clip(np.diag(c), 1e-300, None))
    corr = c / np.outer(sd, sd)
    out = {}
    for i, k in enumerate(names):
        row = np.abs(corr[i]).copy()
        row[i] = -1.0
        j = int(np.argmax(row))
        out[k] = (names[j], float(corr[i, j]))
    return out


def chi2_quantile(level: float, dof: int) -> float:
    from scipy.stats import chi2

    return float(chi2.ppf(level, dof))


def identification_verdict(rows, *, what: str, converged: bool = True, rss_fit: float | None = None,
                           rss_reference: float | None = None, n_free: int | None = None,
                           correlations: dict | None = None, level: float = CHI2_LEVEL) -> dict:
    """The overall verdict of one identification on synthetic data with a known reference (module docstring).

    ``rows`` from :func:`_table`; ``rss_fit``/``rss_reference``: noise-normalised residual sums of squares
    at the estimate and at the reference parameters; ``n_free``: free parameters (the chi-square degrees
    of freedom). Returns ``{"passed", "line", "recovered", "judged", "not_recovered", "identifiability",
    ...}``; ``line`` is the one-line verdict to print.
    """
    judged = [r for r in rows if r[5] is not None]
    missed = [r for r in judged if not r[5]]
    corr = correlations or {}
    crit = (f"criterion |identified - reference| <= max({100 * REL_TOL:g} % of the reference, "
            f"{STD_TOL:g} standard errors)")
    parts = [f"{what}: recovered {len(judged) - len(missed)}/{len(judged)} parameters ({crit})"]
    out = {"recovered": len(judged) - len(missed), "judged": len(judged),
           "not_recovered": {r[0]: r[4] for r in missed}, "criterion": crit, "identifiability": None}
    if missed:
        items = []
        for k, v, ref, sd, rel, _ in missed:
            c = f"; correlation {corr[k][1]:+.3f} with {corr[k][0]}" if k in corr else ""
            items.append(f"{k} {100 * rel:.3g} % off ({v:.4g} vs {ref:.4g}, std {sd:.2g}{c})")
        parts.append("NOT recovered: " + ", ".join(items))
    passed = bool(converged) and not missed
    reason = "" if converged else "the fit did not converge"
    if missed and rss_fit is not None and rss_reference is not None and n_free:
        d = float(rss_reference - rss_fit)
        q = chi2_quantile(level, int(n_free))
        out.update(delta_rss_reference=d, chi2_threshold=q, chi2_level=level, n_free=int(n_free))
        if d < -1e-6 * max(abs(rss_fit), 1.0):
            out["identifiability"] = "local_minimum"
            reason = (f"the fit stopped in a local minimum: the reference parameters fit the data better "
                      f"(noise-normalised RSS {rss_reference:.6g} at the reference, {rss_fit:.6g} at the estimate)")
        elif d <= q:
            out["identifiability"] = "not_identifiable"
            passed = bool(converged)
            names = ", ".join(r[0] for r in missed)
            parts.append(f"the reference parameters explain the data as well as the estimate (RSS increase {d:.3g} "
                         f"< chi-square {100 * level:g} % quantile {q:.3g} for {n_free} free parameters): {names} "
                         "not identifiable from this experiment (an identifiability limit of the experiment, not a "
                         "failure of the fit)")
        else:
            out["identifiability"] = "biased"
            reason = (f"the estimate is biased: the data exclude the reference (RSS increase {d:.3g} > chi-square "
                      f"{100 * level:g} % quantile {q:.3g} for {n_free} free parameters)")
    elif missed:
        reason = "parameters not recovered"
    if passed:
        tail = "identification PASSED on this synthetic experiment"
        if out["identifiability"] == "not_identifiable":
            tail += f" ({len(missed)} parameter(s) not identifiable from it)"
    else:
        tail = f"identification FAILED on this synthetic experiment: {reason}"
    parts.append("verdict: " + tail)
    out.update(passed=passed, what=what, reason=reason, line="; ".join(parts),
               short=f"{what} {'PASSED' if passed else 'FAILED'}" + ("" if passed else f" ({reason})"))
    return out


def _reference_rss(I, fit, reference: dict, p_tank0_kPa: float = 32.0) -> float:
    """Noise-normalised RSS of the model at the reference parameters on the fit's data (the synthetic
    experiments start at ``p_tank0_kPa``), with the same compiled residual as the fit's covariance."""
    params = {k: float(reference[k]) for k in fit.params}
    r, _, _ = I.covariance_at(params, np.full(len(fit.p_tank0_kPa), p_tank0_kPa), fit.data, fit.free_names)
    return float(np.asarray(r) @ np.asarray(r))


class Progress:
    """Progress lines on stderr with the time since the start: ``progress("stage 2/6: ...")``."""

    def __init__(self, stream=None):
        self.t0 = time.perf_counter()
        self.stream = stream

    def __call__(self, message: str) -> None:
        print(f"wastegate_identify [{time.perf_counter() - self.t0:6.1f} s] {message}",
              file=self.stream or sys.stderr, flush=True)


def _print_table(rows, title):
    print(f"\n{title}")
    print(f"{'parameter':15s} {'identified':>12s} {'reference':>10s} {'std':>10s} {'rel.err':>8s}  ok")
    for k, v, r, sd, rel, ok in rows:
        rs = f"{r:10.4g}" if r is not None else f"{'-':>10s}"
        rel_s = f"{100 * rel:7.2f}%" if rel is not None else f"{'-':>8s}"
        mark = ("fixed" if r is not None else "") if ok is None else ("yes" if ok else "NO")
        print(f"{k:15s} {v:12.5g} {rs} {sd:10.3g} {rel_s}  {mark}")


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
    say = Progress()
    n_stages = 6 if args.solver_study else 5
    say(f"stage 1/{n_stages}: importing jturbo (JAX) and generating the SYNTHETIC reference experiments")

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
    for k, ts in enumerate(exps + exps_dahl):
        tag = "dahl_" if ts.meta["dahl_friction"] == "yes" else ""
        name = f"synthetic_{tag}{ts.meta['experiment']}.csv"
        write_timeseries(ts, out / "data" / name, overwrite=args.force)
        say(f"  experiment {k + 1}/{len(exps) + len(exps_dahl)} written: data/{name} ({duration:g} s)")
    timings["generate_s"] = time.perf_counter() - t0

    def sub(message):
        say(f"    {message}")

    def timed_fit(label, fn):
        say(f"  {label} ...")
        t = time.perf_counter()
        f = fn()
        say(f"  {label}: done in {time.perf_counter() - t:.1f} s, cost {f.cost:.6g}, converged={f.converged}")
        return f

    # 2. identification
    say(f"stage 2/{n_stages}: joint identification of {len(I.param_names(False))} parameters from {len(exps)} "
        "experiments (the first fit compiles the ODE solver and its Jacobian)")
    t0 = time.perf_counter()
    fit = timed_fit("frictionless fit", lambda: I.identify(exps, output_step_s=step, progress=sub))
    timings["identify_s"] = time.perf_counter() - t0
    rows = _table(fit, R.REFERENCE_PARAMS)
    _print_table(rows, f"identification from {len(exps)} SYNTHETIC experiments ({duration:g} s each): "
                       f"converged={fit.converged} ({fit.termination}), rmse " +
                 ", ".join(f"{k} {v:.4g}" for k, v in fit.rmse.items()))
    v0 = identification_verdict(rows, what="identification", converged=fit.converged, rss_fit=fit.rss,
                                rss_reference=_reference_rss(I, fit, R.REFERENCE_PARAMS)
                                if any(r[5] is False for r in rows) else None,
                                n_free=fit.n_params, correlations=_correlations(fit))
    print(v0["line"])
    if fit.adequacy is not None:  # residuals against the noise estimated from the data (issue 27)
        a = fit.adequacy
        print(f"model adequacy: {'adequate' if a.adequate else 'INADEQUATE'}; RMSE / estimated noise "
              + ", ".join(f"{k} {v:.2f}" for k, v in a.ratio.items()))
    summary["identification"] = {**fit.to_dict(), "all_within_tolerance": bool(all(r[5] for r in rows)),
                                 "relative_errors": {r[0]: r[4] for r in rows}, "verdict": v0}

    # 3. hysteresis
    say(f"stage 3/{n_stages}: hysteresis test on the reference data and on data WITH Dahl friction, then the "
        "Dahl fit")
    t0 = time.perf_counter()
    h0 = I.hysteresis_test(fit, progress=sub)
    say(f"  score test on the reference data: needed={h0.needed}")
    # the frictionless fit of friction data only has to be good enough for the score test (it cannot
    # fit them anyway); the full Dahl fit that follows starts from it
    fit_d0 = timed_fit("frictionless fit of the Dahl data (40 steps, a start for the test)",
                       lambda: I.identify(exps_dahl, params0=fit.params, output_step_s=step, max_steps=40,
                                                  progress=sub))
    say("  score test on the Dahl data and, if needed, the full Dahl fit (the slowest step) ...")
    h1 = I.hysteresis_test(fit_d0, refit=True, progress=sub)
    if h1.fit_with is not None:
        say(f"  Dahl fit: cost {h1.fit_with.cost:.6g}, converged={h1.fit_with.converged}")
    timings["hysteresis_s"] = time.perf_counter() - t0
    print(f"\nhysteresis test, reference data: needed={h0.needed} (F={h0.F:.3g}, p={h0.p_value:.3g}, "
          f"F_c one-step {h0.fc_one_step_N:.3g} +- {h0.fc_std_N:.2g} N)")
    print(f"hysteresis test, Dahl data:      needed={h1.needed} (F={h1.F:.3g}, p={h1.p_value:.3g}, "
          f"dAIC={h1.delta_aic:.1f}); full Dahl fit: " +
          (", ".join(f"{k}={h1.fit_with.params[k]:.4g}+-{h1.fit_with.param_std[k]:.2g}" for k in I.DAHL_PARAMS)
           if h1.fit_with is not None else "-"))
    summary["hysteresis_reference_data"] = h0.to_dict()
    summary["hysteresis_dahl_data"] = h1.to_dict()
    verdicts = [v0]
    if h1.fit_with is not None:
        fd = h1.fit_with
        rows_d = _table(fd, R.REFERENCE_DAHL_PARAMS)
        _print_table(rows_d, "Dahl model fitted to the Dahl data")
        vd = identification_verdict(rows_d, what="Dahl identification", converged=fd.converged, rss_fit=fd.rss,
                                    rss_reference=_reference_rss(I, fd, R.REFERENCE_DAHL_PARAMS)
                                    if any(r[5] is False for r in rows_d) else None,
                                    n_free=fd.n_params, correlations=_correlations(fd))
        print(vd["line"])
        verdicts.append(vd)
        summary["dahl_fit"] = {**fd.to_dict(), "verdict": vd}
    elif not h1.needed:
        why = "the hysteresis test missed the friction in the Dahl data"
        verdicts.append({"passed": False, "what": "Dahl identification", "reason": why,
                         "short": f"Dahl identification FAILED ({why})",
                         "line": f"Dahl identification: {why}; verdict: identification FAILED on this synthetic "
                                 "experiment"})
        print(verdicts[-1]["line"])
    say("  figures of the identification")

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
    say(f"stage 4/{n_stages}: voltage compensator with the identified model as the inverse model")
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
    say(f"stage 5/{n_stages}: gain-scheduled PID design and the 80 Hz closed loop")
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
        say(f"stage 6/{n_stages}: solver study")
        print("\nsolver study (reference parameters, default tolerances 1e-6, against rtol 1e-9):")
        summary["solver_study"] = solver_study(exps, R.REFERENCE_PARAMS, consts)
    summary["timings_s"] = timings
    passed = all(v["passed"] for v in verdicts)
    summary["verdict"] = {"passed": passed, "lines": [v["line"] for v in verdicts]}
    atomic_write_text(summary_path, json.dumps(summary, indent=2, default=float) + "\n", overwrite=args.force)
    print(f"\nwrote {summary_path} and figures in {out}")
    print(f"overall verdict: {'PASSED' if passed else 'FAILED'} - " + "; ".join(v["short"] for v in verdicts))
    return 0 if passed and fit.converged else 1


if __name__ == "__main__":
    sys.exit(main())
