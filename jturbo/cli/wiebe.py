"""``jturbo wiebe PATH --engine ENGINE.csv [--model single|double] [--target burned|pressure]
[--window DEG0 DEG1] --out DIR [--json]``: Wiebe identification of one cylinder-pressure trace.

Reads the trace and the engine file (formats: :mod:`jturbo.io.traces`), analyses it (pegging when
detected, apparent heat release, burn angles, IMEP, :func:`jturbo.combustion.heat_release.analyze_trace`)
and fits a single or double Wiebe either to the apparent burned fraction (``--target burned``) or
through the single-zone model to the measured pressure (``--target pressure``, default; estimates
pegging offset, TDC offset and effective compression ratio too). The window defaults to IVC...EVO when
the engine file gives them, else -120...+120 deg (clipped to the trace).

``--json`` prints exactly one JSON object:

    {"model", "target", "params", "rmse_kPa", "r2", "imep_net_bar", "compression_ratio_eff",
     "pegging_offset_bar"}

``params``: the Wiebe parameters (angles in deg ATDC; a double Wiebe also lists theta_s_d and
duration_d). ``rmse_kPa``/``r2``: pressure fit error (target pressure) or, for target burned,
``rmse_kPa`` null and ``r2`` of the burned-fraction fit. ``imep_net_bar``: net IMEP of a full-cycle
trace (null otherwise). ``compression_ratio_eff``: fitted (pressure) or the engine file's (burned).
``pegging_offset_bar``: the offset added to the measured pressure (fitted, or from pegging detection).

``--out DIR`` (required; new or empty, or with ``--force`` a folder jturbo wrote) receives
``result.json`` (the JSON object plus the full fit, analysis summary and energy balance), ``fit.csv``
and the figures ``pressure.png``, ``logpv.png``, ``heat_release.png``, ``fit.png``, through the shared
result-folder writer (:mod:`jturbo.io.output_folder`): checked before the work, written into a
temporary sibling and renamed into place, so a failed or killed run leaves no DIR. Exit code 0; 1 if
the fit did not converge (results are still written); 2 for bad input.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jturbo.errors import JturboError

EXIT_NOT_CONVERGED = 1
JSON_KEYS = ("model", "target", "params", "rmse_kPa", "r2", "imep_net_bar", "compression_ratio_eff",
             "pegging_offset_bar")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "wiebe", help="identify a Wiebe burn from a cylinder-pressure trace",
        description="Analyse a cylinder-pressure trace (pegging, apparent heat release, CA10/50/90, IMEP) "
                    "and fit a single or double Wiebe to the burned fraction or, through a single-zone "
                    "model, to the pressure. Exit code 0, 1 if the fit did not converge, 2 for bad input.")
    # PATH, --engine and --out are required; they are checked in run() (with a jturbo error, exit 2) rather
    # than by argparse, so that every command of the CLI parses without arguments
    p.add_argument("path", nargs="?", metavar="PATH", help="pressure trace (CSV with crank_angle_deg,p_cyl_bar header)")
    p.add_argument("--engine", metavar="ENGINE.csv", help="engine file (quantity,unit,value rows), required")
    p.add_argument("--model", choices=("single", "double"), default="double", help="Wiebe model (default double)")
    p.add_argument("--target", choices=("burned", "pressure"), default="pressure",
                   help="fit target: apparent burned fraction or measured pressure (default pressure)")
    p.add_argument("--window", nargs=2, type=float, metavar=("DEG0", "DEG1"), default=None,
                   help="fit window in deg ATDC (default IVC...EVO, else -120...120)")
    p.add_argument("--out", metavar="DIR", help="folder for result.json, fit.csv and figures, required")
    p.add_argument("--force", action="store_true",
                   help="replace DIR if it is a results folder jturbo wrote (nothing else is ever replaced)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a report")
    p.set_defaults(handler=run)


def _window(args, trace) -> tuple[float, float]:
    th = np.asarray(trace.crank_angle_deg)
    if args.window is not None:
        lo, hi = args.window
        if not lo < hi:
            raise JturboError(f"--window: DEG0 ({lo}) must be smaller than DEG1 ({hi})")
    else:
        op = trace.operating
        lo = op.ivc_deg if op.ivc_deg is not None else -120.0
        hi = op.evo_deg if op.evo_deg is not None else 120.0
    lo, hi = max(lo, float(th[0])), min(hi, float(th[-1]))
    if not hi - lo >= 20.0:
        raise JturboError(f"the fit window {lo}...{hi} deg is too short (the trace covers {th[0]}...{th[-1]} deg)")
    return lo, hi


def _prepare_out(args):
    """The result-folder writer for ``--out`` (:func:`jturbo.io.output_folder.output_folder`): checks DIR
    now, yields the temporary folder, moves it into place at the end."""
    from jturbo.cli._common import command_line
    from jturbo.io.output_folder import output_folder

    return output_folder(Path(args.out), force=args.force, inputs=[args.path, args.engine], command=command_line())


def _num(x):
    return None if x is None or not np.isfinite(x) else float(x)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    for value, what in ((args.path, "PATH (the pressure trace)"), (args.engine, "--engine ENGINE.csv"),
                        (args.out, "--out DIR")):
        if not value:
            raise JturboError(f"wiebe: {what} is required")
    with _prepare_out(args) as tmp:  # DIR checked now; complete or nothing at the end
        converged, obj, extra = _identify(args, tmp)
    out = Path(args.out)
    if args.json:
        print(json.dumps({k: obj[k] for k in JSON_KEYS}))
    else:
        print(_report(obj, extra, converged, out))
    return 0 if converged else EXIT_NOT_CONVERGED


def _identify(args, out: Path):
    """The work of :func:`run`, its files written into the (temporary) folder ``out``;
    returns ``(converged, obj, extra)``."""
    from jturbo.combustion import heat_release as hr
    from jturbo.combustion import plot as cplot
    from jturbo.combustion.fit import fit_burned_fraction, fit_pressure, wiebe_to_dict
    from jturbo.io.traces import read_engine, read_trace

    engine = read_engine(args.engine)
    trace = read_trace(args.path, engine=engine)
    if trace.cycle is not None:
        trace = trace.mean_cycle()
    window = _window(args, trace)
    analysis = hr.analyze_trace(trace, peg="auto")
    peg = analysis.pegging.applied.offset_Pa if analysis.pegging is not None and analysis.pegging.detected else 0.0
    extra: dict = {"analysis": analysis.summary(), "window_deg": list(window),
                   "pegging_check": None if analysis.pegging is None else analysis.pegging.message}
    if args.target == "pressure":
        fit = fit_pressure(trace, model=args.model, window_deg=window, pegging_start_Pa=peg)
        converged = bool(fit.fit.converged)
        obj = {"model": args.model, "target": "pressure", "params": wiebe_to_dict(fit.wiebe),
               "rmse_kPa": fit.rmse_Pa / 1e3, "r2": fit.r2, "imep_net_bar": _num(
                   None if analysis.imep.net_Pa is None else analysis.imep.net_Pa / 1e5),
               "compression_ratio_eff": float(fit.params.compression_ratio),
               "pegging_offset_bar": float(fit.params.pegging_offset_Pa) / 1e5}
        extra["fit"] = fit.to_dict()
        extra["energy_balance"] = hr.energy_balance(analysis, wall_heat_J=fit.wall_heat_J)
        table = np.column_stack([fit.theta_deg, fit.p_meas_Pa / 1e5, fit.p_fit_Pa / 1e5])
        header = "crank_angle_deg,p_meas_bar,p_fit_bar"
    else:
        fit = fit_burned_fraction(analysis.theta_deg, analysis.burned_fraction, model=args.model, window=window)
        converged = bool(fit.fit.converged)
        obj = {"model": args.model, "target": "burned", "params": wiebe_to_dict(fit.wiebe), "rmse_kPa": None,
               "r2": fit.r2, "imep_net_bar": _num(None if analysis.imep.net_Pa is None else analysis.imep.net_Pa / 1e5),
               "compression_ratio_eff": float(trace.geometry.compression_ratio), "pegging_offset_bar": peg / 1e5}
        extra["fit"] = fit.to_dict()
        extra["energy_balance"] = hr.energy_balance(analysis)
        table = np.column_stack([fit.theta_deg, fit.y, fit.y_fit])
        header = "crank_angle_deg,burned_fraction,burned_fraction_fit"
    _write(out, obj, extra, table, header, trace, analysis, fit, args.target, cplot)
    return converged, obj, extra


def _write(out, obj, extra, table, header, trace, analysis, fit, target, cplot) -> None:
    (out / "result.json").write_text(json.dumps({**obj, **extra}, indent=2, default=_default) + "\n")
    np.savetxt(out / "fit.csv", table, delimiter=",", header=header, comments="", fmt="%.8g")
    th_all = np.asarray(trace.crank_angle_deg)
    p_all = np.asarray(trace.pressure_Pa) + (analysis.pegging.applied.offset_Pa
                                             if analysis.pegging is not None and analysis.pegging.detected else 0.0)
    figs = {
        "pressure.png": cplot.plot_pressure(th_all, p_all, label=f"{trace.name} ({'pegged' if analysis.notes else 'as measured'})"),
        "logpv.png": cplot.plot_log_pv(th_all, p_all, trace.geometry, label=trace.name or "trace"),
        "heat_release.png": cplot.plot_heat_release(analysis, wiebe_fit=fit),
    }
    figs["fit.png"] = (cplot.plot_pressure_fit(fit)[0] if target == "pressure" else cplot.plot_burn_fit(fit))
    import matplotlib.pyplot as plt

    for name, ax in figs.items():
        ax.figure.savefig(out / name, dpi=120)
        plt.close(ax.figure)


def _default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def _report(obj, extra, converged, out) -> str:
    lines = [f"Wiebe identification: {obj['model']} Wiebe, target {obj['target']}, window "
             f"{extra['window_deg'][0]:g}...{extra['window_deg'][1]:g} deg"
             + ("" if converged else "  [FIT DID NOT CONVERGE]")]
    for k, v in obj["params"].items():
        lines.append(f"  {k:12s} {v:12.5g}")
    if obj["rmse_kPa"] is not None:
        lines.append(f"  pressure RMSE {obj['rmse_kPa']:.2f} kPa, R2 {obj['r2']:.6f}")
    else:
        lines.append(f"  burned-fraction R2 {obj['r2']:.6f}")
    lines.append(f"  compression ratio (eff) {obj['compression_ratio_eff']:.3f}, pegging offset "
                 f"{obj['pegging_offset_bar']:+.3f} bar")
    a = extra["analysis"]
    imep = "n/a (partial cycle)" if a["imep_net_bar"] is None else f"{a['imep_net_bar']:.3f} bar"
    lines.append(f"  IMEP net {imep}; window IMEP {a['imep_window_bar']:.3f} bar; p_max {a['p_max_bar']:.2f} bar at "
                 f"{a['theta_p_max_deg']:.2f} deg; CA10/50/90 {a['CA10_deg']:.2f}/{a['CA50_deg']:.2f}/{a['CA90_deg']:.2f} deg")
    e = extra["energy_balance"]
    if e.get("fuel_energy_J"):
        lines.append(f"  energy: fuel {e['fuel_energy_J']:.1f} J, apparent heat release {e['q_apparent_J']:.1f} J "
                     f"({100 * e['q_apparent_over_fuel']:.1f} %), indicated work ({e['work_basis']}) "
                     f"{e['indicated_work_J']:.1f} J ({100 * e['indicated_efficiency']:.1f} %)")
    if extra.get("pegging_check"):
        lines.append(f"  {extra['pegging_check']}")
    lines.append(f"wrote {out}/result.json, fit.csv, pressure.png, logpv.png, heat_release.png, fit.png")
    return "\n".join(lines)
