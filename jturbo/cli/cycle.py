"""``jturbo cycle ENGINE.csv [--op FILE] [--speed RPM] [--soi DEG] [--fuel MG] [--egr X] [--p-ivc BAR]
[--t-ivc K] [--calibrate TRACE.csv] --out DIR [--force] [--json]``: one operating point of the predictive
multi-zone diesel cycle (:mod:`jturbo.engine`, spec 06), optionally calibrated to a measured trace.

Inputs: :func:`jturbo.engine.io.read_case` (the engine file, optionally an operating-point file of the same
``quantity,unit,value`` format; the options override them; missing injector and other quantities take the
documented defaults listed in ``defaults_used``). With ``--calibrate`` the constants of
:mod:`jturbo.engine.calibrate` (SOI, C_a, C4, C2, heat-transfer scale, p_IVC, pegging offset) are fitted
to the trace first (an SOI or intake pressure in the files or options is then only the start value).

``--json`` prints one object with the keys :data:`JSON_KEYS` (and ``calibration`` with ``--calibrate``:
``converged``, ``termination``, ``params``, ``std``, ``pressure_rmse_kPa``, ``pressure_rmse_pct_pmax``,
``p_max_error_pct``, ``ca50_error_deg``, ``imep_error_pct``). ``imep_gross_bar`` is the closed-cycle
(IVC -> EVO) indicated work over V_d; ``imep_net_bar`` adds the ideal gas-exchange loop
(:mod:`jturbo.engine.pumping`). NO in ppm of the charge and in g/kWh (NO2-equivalent), soot in g/kWh,
both per closed-cycle indicated work.

``--out DIR`` (new or empty; with ``--force`` a folder jturbo wrote) receives ``summary.json``,
``cycle.csv`` (crank angle, pressure, volume, mean temperature, heat-release rate, burned fuel fraction,
NO, soot; with a trace also the pegged measured pressure), ``pressure.png`` (p-theta and p-V),
``heat_release.png`` and ``zones.png``, through :mod:`jturbo.io.output_folder` (checked before the work,
no folder on failure). Exit code 0; 1 if the calibration did not converge (results are still written);
2 for bad input (one line, no traceback, no output folder).

Compiled programs are kept in JAX's persistent cache (``$JTURBO_JAX_CACHE``, default ``~/.cache/jturbo/jax``,
``off`` disables it; :func:`jturbo.cli.compare.enable_compilation_cache`): the first run compiles the cycle
(about half a minute on an idle 2-core machine) and, with ``--calibrate``, its Jacobian inside the fit
(several minutes); later runs load them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jturbo.cli._common import add_result_folder_arguments, progress
from jturbo.errors import JturboError

EXIT_NOT_CONVERGED = 1
JSON_KEYS = ("imep_gross_bar", "imep_net_bar", "p_max_bar", "p_max_deg", "ca10_deg", "ca50_deg", "ca90_deg", "no_ppm",
             "no_g_kWh", "soot_g_kWh", "T_evo_K", "p_evo_bar", "energy_residual_pct", "defaults_used")
CALIBRATION_KEYS = ("converged", "termination", "params", "std", "pressure_rmse_kPa", "pressure_rmse_pct_pmax",
                    "p_max_error_pct", "ca50_error_deg", "imep_error_pct")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "cycle", help="predict one operating point with the multi-zone diesel cycle (optionally calibrated)",
        description="Run the closed multi-zone diesel cycle (IVC -> EVO) for one operating point: pressure, "
                    "heat release, zone temperatures, NO, soot, IMEP. With --calibrate TRACE the tuning "
                    "constants are fitted to a measured pressure trace first. Exit code 0, 1 if the "
                    "calibration did not converge, 2 for bad input.")
    p.add_argument("engine", nargs="?", metavar="ENGINE.csv", help="engine file (quantity,unit,value rows)")
    p.add_argument("--op", metavar="FILE", help="operating-point file (same format, with the geometry rows)")
    p.add_argument("--speed", type=float, metavar="RPM", help="engine speed [rpm]")
    p.add_argument("--soi", type=float, metavar="DEG", help="commanded start of injection [deg ATDC]")
    p.add_argument("--fuel", type=float, metavar="MG", help="injected fuel per cylinder and cycle [mg]")
    p.add_argument("--egr", type=float, metavar="X", help="EGR mass fraction of the charge (0 <= X < 1)")
    p.add_argument("--p-ivc", type=float, metavar="BAR", dest="p_ivc", help="pressure at IVC [bar]")
    p.add_argument("--t-ivc", type=float, metavar="K", dest="t_ivc", help="temperature at IVC [K]")
    p.add_argument("--calibrate", metavar="TRACE", help="pressure trace to calibrate the constants to")
    p.add_argument("--max-steps", type=int, default=30, metavar="N", help="calibration iteration cap (default 30)")
    add_result_folder_arguments(p, "summary.json, cycle.csv and figures")
    p.set_defaults(handler=run)




def _f(x):
    x = float(x)
    return x if np.isfinite(x) else None


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from jturbo.cli._common import command_line
    from jturbo.io.output_folder import output_folder

    for value, what in ((args.engine, "ENGINE.csv"), (args.out, "--out DIR")):
        if not value:
            raise JturboError(f"cycle: {what} is required")
    if args.max_steps < 1:
        raise JturboError(f"cycle: --max-steps must be >= 1, got {args.max_steps}")
    from jturbo.cli.compare import enable_compilation_cache

    enable_compilation_cache()  # the cycle and the calibration compile for minutes; a second run loads them
    inputs = [args.engine, args.op, args.calibrate]
    with output_folder(Path(args.out), force=args.force, inputs=inputs, command=command_line()) as tmp:
        obj, extra, converged = _work(args, tmp)
    if args.json:
        print(json.dumps(obj))
    else:
        print(_report(obj, Path(args.out)))
    return 0 if converged else EXIT_NOT_CONVERGED


def _work(args, out: Path):
    import jax.numpy as jnp

    from jturbo.engine import pumping
    from jturbo.engine.calibrate import calibrate, compare_traces
    from jturbo.engine.cycle import simulate_cycle
    from jturbo.engine.inputs import CalibrationConstants, CycleConfig
    from jturbo.engine.io import read_case
    from jturbo.io.traces import read_trace

    say = progress("cycle")
    say(f"reading {args.engine}" + (f" and {args.op}" if args.op else ""))
    case = read_case(args.engine, args.op, speed_rpm=args.speed, soi_deg=args.soi, fuel_mg=args.fuel, egr=args.egr,
                     p_ivc_bar=args.p_ivc, T_ivc_K=args.t_ivc, calibrating=args.calibrate is not None)
    trace = None
    if args.calibrate:
        say(f"reading the trace {args.calibrate}")
        trace = read_trace(args.calibrate, engine=args.engine)
        if trace.cycle is not None:
            trace = trace.mean_cycle()
    cfg = CycleConfig(n_pulses=1)
    calib, op, inj = CalibrationConstants(), case.op, case.injection
    cal = None
    converged = True
    if trace is not None:
        say(f"calibrating to {args.calibrate} (compiling the cycle and its Jacobian: about a minute)")
        cal = calibrate(case.engine, calib, op, inj, trace.crank_angle_deg, trace.pressure_Pa, cfg,
                        max_steps=args.max_steps)
        converged = cal.converged
        calib, op, inj, res = cal.calib, cal.op, cal.injection, cal.cycle
        say(f"calibration {cal.termination} after {cal.n_steps} steps: RMSE "
            f"{cal.metrics['pressure_rmse_pct_pmax']:.2f} % of p_max")
    else:
        say("running the cycle (compiling: about half a minute)")
        res = simulate_cycle(case.engine, calib, op, inj, cfg)
    p_int = case.p_intake_Pa if case.p_intake_Pa is not None else float(op.p_ivc_Pa)
    p_exh = case.p_exhaust_Pa if case.p_exhaust_Pa is not None else p_int
    n_exp = pumping.expansion_exponent(res.theta_deg, res.p_Pa, res.V_m3, op.theta_evo_deg)
    imep_net = pumping.net_imep_ideal(res.work_J, res.p_evo_Pa, n_exp, case.engine.geometry, op.theta_ivc_deg,
                                      op.theta_evo_deg, p_int, p_exh)
    if not np.all(np.isfinite(np.asarray(res.p_Pa))):
        raise JturboError("cycle: the simulated pressure is not finite (the inputs are outside the model's range)")
    obj = {"imep_gross_bar": _f(res.imep_gross_bar), "imep_net_bar": _f(imep_net / 1e5),
           "p_max_bar": _f(res.p_max_bar), "p_max_deg": _f(res.p_max_deg), "ca10_deg": _f(res.ca10_deg),
           "ca50_deg": _f(res.ca50_deg), "ca90_deg": _f(res.ca90_deg), "no_ppm": _f(res.no_ppm),
           "no_g_kWh": _f(res.no_g_kWh), "soot_g_kWh": _f(res.soot_g_kWh), "T_evo_K": _f(res.T_evo_K),
           "p_evo_bar": _f(res.p_evo_Pa / 1e5), "energy_residual_pct": _f(res.energy_residual_pct),
           "defaults_used": list(case.defaults_used) + (["soi (estimated by the calibration)"] if case.soi_estimated
                                                        and cal is not None else [])}
    if cal is not None:
        mt = cal.metrics
        obj["calibration"] = {"converged": cal.converged, "termination": cal.termination, "params": cal.params,
                              "std": cal.std, **{k: _f(mt[k]) for k in CALIBRATION_KEYS[4:]}}
    extra = {"inputs": {"speed_rpm": float(op.speed_rpm), "p_ivc_bar": float(op.p_ivc_Pa) / 1e5,
                        "T_ivc_K": float(op.T_ivc_K), "egr_rate": float(op.egr_rate),
                        "residual_fraction": float(op.residual_fraction), "ivc_deg": float(op.theta_ivc_deg),
                        "evo_deg": float(op.theta_evo_deg), "soi_deg": float(inj.soi_deg[0]),
                        "fuel_mg": case.fuel_kg * 1e6, "intake_pressure_bar": p_int / 1e5,
                        "exhaust_pressure_bar": p_exh / 1e5, "injector": case.engine.injector._asdict(),
                        "T_wall_K": float(case.engine.T_wall_K)},
             "calibration_constants": {k: float(v) for k, v in calib._asdict().items()},
             "soot_mg": _f(res.soot_mg), "wall_heat_J": _f(res.wall_heat_J), "work_J": _f(res.work_J),
             "fuel_burned_fraction": _f(res.fuel_burned_kg[-1] / res.fuel_injected_kg),
             "expansion_exponent": _f(n_exp)}
    if cal is not None:
        extra["calibration_detail"] = {"message": cal.message, "n_steps": cal.n_steps,
                                       "measured": cal.metrics["measured"], "predicted": cal.metrics["predicted"],
                                       "p_max_deg_error": cal.metrics["p_max_deg_error"]}
    say("writing summary.json, cycle.csv and the figures")
    _write(out, obj, extra, res, cal, cfg, case, op)
    return obj, extra, converged


def _write(out, obj, extra, res, cal, cfg, case, op):
    import matplotlib.pyplot as plt

    from jturbo.combustion import heat_release as hr
    from jturbo.engine import plot as eplot

    (out / "summary.json").write_text(json.dumps({**obj, **extra}, indent=2) + "\n")
    th = np.asarray(res.theta_deg)
    mb = np.asarray(res.fuel_burned_kg) / float(res.fuel_injected_kg)
    cols = [th, np.asarray(res.p_Pa) / 1e5, np.asarray(res.V_m3) * 1e6, np.asarray(res.T_mean_K),
            np.asarray(res.hrr_J_deg), mb, np.asarray(res.no_ppm_history), np.asarray(res.soot_kg_history) * 1e6]
    header = "crank_angle_deg,p_bar,V_cm3,T_mean_K,hrr_J_deg,fuel_burned_fraction,no_ppm,soot_mg"
    if cal is not None:
        cols.append(np.interp(th, cal.theta_meas_deg, cal.p_meas_pegged_Pa) / 1e5)
        header += ",p_measured_pegged_bar"
    np.savetxt(out / "cycle.csv", np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.8g")
    figs = {"zones.png": eplot.plot_zones(res, cfg.n_parcels)}
    if cal is None:
        figs["pressure.png"] = eplot.plot_pressure(res)
        figs["heat_release.png"] = eplot.plot_heat_release(res)
    else:
        tm = cal.theta_meas_deg
        m = (tm >= op.theta_ivc_deg) & (tm <= op.theta_evo_deg)
        g = case.engine.geometry
        q_meas, _, _ = hr.apparent_heat_release_rate(tm[m], cal.p_meas_pegged_Pa[m], g)
        q_pred, _, _ = hr.apparent_heat_release_rate(tm[m], np.interp(tm[m], th, np.asarray(res.p_Pa)), g)
        figs["pressure.png"] = eplot.plot_pressure(res, tm, cal.p_meas_pegged_Pa)
        figs["heat_release.png"] = eplot.plot_heat_release(res, tm[m], np.asarray(q_meas), np.asarray(q_pred))
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=110)
        plt.close(fig)


def _report(obj, out: Path) -> str:
    lines = ["Multi-zone diesel cycle (IVC -> EVO)",
             f"  IMEP gross (closed cycle) {obj['imep_gross_bar']:.3f} bar, net (ideal gas exchange) "
             f"{obj['imep_net_bar']:.3f} bar",
             f"  p_max {obj['p_max_bar']:.2f} bar at {obj['p_max_deg']:.1f} deg; CA10/50/90 {obj['ca10_deg']:.1f} / "
             f"{obj['ca50_deg']:.1f} / {obj['ca90_deg']:.1f} deg",
             f"  NO {obj['no_ppm']:.0f} ppm ({obj['no_g_kWh']:.2f} g/kWh), soot {obj['soot_g_kWh']:.4f} g/kWh",
             f"  EVO: {obj['p_evo_bar']:.2f} bar, {obj['T_evo_K']:.0f} K; energy residual "
             f"{obj['energy_residual_pct']:.2e} % of the fuel energy"]
    if obj["defaults_used"]:
        lines.append("  defaults used for: " + ", ".join(obj["defaults_used"]))
    c = obj.get("calibration")
    if c is not None:
        lines.append(f"Calibration: {c['termination']} ({'converged' if c['converged'] else 'NOT converged'})")
        for k, v in c["params"].items():
            sd = c["std"][k]
            lines.append(f"  {k:20s} {v:10.5g}" + ("" if sd is None else f" +- {sd:.3g}"))
        lines.append(f"  pressure RMSE {c['pressure_rmse_kPa']:.1f} kPa ({c['pressure_rmse_pct_pmax']:.2f} % of "
                     f"p_max); p_max error {c['p_max_error_pct']:+.2f} %; CA50 error {c['ca50_error_deg']:+.2f} deg; "
                     f"IMEP error {c['imep_error_pct']:+.2f} %")
    lines.append(f"results in {out}")
    return "\n".join(lines)
