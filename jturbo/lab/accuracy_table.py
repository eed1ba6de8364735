"""In-map accuracy of model families on a set of maps, as rows and as a Markdown table.

:func:`accuracy_rows` fits every family to every map (Model II unless told otherwise) and records, per
(map, family): whether the fit converged, the relative pressure-ratio (or flow) error statistics in %,
the efficiency error in percentage points (when both the map and the family have efficiency), whether
any prediction on the map's points or along its fitted speed lines is not finite, and which reference
scales were nominal. A family that raises on a map gets a row with its error message.
:func:`markdown_table` formats the rows. Used by ``fits/compressor_greybox_table.py`` (which writes
``docs/compressor_greybox_accuracy.md``) and by the test suite.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jturbo.errors import JturboError


def _finite_lines(result, m) -> bool:
    for s in m.line_speeds:
        hi = float(result.flow_limits(float(s))[1][0])
        if not np.isfinite(hi):
            return False
        line = result.speed_line(float(s), n=40)
        vals = [line["pressure_ratio"]] + ([line["efficiency"]] if line["efficiency"] is not None else [])
        if not all(np.all(np.isfinite(v)) for v in vals):
            return False
    return True


def accuracy_row(m, family: str, direction: str = "II", name: str | None = None) -> dict:
    """One row (see module docstring) for map ``m`` and registry name ``family``."""
    from jturbo.api import fit, in_map_metrics

    row = {"map": name or m.meta.name or "?", "family": family, "direction": direction,
           "n_points": m.n_points, "n_lines": m.n_lines}
    try:
        result = fit(m, family=family, direction=direction)
        metrics = {mt["output"]: mt for mt in in_map_metrics(result, m)}
    except JturboError as e:
        row.update(error=str(e), converged=False, nan=None)
        return row
    ratio = metrics.get("pressure_ratio") or metrics.get("mass_flow")
    eff = metrics.get("efficiency")
    row.update(
        converged=bool(result.converged),
        ratio_output=ratio["output"],
        ratio_mean_pct=ratio["mean_pct"], ratio_rms_pct=ratio["rms_pct"], ratio_max_pct=ratio["max_pct"],
        eff_mean_pts=None if eff is None else eff["mean_pct"],
        eff_rms_pts=None if eff is None else eff["rms_pct"],
        eff_max_pts=None if eff is None else eff["max_pct"],
        nan=not _finite_lines(result, m),
        nominal=list(result.nominal),
        notes=list(result.notes),
        error=None,
    )
    return row


def accuracy_rows(maps, families, direction: str = "II") -> list[dict]:
    """Rows for every (map, family); ``maps`` are map objects or paths."""
    from jturbo.api import load_map

    rows = []
    for mp in maps:
        m = load_map(mp)
        label = Path(mp).stem if isinstance(mp, (str, Path)) else (m.meta.name or "?")
        for fam in families:
            rows.append(accuracy_row(m, fam, direction, name=label))
    return rows


def _f(x, fmt="{:.2f}") -> str:
    return "-" if x is None else fmt.format(x)


def markdown_table(rows: list[dict]) -> str:
    head = ("map", "family", "points", "conv.", "PR mean %", "PR RMS %", "PR max %", "eff mean pts",
            "eff RMS pts", "eff max pts", "NaN", "nominal scales")
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r.get("error"):
            out.append(f"| {r['map']} | {r['family']} | {r['n_points']} | error: {r['error']} |" + " |" * 8)
            continue
        out.append("| " + " | ".join([
            r["map"], r["family"], str(r["n_points"]), "yes" if r["converged"] else "NO",
            _f(r["ratio_mean_pct"], "{:+.2f}"), _f(r["ratio_rms_pct"]), _f(r["ratio_max_pct"]),
            _f(r["eff_mean_pts"], "{:+.2f}"), _f(r["eff_rms_pts"]), _f(r["eff_max_pts"]),
            "YES" if r["nan"] else "no", ", ".join(r["nominal"]) or "-"]) + " |")
    return "\n".join(out)
