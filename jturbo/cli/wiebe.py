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
     "pegging_offset_bar", "warnings"}

``params``: the Wiebe parameters (angles in deg ATDC; a double Wiebe also lists theta_s_d and
duration_d). ``rmse_kPa``/``r2``: pressure fit error (target pressure) or, for target burned,
``rmse_kPa`` null and ``r2`` of the burned-fraction fit. ``imep_net_bar``: net IMEP of a full-cycle
trace (null otherwise). ``compression_ratio_eff``: fitted (pressure) or the engine file's (burned).
``pegging_offset_bar``: the offset added to the measured pressure (fitted, or from pegging detection).
``warnings``: a list of ``{"level": "warning"|"error", "code", "message", ...}``, e.g. an apparent heat release
above 100 % of the fuel energy (level error above 150 %: probably an engine geometry in wrong units); each
is also printed on stderr. Progress (reading, pegging check, heat release, fit stage k/n with its cost,
writing) goes to stderr, never to stdout.

``--out DIR`` (required; new or empty, or with ``--force`` a folder jturbo wrote) receives
``result.json`` (the JSON object plus the full fit, analysis summary and energy balance), ``fit.csv``
and the figures ``pressure.png``, ``logpv.png``, ``heat_release.png``, ``fit.png``, through the shared
result-folder writer (:mod:`jturbo.io.output_folder`): checked before the work, written into a
temporary sibling and renamed into place, so a failed or killed run leaves no DIR. Exit code 0; 1 if
the fit did not converge (results are still written); 2 for bad input.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from jturbo.errors import JturboError

EXIT_NOT_CONVERGED = 1
JSON_KEYS = ("model", "target", "params", "rmse_kPa", "r2", "imep_net_bar", "compression_ratio_eff",
             "pegging_offset_bar", "warnings")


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

    say = _progress_printer()
    say(f"reading {args.engine} and {args.path}")
    engine = read_engine(args.engine)
    trace = read_trace(args.path, engine=engine)
    if trace.cycle is not None:
        trace = trace.mean_cycle()
    window = _window(args, trace)
    analysis = hr.analyze_trace(trace, peg="auto", progress=say)
    peg = analysis.pegging.applied.offset_Pa if analysis.pegging is not None and analysis.pegging.detected else 0.0
    extra: dict = {"analysis": analysis.summary(), "window_deg": list(window),
                   "pegging_check": None if analysis.pegging is None else analysis.pegging.message}
    if args.target == "pressure":
        fit = fit_pressure(trace, model=args.model, window_deg=window, pegging_start_Pa=peg, progress=say)
        converged = bool(fit.fit.converged)
        obj = {"model": args.model, "target": "pressure", "params": wiebe_to_dict(fit.wiebe),
               "rmse_kPa": fit.rmse_Pa / 1e3, "r2": fit.r2, "imep_net_bar": _num(
                   None if analysis.imep.net_Pa is None else analysis.imep.net_Pa / 1e5),
               "compression_ratio_eff": float(fit.params.compression_ratio),
               "pegging_offset_bar": float(fit.params.pegging_offset_Pa) / 1e5}
        extra["fit"] = fit.to_dict()
        extra["energy_balance"] = hr.energy_balance(analysis, wall_heat_J=fit.wall_heat_J)
        _add_checks(obj, extra, analysis, say, trace=trace, fitted=fit.params)
        table = np.column_stack([fit.theta_deg, fit.p_meas_Pa / 1e5, fit.p_fit_Pa / 1e5])
        header = "crank_angle_deg,p_meas_bar,p_fit_bar"
    else:
        fit = fit_burned_fraction(analysis.theta_deg, analysis.burned_fraction, model=args.model, window=window,
                                  progress=say)
        converged = bool(fit.fit.converged)
        obj = {"model": args.model, "target": "burned", "params": wiebe_to_dict(fit.wiebe), "rmse_kPa": None,
               "r2": fit.r2, "imep_net_bar": _num(None if analysis.imep.net_Pa is None else analysis.imep.net_Pa / 1e5),
               "compression_ratio_eff": float(trace.geometry.compression_ratio), "pegging_offset_bar": peg / 1e5}
        extra["fit"] = fit.to_dict()
        extra["energy_balance"] = hr.energy_balance(analysis)
        _add_checks(obj, extra, analysis, say)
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


def _progress_printer():
    """``say(message)``: one progress line on stderr with the time since the command started (never stdout,
    so ``--json`` stays one JSON object)."""
    t0 = time.perf_counter()

    def say(message: str) -> None:
        print(f"wiebe [{time.perf_counter() - t0:6.1f} s] {message}", file=sys.stderr, flush=True)

    return say


def _pegging_summary(obj, analysis) -> dict:
    """The two pegging numbers, each named for what it is (result.json ``pegging``)."""
    chk = analysis.pegging
    out = {"offset_used_bar": obj["pegging_offset_bar"],
           "offset_used_source": ("fitted by the single-zone pressure model" if obj["target"] == "pressure" else
                                  "pegging check" if chk is not None and chk.detected else "none (trace as measured)"),
           "check_offset_bar": None, "check_method": None, "check_threshold_bar": None, "check_significant": None,
           "applied_to_heat_release_bar": 0.0}
    if chk is not None:
        out.update(check_offset_bar=chk.applied.offset_Pa / 1e5, check_method=chk.applied.method,
                   check_threshold_bar=None if chk.threshold_Pa is None else chk.threshold_Pa / 1e5,
                   check_significant=bool(chk.detected),
                   applied_to_heat_release_bar=chk.applied.offset_Pa / 1e5 if chk.detected else 0.0)
    return out


def _add_checks(obj, extra, analysis, say, *, trace=None, fitted=None) -> None:
    """Warnings (energy balance plausibility) into ``obj["warnings"]``, printed on stderr; pegging summary.

    With a pressure fit (``fitted``: its SingleZoneParams) an energy warning also says what the apparent
    heat release becomes with the pegging and TDC offsets the fit estimates (a TDC phase error of 1 deg
    changes it by 5-10 %), so the user sees whether the trace's TDC or pegging explains it."""
    from jturbo.combustion import heat_release as hr
    from jturbo.combustion.wiebe import param_unit

    warnings = hr.energy_balance_warnings(extra["energy_balance"])
    if warnings and fitted is not None and trace is not None:
        dp, dt = float(fitted.pegging_offset_Pa), float(fitted.tdc_offset_deg)
        again = hr.analyze_trace(trace.replace(pressure_Pa=np.asarray(trace.pressure_Pa) + dp), peg=None,
                                 tdc_shift_deg=dt)
        ratio = again.q_apparent_J / again.fuel_energy_J
        for w in warnings:
            w["ratio_with_fitted_offsets"] = ratio
            w["message"] += (f" (with the pegging offset {dp / 1e5:+.3f} bar and the TDC offset {dt:+.2f} deg that the "
                             f"pressure fit estimates it is {100 * ratio:.4g} %)")
    for w in warnings:
        print(f"wiebe: {'ERROR' if w['level'] == 'error' else 'warning'}: {w['message']}", file=sys.stderr, flush=True)
    obj["warnings"] = warnings
    extra["pegging"] = _pegging_summary(obj, analysis)
    extra["param_units"] = {k: param_unit(k) for k in obj["params"]}
    say("writing result.json, fit.csv and the figures")


def _fmt_param(name: str, value: float, std: float | None = None) -> str:
    from jturbo.combustion.wiebe import PARAM_UNITS

    unit, meaning = PARAM_UNITS[name]
    sd = "" if std is None or not np.isfinite(std) else f" +- {std:.3g}"
    return f"  {name:11s} {value:10.5g}{sd:12s} {unit:9s} {meaning}"


def _report(obj, extra, converged, out) -> str:
    """The text report: every parameter with its unit, both pegging numbers named, the energy balance."""
    lines = [f"Wiebe identification: {obj['model']} Wiebe, target {obj['target']}, window "
             f"{extra['window_deg'][0]:g}...{extra['window_deg'][1]:g} deg"
             + ("" if converged else "  [FIT DID NOT CONVERGE]")]
    std = extra.get("fit", {}).get("param_std", {}) or {}
    lines.append(f"  {'parameter':11s} {'value':>10s}{'':12s} {'unit':9s} meaning")
    for k, v in obj["params"].items():
        lines.append(_fmt_param(k, v, std.get(f"wiebe.{k}", std.get(k))))
    if obj["rmse_kPa"] is not None:
        lines.append(f"  pressure RMSE {obj['rmse_kPa']:.2f} kPa, R2 {obj['r2']:.6f}")
    else:
        lines.append(f"  burned-fraction R2 {obj['r2']:.6f}")
    f = extra.get("fit", {})
    peg = extra.get("pegging", {})
    if obj["target"] == "pressure":
        lines.append(f"  single-zone model: effective compression ratio {obj['compression_ratio_eff']:.3f} -, "
                     f"TDC offset {f['tdc_offset_deg']:+.2f} deg, total heat {f['q_total_J']:.1f} J, "
                     f"pressure at the window start {f['p_start_bar']:.3f} bar")
        lines.append(f"  pegging offset fitted by the single-zone model: {obj['pegging_offset_bar']:+.3f} bar "
                     "(added to the measured pressure in the fit)")
    else:
        lines.append(f"  compression ratio (engine file) {obj['compression_ratio_eff']:.3f} -; pegging offset "
                     f"added to the measured pressure: {obj['pegging_offset_bar']:+.3f} bar ({peg.get('offset_used_source')})")
    if extra.get("pegging_check"):
        lines.append(f"  pegging check of the heat-release analysis: {extra['pegging_check']}")
        if obj["target"] == "pressure" and peg.get("check_offset_bar") is not None:
            used = (f"the check's offset {peg['applied_to_heat_release_bar']:+.3f} bar" if peg["check_significant"]
                    else "the trace as measured")
            lines.append("  (two estimates of one offset: the fit's jointly with compression ratio, TDC offset and burn "
                         "over the whole window, the check's from the compression stroke alone; the heat release and "
                         f"energy balance below use {used})")
    a = extra["analysis"]
    imep = "n/a (partial cycle)" if a["imep_net_bar"] is None else f"{a['imep_net_bar']:.3f} bar"
    lines.append(f"  IMEP net {imep}; window IMEP {a['imep_window_bar']:.3f} bar; p_max {a['p_max_bar']:.2f} bar at "
                 f"{a['theta_p_max_deg']:.2f} deg; CA10/50/90 {a['CA10_deg']:.2f}/{a['CA50_deg']:.2f}/{a['CA90_deg']:.2f} deg")
    e = extra["energy_balance"]
    if e.get("fuel_energy_J"):
        flag = {"warning": "  [> 100 % of the fuel energy: see the warning]",
                "error": "  [IMPOSSIBLE: see the error]"}
        levels = {w["level"] for w in obj.get("warnings", []) if w["code"].startswith("apparent_heat_release")}
        mark = flag["error"] if "error" in levels else flag["warning"] if "warning" in levels else ""
        lines.append(f"  energy: fuel {e['fuel_energy_J']:.1f} J, apparent heat release {e['q_apparent_J']:.4g} J "
                     f"({100 * e['q_apparent_over_fuel']:.4g} %){mark}, indicated work ({e['work_basis']}) "
                     f"{e['indicated_work_J']:.4g} J ({100 * e['indicated_efficiency']:.4g} %)")
    lines.append(f"wrote {out}/result.json, fit.csv, pressure.png, logpv.png, heat_release.png, fit.png")
    return "\n".join(lines)
