"""``jturbo actuator identify DATA.csv... --out DIR [--json]``: identify the wastegate actuator model.

Reads one or several time-series CSV files (channels ``time_s``, ``pwm_pct``, ``supply_voltage_V`` and
any of ``p_ambient_Pa``, ``p_tank_Pa``, ``p_actuator_Pa``, ``position_mm``), fits all actuator
parameters jointly (:func:`jturbo.actuator.identify.identify`), tests whether Dahl hysteresis is needed
(:func:`jturbo.actuator.identify.hysteresis_test`; if so the Dahl model is fitted as well and becomes
the result) and writes ``DIR/actuator_identification.json`` plus the figures ``static_maps.png`` and
``validation_<input>.png`` (one per input, named after its file; inputs of the same file name are told
apart by their parent folder, then by their position: ``run1/steps.csv run2/steps.csv`` give
``validation_run1_steps.png`` and ``validation_run2_steps.png``). ``DIR`` is written through the shared
result-folder writer (:mod:`jturbo.io.output_folder`): checked before the work (new or empty; with
``--force`` a folder jturbo wrote), written complete or not at all. ``--json`` prints
``{"converged", "model", "params", "param_std", "rmse", "hysteresis_needed", "noise_estimate", "adequate"}``
as strict JSON (a standard error that cannot be computed is ``null``, never ``NaN``; the same in the
written file): ``noise_estimate`` is each channel's noise level estimated from the data, ``adequate``
whether the free-run residuals are consistent with it (:mod:`jturbo.actuator.adequacy`); when they are
not, a warning names the channels. ``--model flexible`` fits the flexible model (monotone-spline valve
and spring laws, tank-pressure-dependent pump; :mod:`jturbo.actuator.identify_flexible`) on windows of
``--window`` seconds with ``--starts`` multistart starts, for hardware whose laws differ from spec 05.
Progress goes to stderr (``--quiet``: none). Exit code 0 when the fit converged, 1 when it did not
(results are still written), 2 on bad input.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

OUT_JSON = "actuator_identification.json"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "actuator", help="wastegate actuator tools (identification from time series)",
        description="Wastegate vacuum-actuator model tools.")
    sub = p.add_subparsers(dest="actuator_command", metavar="SUBCOMMAND", required=True)
    q = sub.add_parser(
        "identify", help="fit the actuator model to measured time series",
        description="Fit all actuator parameters jointly to one or several experiments (CSV time series), "
                    "with standard errors, and decide whether Dahl hysteresis is needed.")
    q.add_argument("paths", nargs="+", metavar="DATA.csv", help="time-series CSV files")
    q.add_argument("--out", required=True, metavar="DIR", help="new (or empty) folder for the results")
    q.add_argument("--json", action="store_true", help="print the result summary as one JSON object")
    q.add_argument("--force", action="store_true",
                   help="replace DIR if it is a results folder jturbo wrote (nothing else is ever replaced)")
    q.add_argument("--output-step", type=float, default=0.005, metavar="S",
                   help="residual sampling step in seconds (default 0.005; inputs are used at full rate)")
    q.add_argument("--max-steps", type=int, default=200, help="Levenberg-Marquardt iteration limit")
    q.add_argument("--no-hysteresis-test", action="store_true", help="skip the Dahl hysteresis test")
    q.add_argument("--model", choices=("spec05", "flexible"), default="spec05",
                   help="spec05: the polynomial laws of spec 05 (default); flexible: monotone-spline valve and "
                        "spring laws and a pressure-dependent pump, fitted on windows (no Dahl friction)")
    q.add_argument("--window", type=float, default=2.0, metavar="S",
                   help="flexible model: length of the simulated windows in seconds (default 2)")
    q.add_argument("--starts", type=int, default=2, metavar="N",
                   help="flexible model: multistart starts (1-5, default 2), 3 LM steps each before the best "
                        "one is refined")
    q.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    q.add_argument("--no-figures", action="store_true", help="do not write figures")
    q.add_argument("--constants", metavar="FILE.json", default=None,
                   help="JSON object overriding the actuator constants (geometry, mass, stroke, pump "
                        "thresholds: the fields of jturbo.actuator.wastegate.ActuatorConstants); default: "
                        "the reference actuator")
    q.set_defaults(handler=run_identify)


def load_constants(path):
    """:class:`ActuatorConstants` with the fields of the JSON object in ``path`` replaced."""
    from jturbo.actuator.reference import REFERENCE_CONSTANTS
    from jturbo.errors import JturboError

    if path is None:
        return REFERENCE_CONSTANTS
    try:
        d = json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise JturboError(f"{path}: line {e.lineno}: not valid JSON ({e.msg})") from None
    if not isinstance(d, dict):
        raise JturboError(f"{path}: expected a JSON object of constant names and values")
    fields = REFERENCE_CONSTANTS._fields
    unknown = [k for k in d if k not in fields]
    if unknown:
        raise JturboError(f"{path}: unknown constant(s) {', '.join(unknown)} (expected some of {', '.join(fields)})")
    bad = [k for k, v in d.items() if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0]
    if bad:
        raise JturboError(f"{path}: constant(s) {', '.join(bad)} must be positive numbers")
    return REFERENCE_CONSTANTS._replace(**{k: float(v) for k, v in d.items()})


def figure_stems(paths) -> list[str]:
    """One distinct name per input file for its figure: the file name without extension; where several
    inputs share it, ``<parent folder>_<stem>``; where those still collide, ``_<position>`` (1-based)."""
    paths = [Path(p) for p in paths]
    stems = [p.stem for p in paths]
    named = [f"{p.resolve().parent.name}_{p.stem}" if stems.count(p.stem) > 1 else p.stem for p in paths]
    return [f"{n}_{i + 1}" if named.count(n) > 1 else n for i, n in enumerate(named)]


def strict_json(obj):
    """``obj`` with every non-finite float (NaN, inf) replaced by None, so that ``json.dumps`` writes
    strict JSON (``null``)."""
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    import numpy as np

    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def run_identify(args) -> int:
    from jturbo.actuator.identify import hysteresis_test, identify, predict_series
    from jturbo.cli._common import command_line
    from jturbo.errors import JturboError
    from jturbo.io.output_folder import output_folder
    from jturbo.io.timeseries import read_actuator_experiment

    paths = [Path(p) for p in args.paths]
    stems = figure_stems(paths)
    figures = not args.no_figures
    with output_folder(Path(args.out), force=args.force, inputs=paths + [args.constants],
                       command=command_line()) as tmp:
        consts = load_constants(args.constants)
        series = [read_actuator_experiment(p).with_meta(path=str(p)) for p in paths]

        say = None if args.quiet else (lambda message: print(f"jturbo: {message}", file=sys.stderr, flush=True))
        hyst = None
        if args.model == "flexible":
            from jturbo.actuator.identify_flexible import identify_flexible

            if not 1 <= args.starts <= 5:
                raise JturboError(f"--starts must be between 1 and 5, got {args.starts}")
            fit = identify_flexible(series, window_s=args.window, output_step_s=args.output_step,
                                    n_starts=args.starts, max_steps=args.max_steps, consts=consts, progress=say)
            final = fit
        else:
            fit = identify(series, output_step_s=args.output_step, max_steps=args.max_steps, consts=consts,
                           progress=say)
            final = fit
            if not args.no_hysteresis_test:
                hyst = hysteresis_test(fit, refit=True, max_steps=args.max_steps, consts=consts, progress=say)
                if hyst.needed and hyst.fit_with is not None:
                    final = hyst.fit_with
        adequacy = getattr(final, "adequacy", None)
        summary = strict_json({
            "converged": bool(final.converged),
            "model": args.model,
            "params": {k: float(v) for k, v in final.params.items()},
            "param_std": {k: float(v) for k, v in final.param_std.items()},
            "rmse": {k: float(v) for k, v in final.rmse.items()},
            "hysteresis_needed": None if hyst is None else bool(hyst.needed),
            "noise_estimate": None if adequacy is None else adequacy.noise,
            "adequate": None if adequacy is None else bool(adequacy.adequate),
        })
        report = strict_json({
            **summary,
            "files": [str(p) for p in paths],
            "constants": consts._asdict(),
            "synthetic_inputs": [bool(s.is_synthetic) for s in series],
            "fit": final.to_dict(),
            "fit_without_dahl": None if args.model == "flexible" else fit.to_dict(),
            "hysteresis_test": None if hyst is None else hyst.to_dict(),
        })
        (tmp / OUT_JSON).write_text(json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        if figures:
            from jturbo.actuator.plot import plot_static_maps, plot_validation
            from jturbo.plot import save_figure

            save_figure(plot_static_maps(final.params, consts, synthetic=any(s.is_synthetic for s in series)),
                        tmp / "static_maps.png")
            p_tank0 = getattr(final, "p_tank0_kPa", None) or [None] * len(series)
            opts = {}
            if args.model == "flexible":
                from jturbo.actuator.identify_flexible import FLEX_OPTIONS

                opts = {"options": FLEX_OPTIONS}
            for s, stem, pt0 in zip(series, stems, p_tank0):
                sim = predict_series(final.params, s, p_tank0_kPa=pt0, dahl=final.dahl, consts=consts, **opts)
                save_figure(plot_validation(s, sim), tmp / f"validation_{stem}.png")
    out = Path(args.out)
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        rmse = ", ".join(f"{k} {v:.4g}" if v is not None else f"{k} n/a" for k, v in summary["rmse"].items())
        print(f"wrote {out / OUT_JSON}: converged={summary['converged']}, "
              f"hysteresis_needed={summary['hysteresis_needed']}, rmse=" + rmse)
    if adequacy is not None and not adequacy.adequate:
        print(f"jturbo: warning: {adequacy.warning()}", file=sys.stderr)
    if not final.converged:
        print(f"jturbo: warning: the actuator identification did not converge ({final.termination})",
              file=sys.stderr)
        return 1
    return 0
