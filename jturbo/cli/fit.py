"""``jturbo fit [PATH] --family NAME [--direction I|II] [--json] [--out DIR] [--physics-weight W] [--bands]``: fit one family to a map.

Prints the parameters with their standard errors, the fit's notes and the in-map error metrics
(:func:`jturbo.api.in_map_metrics`). ``--json`` prints exactly one JSON object (documented in the README
under "jturbo fit --json"):

    {"family", "direction", "converged", "params", "metrics": [{"output", "mean_pct", "std_pct",
     "rms_pct", "max_pct", "n"}]}

``params`` maps each stage (``flow``, ``eff``) to ``{name: value or list}`` (nested dicts for families
built from others, e.g. ``hybrid``); ``params["std"]`` mirrors that with the standard errors. Values
that are not determined are ``null``: every efficiency parameter (and its std) of a fit to a map without
efficiency data, and non-finite values. The text report names nested parameters with dots
(``flow.trend.canova.k1[0]``), summarises long arrays (a data-driven family's stored points) in one row,
and prints ``eff.*  not fitted (the map has no efficiency)`` instead of unfitted efficiency parameters.
``--out DIR`` writes ``params.json`` (the same object plus notes, nominal
scales and the map name), ``metrics.csv`` and ``fit.png`` (the map with the fitted and two extrapolated
speed lines) into DIR through the shared result-folder writer (:mod:`jturbo.io.output_folder`: DIR is
checked before the fit, must be new or empty, is written complete or not at all, and ``--force``
replaces only a folder jturbo wrote). ``--bands`` adds the 90 % prediction bands
(:func:`jturbo.compressor.bands.prediction_bands`: one refit per speed line for the discrepancy): shaded
along the fitted and extrapolated lines of ``fit.png``, and ``"bands"`` (:func:`bands_summary`) in the JSON
object and ``params.json``. Exit code 0; 1 if the fit did not converge (results are still
printed/written); 2 for bad input.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

from jturbo.cli._common import add_input_arguments, load, warn, warn_all
from jturbo.errors import JturboError

EXIT_NOT_CONVERGED = 1
METRIC_KEYS = ("output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fit", help="fit a model family to a map and report parameters and in-map errors",
        description="Fit one model family ('jturbo families' lists them) to a map; print the parameters "
                    "with standard errors and the in-map errors (mean, std, RMS, max of the relative "
                    "pressure-ratio error for Model II or flow error for Model I, in %; efficiency error "
                    "in percentage points). Exit code 0, 1 if the fit did not converge, 2 for bad input.")
    add_input_arguments(p)
    p.add_argument("--family", default=None, metavar="NAME",
                   help="model family (default: canova for compressor maps, canova_turbine for turbine maps)")
    p.add_argument("--direction", default=None, choices=("I", "II"),
                   help="II: pressure ratio from flow (default for compressors); I: flow from pressure ratio "
                        "(default, and the only direction, for turbines)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a report")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="new folder to write params.json, metrics.csv and fit.png into")
    p.add_argument("--force", action="store_true",
                   help="replace DIR if it is a results folder jturbo wrote (nothing else is ever replaced)")
    p.add_argument("--max-steps", type=int, default=None, help="iteration cap of each least-squares stage")
    p.add_argument("--physics-weight", type=float, default=0.0, metavar="W",
                   help="weight of the physics-informed extrapolation penalties (spec 02 §2.8) on virtual points "
                        "outside the map, compressor families only (default 0: the plain fit)")
    p.add_argument("--bands", action="store_true",
                   help="90 %% prediction bands (delta method / ensemble plus a discrepancy learnt from "
                        "leave-one-line-out refits, one refit per speed line): shaded in fit.png, summarised in "
                        "params.json and the report (compressor Model II fits)")
    p.set_defaults(handler=run)


def _tolist(tree):
    if isinstance(tree, dict):
        return {k: _tolist(v) for k, v in tree.items()}
    a = np.asarray(tree, float)
    return [_finite(x) for x in a.ravel()] if a.ndim else _finite(float(a))


def _finite(x: float):
    return float(x) if np.isfinite(x) else None


def _nulls(tree):
    """``tree`` (as from :func:`_tolist`) with every value replaced by ``None`` (same names and lengths)."""
    if isinstance(tree, dict):
        return {k: _nulls(v) for k, v in tree.items()}
    return [None] * len(tree) if isinstance(tree, list) else None


def unfitted_efficiency_reason(result) -> str | None:
    """Why the fit has no efficiency parameters (``None`` when it has them): the family does not
    predict efficiency, or the map has no efficiency data."""
    if getattr(result, "has_efficiency", True):
        return None
    if not getattr(result.family, "predicts_efficiency", True):
        return "the family does not predict efficiency"
    return "the map has no efficiency"


def result_object(result, metrics: list[dict]) -> dict:
    """The ``--json`` object (see module docstring). Efficiency parameters the fit did not determine
    (a map without efficiency data, or a family without an efficiency model) are ``null``, and so are
    their standard errors."""
    params = _tolist(result.params)
    std = _tolist(result.param_std) if getattr(result, "param_std", None) is not None else {}
    fitted = unfitted_efficiency_reason(result) is None
    if not fitted:
        if "eff" in params:
            params["eff"] = _nulls(params["eff"])
        if "eff" in std:
            std["eff"] = _nulls(std["eff"])
    params["std"] = std
    return {"family": result.family.name, "direction": result.direction, "converged": bool(result.converged),
            "params": params,
            "metrics": [{k: mt[k] for k in METRIC_KEYS} for mt in metrics]}


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.6g}"


#: parameter arrays longer than this are summarised in the text report in one row (the values: --json)
REPORT_MAX_VALUES = 12


def _flat(tree, prefix: str = ""):
    """``(dotted name, value or list)`` for every leaf of a nested parameter dict (``flow.trend.canova.k1``)."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _flat(v, f"{prefix}.{k}" if prefix else str(k))
    else:
        yield prefix, tree


def _lookup(tree, name: str):
    for k in name.split("."):
        if not isinstance(tree, dict) or k not in tree:
            return None
        tree = tree[k]
    return tree


def parameter_rows(result) -> list[tuple[str, str, str]]:
    """``(parameter, value, std)`` rows of the text report: every leaf of the (nested) parameter dict;
    arrays of more than :data:`REPORT_MAX_VALUES` values (e.g. the stored points of a data-driven family)
    as one row with their count and range; efficiency parameters the fit did not determine as one row
    ``eff.*  not fitted (the map has no efficiency)``."""
    params = _tolist(result.params)
    std = _tolist(result.param_std) if getattr(result, "param_std", None) is not None else {}
    why = unfitted_efficiency_reason(result)
    rows = []
    for name, val in _flat(params):
        if why is not None and name.split(".")[0] == "eff":
            continue
        sd = _lookup(std, name)
        if isinstance(val, list) and len(val) > REPORT_MAX_VALUES:
            fin = [v for v in val if v is not None]
            rng = f"{min(fin):.6g} .. {max(fin):.6g}" if fin else "no finite value"
            rows.append((name, f"{len(val)} values, {rng}", "-"))
            continue
        vals = val if isinstance(val, list) else [val]
        if not isinstance(sd, list) or len(sd) != len(vals):
            sd = [None if isinstance(sd, (list, dict)) else sd] * len(vals)
        sds = sd
        for i, (v, s) in enumerate(zip(vals, sds)):
            label = name + (f"[{i}]" if isinstance(val, list) else "")
            rows.append((label, _fmt(v), _fmt(s)))
    if why is not None and "eff" in params:
        rows.append(("eff.*", f"not fitted ({why})", "-"))
    return rows


def format_report(result, metrics: list[dict], path) -> str:
    out = [f"map        {path}" + (f" ({result.map_name})" if result.map_name else ""),
           f"family     {result.family.name}",
           f"direction  Model {result.direction}",
           f"converged  {'yes' if result.converged else 'NO'}", ""]
    rows = parameter_rows(result)
    w = [max(len(r[j]) for r in rows + [("parameter", "value", "std")]) for j in range(3)]
    out.append("  ".join(h.ljust(x) for h, x in zip(("parameter", "value", "std"), w)).rstrip())
    out += ["  ".join((r[0].ljust(w[0]), r[1].rjust(w[1]), r[2].rjust(w[2]))).rstrip() for r in rows]
    out.append("")
    head = ("output", "n", "mean", "std", "rms", "max", "unit")
    table = [head] + [(mt["output"], str(mt["n"]), f"{mt['mean_pct']:+.3f}", f"{mt['std_pct']:.3f}",
                       f"{mt['rms_pct']:.3f}", f"{mt['max_pct']:.3f}",
                       "points" if mt["output"] == "efficiency" else "%") for mt in metrics]
    wd = [max(len(t[j]) for t in table) for j in range(len(head))]
    out.append("in-map errors (relative % for pressure ratio / flow, percentage points for efficiency):")
    out += ["  " + "  ".join(c.ljust(x) if j in (0, 6) else c.rjust(x) for j, (c, x) in enumerate(zip(t, wd)))
            for t in table]
    if result.notes:
        out.append("")
        out.append("notes:")
        out += [f"  - {n}" for n in result.notes]
    return "\n".join(out)


def metrics_csv(metrics: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(METRIC_KEYS), lineterminator="\n")
    w.writeheader()
    for mt in metrics:
        w.writerow({k: mt[k] for k in METRIC_KEYS})
    return buf.getvalue()


def fit_figure(result, m, bands=None):
    """The map with the fitted lines: compressor — pressure ratio vs flow per speed line, plus two
    extrapolated lines below the lowest mapped speed (a Model-I-only family: its flow over each line's
    measured pressure ratios, no extrapolated lines); turbine — flow vs expansion ratio per speed line.
    ``bands`` (:class:`jturbo.compressor.bands.Bands`): the prediction bands shaded along the fitted and
    extrapolated lines."""
    import matplotlib

    matplotlib.use("Agg")
    from jturbo.plot import plot_compressor_map, plot_speed_lines, plot_turbine_map

    unit = m.meta.speed_unit
    if m.kind == "turbine":
        ax, _ = plot_turbine_map(m)
        fitted = []
        vanes = m.line_vanes
        for i, s in enumerate(m.line_speeds):
            r = np.asarray(m.ratio)[m.line_points(i)]
            ln = result.speed_line(float(s), float(vanes[i]), beta_min=float(r.min()), beta_max=float(r.max()))
            fitted.append((float(s), ln["expansion_ratio"], ln["mass_flow"]))
        plot_speed_lines(ax, fitted, unit=unit, label=False, style={"color": "0.1", "linewidth": 0.9})
    elif "II" not in getattr(result.family, "directions", ("II",)):
        # a Model-I-only family (e.g. mlp_model1): flow from pressure ratio over each line's measured range
        ax = plot_compressor_map(m, efficiency_contours=m.efficiency is not None)
        fitted = []
        for i, s in enumerate(m.line_speeds):
            r = np.asarray(m.pressure_ratio)[m.line_points(i)]
            pr = np.linspace(float(r.min()), float(r.max()), 80)
            fitted.append((float(s), result.predict_mass_flow(np.full_like(pr, float(s)), pr), pr))
        plot_speed_lines(ax, fitted, unit=unit, label=False)
        _one_entry_per_kind(ax, [_fit_handle(result)])
    else:
        ax = plot_compressor_map(m, efficiency_contours=m.efficiency is not None)
        fitted = []
        for i, s in enumerate(m.line_speeds):
            qmax = float(np.max(np.asarray(m.mass_flow)[m.line_points(i)]))
            ln = result.speed_line(float(s), n=80, flow_max=1.1 * qmax)
            fitted.append((float(s), ln["mass_flow"], ln["pressure_ratio"]))
        plot_speed_lines(ax, fitted, unit=unit, label=False)
        low = float(np.min(m.line_speeds))
        qmax = float(np.max(m.mass_flow))
        extra = []
        for f in (0.5, 0.25):
            ln = result.speed_line(f * low, n=80, flow_max=qmax)
            extra.append((f * low, ln["mass_flow"], ln["pressure_ratio"]))
        extra_lines = plot_speed_lines(ax, extra, unit=unit, extrapolated=True)
        band_handles = []
        if bands is not None:
            from jturbo.plot import shade_bands

            shaded = []
            for s, q, _ in fitted + extra:
                lo, _, hi = bands.pressure_ratio(np.full_like(q, s), q)
                shaded.append((q, lo, hi))
            h = shade_bands(ax, shaded, label=f"{round(100 * bands.level)} % prediction band")
            band_handles = [h] if h is not None else []
        _one_entry_per_kind(ax, [_fit_handle(result)] + extra_lines + band_handles)
    ax.set_title(f"{ax.get_title()}\n{result.family.name} fit (Model {result.direction})", fontsize=9)
    return ax.figure


def _fit_handle(result):
    """Legend entry of the fitted speed lines (the style :func:`jturbo.plot.plot_speed_lines` draws them in)."""
    from matplotlib.lines import Line2D

    from jturbo.plot import CURVE_STYLE

    return Line2D([], [], **{k: v for k, v in CURVE_STYLE.items() if k != "zorder"},
                  label=f"{result.family.name} fit at the mapped speeds")


def _one_entry_per_kind(ax, extra: list) -> None:
    """The legend of :func:`jturbo.plot.plot_compressor_map` (one entry per kind of artist: measured
    points, islands, peak, surge and choke lines) plus ``extra`` — not one entry per measured line."""
    legend = ax.get_legend()
    handles = list(getattr(legend, "legend_handles", None) or getattr(legend, "legendHandles", [])) if legend else []
    ax.legend(handles=handles + list(extra), loc="upper left", fontsize=6.5, framealpha=0.9)


def bands_summary(bands) -> dict:
    """Plain data of a :class:`jturbo.compressor.bands.Bands` (``params.json`` / ``--json`` ``"bands"``):
    level, method per output, in-map noise sd and the discrepancy coefficients (below, between, above the
    measured lines; relative pressure ratio / efficiency fraction per unit of speed distance / top speed)."""
    out = {"level": bands.level, "method": dict(bands.method), "noise_sd": {}, "discrepancy": {}}
    for o in bands.method:
        st = bands.state[o]
        out["noise_sd"][o] = float(np.sqrt(float(st["noise2"])))
        out["discrepancy"][o] = dict(zip(("below", "between", "above"), (float(x) for x in np.asarray(st["c"]))))
    return out


def write_out_folder(folder: Path, result, metrics: list[dict], m, obj: dict, bands=None) -> Path:
    """Write params.json, metrics.csv and fit.png into ``folder`` (the temporary folder of
    :func:`jturbo.io.output_folder.output_folder`, which moves it into place)."""
    import matplotlib.pyplot as plt

    folder = Path(folder)
    full = dict(obj, notes=list(result.notes), nominal_scales=list(result.nominal), map=result.map_name)
    (folder / "params.json").write_text(json.dumps(full, indent=2) + "\n")
    (folder / "metrics.csv").write_text(metrics_csv(metrics))
    fig = fit_figure(result, m, bands)
    try:
        fig.savefig(folder / "fit.png", dpi=120)
    finally:
        plt.close(fig)
    return folder


def run(args) -> int:
    from jturbo.api import fit, in_map_metrics
    from jturbo.cli._common import command_line, input_path
    from jturbo.io.output_folder import output_folder

    with contextlib.ExitStack() as stack:
        # the destination is checked (and its temporary folder made) before the map is read and fitted
        tmp = None if args.out is None else stack.enter_context(
            output_folder(Path(args.out), force=args.force, inputs=[input_path(args)], command=command_line()))
        m, path = load(args)
        if not args.json:
            warn_all(m)
        options = {} if args.max_steps is None else {"max_steps": args.max_steps}
        if args.physics_weight != 0.0:
            options["physics_weight"] = args.physics_weight
        result = fit(m, family=args.family, direction=args.direction, **options)
        metrics = in_map_metrics(result, m)
        obj = result_object(result, metrics)
        bands = None
        if args.bands:
            from jturbo.compressor.bands import prediction_bands

            if m.kind != "compressor" or result.direction != "II":
                raise JturboError("fit --bands: prediction bands are stated on pressure ratio: they need a "
                                  f"compressor map fitted in Model II (got a {m.kind} map, Model {result.direction})")
            bands = prediction_bands(result, m, **options)
            obj["bands"] = bands_summary(bands)
        if tmp is not None:
            write_out_folder(tmp, result, metrics, m, obj, bands)
    if args.json:
        print(json.dumps(obj))
    else:
        print(format_report(result, metrics, path))
        if bands is not None:
            b = obj["bands"]
            print(f"prediction bands ({100 * b['level']:g} %): method {b['method']}; in-map noise sd "
                  + ", ".join(f"{k} {v:.3g}" for k, v in b["noise_sd"].items()) + "; discrepancy "
                  + "; ".join(f"{k} " + ", ".join(f"{w} {x:.3g}" for w, x in d.items())
                              for k, d in b["discrepancy"].items()))
    if args.out is not None:
        print(f"wrote {args.out}", file=sys.stderr if args.json else sys.stdout)
    if not result.converged:
        warn(f"the {result.family.name} fit did not converge (see its notes)")
        return EXIT_NOT_CONVERGED
    return 0
