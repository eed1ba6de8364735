"""Write a :class:`~jturbo.lab.compare.Comparison` into a folder: tables, Markdown report, figures.

Files (spec 08 §8.4):

- ``metrics.csv``: the tidy metrics table (:data:`jturbo.lab.compare.METRIC_COLUMNS`), one row per
  family x protocol x output; ``*_pct`` columns in % (pressure ratio, flow: relative error; orthogonal
  distance: % of the map's normalised extent) or percentage points (efficiency).
- ``sanity.csv``: family, check, value, passed, status (``ok``, ``violated``, ``degenerate``, ``failed``,
  ``not_applicable``: :func:`jturbo.lab.compare.sanity_status`), message.
- ``residuals.csv``: every judged point's error (family, protocol, fold, point, line, speed, flow, ratio,
  output, error).
- ``comparison.json``: what ``jturbo compare --json`` prints.
- ``report.md``: ranking table and rule (with a note on families whose flow-law results are identical),
  failures and degenerate results, protocols, per-family summary (metrics, sanity,
  fit mode and time, the family's notes), settings, software versions and data provenance.
- PNG figures (:mod:`jturbo.lab.figures`), linked from the report.

:func:`write_report` writes into an existing folder (every file atomically); the CLI gives it a fresh
temporary folder and renames that into place.
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from jturbo.io.atomic import atomic_output, atomic_write_text
from jturbo.lab import judge
from jturbo.lab.comparison import METRIC_COLUMNS, SANITY_COLUMNS, Comparison, identical_flow_laws
from jturbo.lab.protocols import DESCRIPTIONS

SOFTWARE = ("jax", "jaxlib", "numpy", "scipy", "pandas", "matplotlib", "optax", "equinox", "optimistix")
OUTPUT_TITLES = {"pressure_ratio": "pressure ratio (rel. %)", "mass_flow": "flow (rel. %)",
                 "orthogonal_distance": "orth. distance (% extent)", "efficiency": "efficiency (points)"}


def software_versions() -> dict[str, str]:
    """Versions of Python, jturbo and the numerical stack (``"not installed"`` where absent)."""
    from importlib.metadata import PackageNotFoundError, version

    import jturbo

    out = {"python": sys.version.split()[0], "platform": platform.platform(), "jturbo": jturbo.__version__}
    for name in SOFTWARE:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    try:
        import jax

        out["jax backend"] = f"{jax.default_backend()} ({jax.device_count()} device(s))"
    except Exception:  # the report still gets written
        pass
    return out


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not np.isfinite(v):
            return "–"
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 10.0 ** -digits):
            return f"{v:.2e}"
        return f"{v:.{digits}f}"
    text = str(v).replace("|", "\\|").replace("\n", " ")
    return text


def _g(v) -> str:
    return "not stated" if v is None else f"{float(v):g}"


def markdown_table(df: pd.DataFrame, digits: int = 3) -> str:
    """A GitHub-flavoured Markdown table of ``df`` (numbers to ``digits`` decimals, NaN as "–")."""
    if df is None or len(df.columns) == 0:
        return "_(empty)_\n"
    head = "| " + " | ".join(str(c) for c in df.columns) + " |"
    sep = "| " + " | ".join("---" for _ in df.columns) + " |"
    body = ["| " + " | ".join(_fmt(v, digits) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, sep, *body]) + "\n"


def _ranking_section(c: Comparison) -> str:
    rk = c.ranking()
    lines = ["## Ranking", ""]
    if len(rk) == 0:
        return "\n".join(lines + ["_(no families)_", ""])
    lines.append(markdown_table(rk.drop(columns=["reason"], errors="ignore"), 2))
    flagged = rk[rk.status != "ok"] if "reason" in rk.columns else rk.iloc[0:0]
    for r in flagged.itertuples(index=False):
        lines.append(f"- **{r.family}** ({r.status}): {_fmt(r.reason)}")
    if len(flagged):
        lines.append("")
    lines += [
        "Rule: `ok` families first, then `degenerate` ones (a protocol result or physics-grid check is "
        f"degenerate: a prediction out of physical bounds, at a singularity, a folded line, or an RMS error above "
        f"{judge.DEGENERATE_RMS_PCT:g} %; see Failures and degenerate results), then those whose fits or "
        "predictions failed (FAILED); each group ordered by `score`, the mean over the extrapolation protocols "
        "(drop_lowest, drop_two_lowest, drop_highest, loso) of the RMS orthogonal distance from the measured "
        "points to the predicted speed lines, in % of the map's normalised extent (fair to Model I and Model II "
        "families alike; spec 08 §8.2; degenerate results keep their finite numbers in it); ties by the in-map "
        "RMS distance (`in_map dist`). Families that do not apply (`not_applicable`, e.g. a Model II-only "
        "family when Model I is asked for) are listed last without a rank. `<protocol> err`: RMS "
        "pressure-ratio error in % (flow error for Model I fits and turbines); `<protocol> eff`: RMS efficiency "
        "error in percentage points; `sanity`: physics-grid checks passed / run.",
        "",
    ]
    same = identical_flow_laws(c)
    if same:
        lines += ["Identical numbers: " + "; ".join(same), ""]
    winners = []
    mt = c.metrics[c.metrics.status == "ok"]
    for p in c.protocols:
        for o in judge.OUTPUTS:
            sel = mt[(mt.protocol == p) & (mt.output == o)]
            if len(sel):
                best = sel.loc[sel.rms_pct.idxmin()]
                winners.append({"protocol": p, "output": o, "best family": best.family, "RMS": best.rms_pct,
                                "mean": best.mean_pct, "std": best.std_pct})
    if winners:
        lines += ["Best family per protocol and output (lowest RMS):", "", markdown_table(pd.DataFrame(winners), 3)]
    return "\n".join(lines)


def degenerate_results(c: Comparison) -> list[dict]:
    """Every degenerate protocol result and physics-grid check: ``{"family", "protocol", "what", "message"}``."""
    out = [{"family": r.family, "protocol": r.protocol, "what": r.output, "message": r.message}
           for r in c.metrics[c.metrics.status == "degenerate"].itertuples(index=False)]
    if "status" in c.sanity.columns:
        out += [{"family": r.family, "protocol": "physics", "what": r.check, "message": r.message}
                for r in c.sanity[c.sanity.status == "degenerate"].itertuples(index=False)]
    return out


def _failures_section(c: Comparison) -> str:
    lines = ["## Failures and degenerate results", ""]
    degenerate = degenerate_results(c)
    if not c.failures and not degenerate:
        return "\n".join(lines + ["None: no fit raised or ended with NaN/inf parameters, every prediction on "
                                  "the judged points and on the physics grid is finite, and no result is "
                                  f"degenerate (out of bounds, singular, folded, or an RMS error above "
                                  f"{judge.DEGENERATE_RMS_PCT:g} %; convergence per fit: `converged` in metrics.csv).",
                                  ""])
    if c.failures:
        lines.append("**The following failed** (a NaN/inf prediction or a fit that raised counts as a failure):")
        lines.append("")
        for f in c.failures:
            lines.append(f"- **{f['family']}** / {f['protocol']} / {f['what']}: {f['message']}")
        lines.append("")
    else:
        lines += ["Failed: none (no fit raised, no NaN/inf prediction).", ""]
    if degenerate:
        lines.append(f"**Degenerate results** (status `degenerate`: not usable predictions, whatever their error "
                     f"statistics; the checks: a prediction out of physical bounds (pressure ratio <= 0 or > "
                     f"{judge.BOUND_FACTOR:g} x the largest mapped, flow < 0 or > {judge.BOUND_FACTOR:g} x the "
                     f"largest mapped, efficiency outside (0, 1)), a singularity (the model's pole) inside the "
                     f"judged range, a Model I line that folds back, or an RMS error above "
                     f"{judge.DEGENERATE_RMS_PCT:g} % — a prediction off by more than the measured value itself):")
        lines.append("")
        for f in degenerate:
            lines.append(f"- **{f['family']}** / {f['protocol']} / {f['what']}: {f['message']}")
        lines.append("")
    return "\n".join(lines)


def _protocols_section(c: Comparison) -> str:
    rows = []
    for p, pl in c.plans.items():
        held = sorted({i for s in pl.splits for i in s.held_out})
        from jturbo.plot import speed_label

        speeds = c.map.line_speeds
        rows.append({"protocol": p, "applicable": pl.applicable, "fits": len(pl.splits),
                     "judged lines": ", ".join(f"{i} ({speed_label(speeds[i], c.map.meta.speed_unit)})"
                                               for i in held) if held and p != "loso" else
                     ("each in turn" if p == "loso" and pl.applicable else "all" if p == "in_map" else
                      "grid" if p == "physics" else "–"),
                     "what it measures": DESCRIPTIONS[p] if pl.applicable else f"not applicable: {pl.reason}"})
    out = ["## Protocols", "", markdown_table(pd.DataFrame(rows))]
    g = c.plans.get("physics")
    if g is not None and g.grid is not None:
        gr = g.grid
        out.append(f"Physics grid: {gr.speeds.size} speeds from {gr.speeds.min():.6g} to {gr.speeds.max():.6g} "
                   f"(map speed unit; {gr.speed_fraction:.0%} of the lowest mapped speed {gr.lowest_mapped_speed:.6g} "
                   f"up to the top speed), {gr.flow_fractions.size} flows per line from 0 to the end of the fitted "
                   f"line (capped at {gr.flow_cap:.4g}).\n")
    return "\n".join(out)


def _family_section(c: Comparison, name: str, figures: dict[str, str]) -> str:
    run = c.runs[name]
    mt = c.metrics[c.metrics.family == name]
    lines = [f"### {name}", ""]
    desc = run.family.description if run.family is not None else ""
    if desc:
        lines += [desc, ""]
    t = c.timings["families"].get(name, {})
    conv = mt.converged.dropna()
    lines.append(f"- fitted direction: Model {run.direction or '–'}; fits: {t.get('mode', run.mode)}; "
                 f"fit time {t.get('fit_s', float('nan')):.2f} s, judging {t.get('judge_s', float('nan')):.2f} s; "
                 f"all fits converged: {_fmt(bool(conv.astype(bool).all()) if len(conv) else None)}")
    if run.error:
        lines.append(f"- **error**: {run.error}")
    lines.append("")
    ok = mt[mt.status != "not_applicable"]
    if len(ok):
        t = ok.pivot_table(index="protocol", columns="output", values="rms_pct", aggfunc="first", sort=False)
        tbl = pd.DataFrame({"protocol": t.index})
        for o in judge.OUTPUTS:
            if o in t.columns:
                sub = ok[ok.output == o].set_index("protocol")
                tbl[OUTPUT_TITLES[o] + " mean/std/RMS/max"] = [
                    (" / ".join(_fmt(sub.loc[p, k], 2) for k in ("mean_pct", "std_pct", "rms_pct", "max_pct"))
                     + {"ok": "", "degenerate": " DEGENERATE"}.get(sub.loc[p, "status"], " FAILED"))
                    if p in sub.index else "–"
                    for p in tbl.protocol]
        tbl["n"] = [int(ok[(ok.protocol == p)].n.max()) for p in tbl.protocol]
        lines += [markdown_table(tbl)]
    na = mt[mt.status == "not_applicable"][["protocol", "output", "message"]].drop_duplicates("message")
    for r in na.itertuples(index=False):
        lines.append(f"- not applicable: {r.output} ({r.protocol}…): {r.message}")
    s = c.sanity[c.sanity.family == name]
    if len(s):
        lines += ["", "Sanity (physics grid):", "",
                  markdown_table(s[[k for k in ("check", "value", "passed", "status", "message") if k in s.columns]])]
    if run.notes:
        lines += ["Notes from the fits:", ""] + [f"- {n}" for n in run.notes[:12]]
        if len(run.notes) > 12:
            lines.append(f"- … and {len(run.notes) - 12} more")
        lines.append("")
    fig = figures.get(name)
    if fig:
        lines += [f"![{name}]({fig})", ""]
    return "\n".join(lines)


def _bands_section(c: Comparison) -> str:
    """The prediction-band calibration (:mod:`jturbo.lab.calibration`): what the numbers mean, one table."""
    mt = c.metrics
    rows = mt[mt.output.isin(["coverage_90", "band_width", "interval_score", "efficiency_coverage_90"])
              & (mt.status == "ok")]
    lines = ["## Prediction bands (calibration)", ""]
    settings = c.settings
    lines.append(f"- ranking ordered by: `{settings.get('rank_by', 'score')}`; physics weight of every fit: "
                 f"{float(settings.get('physics_weight', 0.0)):g}"
                 + (" (the plain fits)" if not settings.get("physics_weight") else " (penalties of spec 02 §2.8)"))
    if not settings.get("bands", True):
        return "\n".join(lines + ["- bands were not judged (`--no-bands`)", ""])
    lines += [
        "- Every fold fit's 90 % prediction band (`jturbo.compressor.bands`: the delta method through the fitted "
        "parameters' covariance for grey boxes, the in-map noise, and a model-discrepancy term that grows with "
        "the distance from the measured speed lines, learnt from the `loso` residuals of the lines that fold "
        "did not hold out) is judged on the fold's held-out points.",
        "- `coverage_90`: fraction of held-out points inside their band (0.90 when calibrated; lower: the band "
        "is over-confident, higher: too wide). `band_width`: mean full width [% of the measured pressure "
        "ratio] (sharpness). `interval_score`: mean interval score (Gneiting & Raftery 2007) = width + "
        "(2/0.1) x the distance of each miss outside the band [% of Pi]: lowest for a band that is both "
        "calibrated and sharp; `--rank-by interval` ranks by its mean over the extrapolation protocols. "
        "`efficiency_*`: the same for efficiency [points].",
        ""]
    if not len(rows):
        return "\n".join(lines + ["_(no band results)_", ""])
    t = rows.pivot_table(index=["family", "protocol"], columns="output", values="value", aggfunc="first",
                         sort=False).reset_index()
    lines += [markdown_table(t, 3)]
    return "\n".join(lines)


def report_markdown(c: Comparison, *, figures: dict[str, str] | None = None, command: str | None = None,
                    path: str | None = None) -> str:
    """The Markdown report of a comparison (``figures``: family -> PNG file name, plus ``"_all"``,
    ``"_residuals"``, ``"_drop_lowest"``)."""
    figures = figures or {}
    m = c.map
    s = m.summary()
    lines = [f"# Model family comparison — {m.meta.name or m.kind + ' map'}", ""]
    lines += ["## Data", "",
              f"- map: {m.meta.name or '–'}",
              f"- source: {m.meta.source or '–'}",
              f"- file: {path or '–'}",
              f"- kind: {m.kind}; {m.n_lines} speed lines, {m.n_points} points "
              f"(per line: {' '.join(str(n) for n in s['points_per_line'])})",
              f"- speed [{m.meta.speed_column}]: {s['speed_range'][0]:.6g} … {s['speed_range'][1]:.6g}; "
              f"flow [{m.meta.flow_column}]: {s['flow_range'][0]:.4g} … {s['flow_range'][1]:.4g}; "
              f"{s['ratio_name']}: {s['ratio_range'][0]:.4g} … {s['ratio_range'][1]:.4g}",
              f"- reference: T_ref {_g(m.meta.T_ref_K)} K, p_ref {_g(m.meta.p_ref_Pa)} Pa; "
              f"diameter {_g(m.meta.diameter_m)} m",
              ""]
    for w in s["warnings"]:
        lines.append(f"- map warning: {w}")
    lines += ["", _ranking_section(c), _failures_section(c), _protocols_section(c)]
    lines += ["## Error measures", "",
              "- `pressure_ratio`: 100 (Pi_pred(N, m) - Pi)/Pi at the measured speed and flow (Model II) [%].",
              "- `mass_flow`: 100 (m_pred(N, Pi) - m)/m at the measured speed and ratio (Model I; for a family "
              "fitted in Model II this is its inverse) [%].",
              f"- `orthogonal_distance`: signed distance from each point to the predicted speed line at its speed, "
              f"in coordinates normalised by the map's measured spans (flow span {c.settings['normalisation']['flow_span']:.4g}, "
              f"ratio span {c.settings['normalisation']['ratio_span']:.4g}) [% of the map's extent]; + = line above the point.",
              "- `efficiency`: 100 (eta_pred - eta) at points with a measured efficiency > 0 [percentage points].",
              "- mean (signed), std (population), RMS, max |e|, n; `loso` pools every fold's left-out line.", ""]
    lines.append(_bands_section(c))
    lines += ["## Per family", ""]
    for name in c.families:
        lines.append(_family_section(c, name, figures))
    extra = [(k, t) for k, t in (("_all", "All families side by side"), ("_residuals", "Residuals per speed line"),
                                 ("_drop_lowest", "Errors on the lowest speed line when it is left out"))
             if figures.get(k)]
    if extra:
        lines += ["## Figures", ""]
        for k, title in extra:
            lines += [f"### {title}", "", f"![{title}]({figures[k]})", ""]
    lines += ["## Settings", ""]
    st = dict(c.settings)
    for k, v in st.items():
        lines.append(f"- {k}: {v}")
    lines.append(f"- total time: {c.timings.get('total_s', float('nan')):.2f} s")
    if command:
        lines.append(f"- command: `{command}`")
    lines += ["", "## Software", ""]
    for k, v in software_versions().items():
        lines.append(f"- {k}: {v}")
    return "\n".join(lines) + "\n"


def write_csv(df: pd.DataFrame, path, *, overwrite: bool = True) -> Path:
    with atomic_output(path, overwrite=overwrite) as tmp:
        df.to_csv(tmp, index=False, float_format="%.10g")
    return Path(path)


def write_report(c: Comparison, folder, *, figures: bool = True, command: str | None = None,
                 path: str | None = None, dpi: float | None = None, progress=None, executor=None,
                 share_figures: bool = False, drawn=()) -> list[Path]:
    """Write every file of the module docstring into the existing ``folder``; returns the paths.

    ``drawn``: names of figures already drawn into ``folder`` (e.g. by
    :func:`jturbo.lab.parallel.compare_shared`): listed and linked, not drawn again.

    ``executor``: a process pool (:func:`jturbo.lab.parallel.make_executor`) to render the figures in
    parallel; ``share_figures``: this process draws every second figure itself meanwhile
    (:func:`jturbo.lab.parallel.render_figures`); ``progress(name)`` is called after each figure."""
    from jturbo.lab import figures as figs

    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(2, "output folder does not exist", str(folder))
    written = [write_csv(c.metrics[list(METRIC_COLUMNS)], folder / "metrics.csv"),
               write_csv(c.sanity[list(SANITY_COLUMNS)], folder / "sanity.csv"),
               write_csv(c.residuals, folder / "residuals.csv"),
               atomic_write_text(folder / "comparison.json", json.dumps(c.to_json_dict(), indent=1) + "\n",
                                 overwrite=True)]
    fig_names: dict[str, str] = {}
    if figures:
        from jturbo.plot import save_figure

        names = figs.figure_names(c)
        drawn = set(drawn)
        missing = [n for n in drawn if n in names and not (folder / n).is_file()]
        if missing:
            raise FileNotFoundError(2, "figure said to be drawn is not in the folder", str(folder / missing[0]))
        written += [folder / n for n in names if n in drawn]
        todo = [n for n in names if n not in drawn]
        if executor is not None:
            from jturbo.lab.parallel import render_figures

            written += render_figures(c, folder, todo, executor=executor, dpi=dpi or figs.DPI, progress=progress,
                                      share=share_figures)
        else:
            for name in todo:
                written.append(save_figure(figs.figure_by_name(c, name), folder / name, dpi=dpi or figs.DPI,
                                           overwrite=True))
                if progress is not None:
                    progress(name)
        for fam in c.families:
            key = figs.family_figure_name(fam)
            if key in names:
                fig_names[fam] = key
        for k, f in (("_all", "map_all_families.png"), ("_residuals", "residuals.png"),
                     ("_drop_lowest", "drop_lowest_errors.png")):
            if f in names:
                fig_names[k] = f
    written.append(atomic_write_text(folder / "report.md",
                                     report_markdown(c, figures=fig_names, command=command, path=path),
                                     overwrite=True))
    return written
