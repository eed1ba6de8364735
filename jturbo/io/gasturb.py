"""GasTurb / GSP "beta-line" map text files: read compressor and turbine maps, write compressor maps.

The format (GasTurb "Smooth C"/"Smooth T" export, also read by GSP and GSPy; example files in
``shared/data/maps/gspy_gasturb_format_maps/PROVENANCE.md``)::

    99    Sample Axial compressor map          line 1: map-type code, then the title
    Reynolds: RNI=0.1 f=1 RNI=1 f=1            line 2: Reynolds-number correction (optional)
    Mass Flow                                  a block name, then R*C numbers:
        15.01000   0.00000  0.12500 ... 1.00  the code R.CCC (R rows, CCC columns), then the betas
         0.45000   8.20000  7.60000 ... 4.40  each further row: relative speed, then one value per beta
    Efficiency / Pressure Ratio                the same grid
    Surge Line                                 2.0NN: a row of flows, a row of pressure ratios

A row may be wrapped over several text lines: the reader takes the numbers after a block name as one
stream of R*C values. Compressor files hold the blocks ``Mass Flow``, ``Efficiency`` (optional here),
``Pressure Ratio`` and optionally ``Surge Line``; turbine files ``Min Pressure Ratio``, ``Max Pressure
Ratio`` (one value per speed, code 2.0NN: a row of speeds, a row starting with 0 and the ratios),
``Mass Flow`` and ``Efficiency``. Beta runs 0..1; in compressor maps beta 0 is the choke end and beta
1 the surge end of a speed line (pressure ratio rises with beta in every example file).

Conversion to jturbo maps:

- compressor: speed = the relative corrected speed of the file (``speed_corr_rel``, 1.0 = map design)
  -- or rpm when ``speed_ref_rpm`` is given (speed x speed_ref_rpm) --, flow = the file's flow times
  the factor of ``flow_unit`` (GasTurb maps are in kg/s by convention; the file does not say),
  pressure ratio, efficiency, ``beta``; the surge line becomes the ``surge_line`` note;
- turbine: speed as given (``speed_param_as_given``, relative corrected speed), flow as given
  (``mass_flow_as_given``: GasTurb's corrected turbine flow, map units), expansion ratio from the
  GasTurb convention ``PR = PR_min + beta (PR_max - PR_min)`` at each speed, efficiency.

Writing (:func:`format_gasturb`, compressors only): a map carrying a full beta grid (every speed line
has the same beta values, e.g. one read from a GasTurb or NPSS file) is written as it is. Any other map
first gets beta lines (:func:`beta_grid`): on each speed line, points ordered from the highest flow
(choke, beta 0) to the lowest (surge, beta 1), beta = the normalised arc length along the line in the
plane (flow / flow range of the map, PR / PR range of the map), and flow, PR and efficiency are
interpolated linearly in beta at ``n_beta`` equally spaced betas. Numbers are written with ``repr``,
eight to a line, so reading the text back gives the written grid exactly.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from jturbo.errors import MapValidationError
from jturbo.io import units
from jturbo.io._parse import fmt, parse_number, read_text
from jturbo.io.atomic import atomic_write_text
from jturbo.io.surge import surge_line, with_surge_line
from jturbo.maps import CompressorMap, MapMeta, TurbineMap, validate_map

REYNOLDS_DEFAULT = "Reynolds: RNI=0.1 f=1 RNI=1 f=1"
MAP_TYPE_CODE = "99"
VALUES_PER_LINE = 8
_NUMBER_LINE = re.compile(r"^[\s\d.eE+-]+$")


def _block_role(name: str) -> str | None:
    low = name.lower()
    if "surge" in low:
        return "surge"
    if "pressure" in low and "min" in low:
        return "pr_min"
    if "pressure" in low and "max" in low:
        return "pr_max"
    if "pressure" in low:
        return "pr"
    if "eff" in low:
        return "eff"
    if "flow" in low:
        return "flow"
    return None


def _shape(code: float, *, path, line, block) -> tuple[int, int]:
    rows = int(code)
    cols = int(round((code - rows) * 1000))
    if rows < 2 or cols < 2:
        raise MapValidationError(f"block '{block}' starts with code {code!r}", path=path, line=line,
                                 expected="a code R.CCC (R rows >= 2, CCC columns >= 2), e.g. 15.010")
    return rows, cols


def _blocks(text: str, path):
    """{role: (block name, first line, (R, C) array)} plus the title and the Reynolds line."""
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise MapValidationError("the file is empty or its first line is blank", path=path, line=1,
                                 expected="a first line '99 <title>'")
    first = lines[0].split(None, 1)
    if not re.fullmatch(r"\d+", first[0]):
        raise MapValidationError(f"first line starts with '{first[0]}'", path=path, line=1,
                                 expected="a GasTurb map-type code such as 99, then the title")
    title = first[1].strip() if len(first) > 1 else ""
    reynolds = None
    blocks: dict = {}
    current = None  # [role, name, first line, [(line, token), ...]]
    for no, raw in enumerate(lines[1:], start=2):
        s = raw.strip()
        if not s:
            continue
        if s.lower().startswith("reynolds"):
            reynolds = s
            continue
        if _NUMBER_LINE.match(s):
            if current is None:
                raise MapValidationError("numbers before the first block name", path=path, line=no,
                                         expected="a block name such as 'Mass Flow'")
            current[3].extend((no, t) for t in s.split())
            continue
        role = _block_role(s)
        if role is None:
            raise MapValidationError(f"unknown block '{s}'", path=path, line=no,
                                     expected="Mass Flow, Efficiency, Pressure Ratio, Surge Line, "
                                              "Min/Max Pressure Ratio")
        if role in blocks or (current is not None and current[0] == role):
            raise MapValidationError(f"second '{s}' block", path=path, line=no, expected="each block once")
        if current is not None:
            blocks[current[0]] = _grid(current, path)
        current = [role, s, no, []]
    if current is not None:
        blocks[current[0]] = _grid(current, path)
    return title, reynolds, blocks


def _grid(block, path):
    role, name, line, tokens = block
    if not tokens:
        raise MapValidationError(f"block '{name}' has no numbers", path=path, line=line,
                                 expected="a code R.CCC and R x CCC numbers")
    values = [parse_number(t, path=path, line=no, column=name) for no, t in tokens]
    rows, cols = _shape(values[0], path=path, line=tokens[0][0], block=name)
    if len(values) != rows * cols:
        last = tokens[-1][0]
        raise MapValidationError(f"block '{name}' has {len(values)} numbers", path=path, line=last,
                                 expected=f"{rows} x {cols} = {rows * cols} numbers (code "
                                          f"{tokens[0][1]})")
    return name, line, np.array(values).reshape(rows, cols)


def _axes(blocks, roles, path):
    """Speeds and betas shared by the grid blocks ``roles`` (raises if two blocks disagree)."""
    ref = None
    for r in roles:
        if r not in blocks:
            continue
        name, line, g = blocks[r]
        speeds, betas = g[1:, 0], g[0, 1:]
        if ref is None:
            ref = (name, speeds, betas)
        elif speeds.shape != ref[1].shape or betas.shape != ref[2].shape or not (
                np.array_equal(speeds, ref[1]) and np.array_equal(betas, ref[2])):
            raise MapValidationError(f"block '{name}' has other speeds or betas than block '{ref[0]}'",
                                     path=path, line=line, expected="the same speed and beta grid in "
                                                                    "every block")
    return ref[1], ref[2]


def parse_gasturb(text: str, *, path=None, kind: str | None = None, flow_unit: str = "kg/s",
                  speed_ref_rpm: float | None = None):
    """Parse GasTurb map ``text`` (module docstring) into a :class:`CompressorMap` or :class:`TurbineMap`.

    ``kind`` (optional) must agree with the blocks (Min/Max Pressure Ratio = turbine). ``flow_unit``
    converts compressor flows to kg/s (:mod:`jturbo.io.units`); ``speed_ref_rpm`` turns the relative
    compressor speed into rpm.
    """
    path = None if path is None else str(path)
    title, reynolds, blocks = _blocks(text, path)
    file_kind = "turbine" if ("pr_min" in blocks or "pr_max" in blocks) else "compressor"
    if kind is not None and kind != file_kind:
        raise MapValidationError(f"the file is a {file_kind} map but a {kind} map was requested",
                                 path=path, expected=f"kind '{file_kind}'")
    need = ("flow", "pr") if file_kind == "compressor" else ("flow", "eff", "pr_min", "pr_max")
    for r in need:
        if r not in blocks:
            names = {"flow": "Mass Flow", "pr": "Pressure Ratio", "eff": "Efficiency",
                     "pr_min": "Min Pressure Ratio", "pr_max": "Max Pressure Ratio"}
            raise MapValidationError(f"no '{names[r]}' block", path=path,
                                     expected=f"the blocks of a GasTurb {file_kind} map")
    notes = [("format", "GasTurb beta-line map")]
    if reynolds:
        notes.append(("gasturb_reynolds", reynolds))
    if file_kind == "compressor":
        return _compressor(blocks, title, notes, path, flow_unit, speed_ref_rpm)
    return _turbine(blocks, title, notes, path)


def _compressor(blocks, title, notes, path, flow_unit, speed_ref_rpm):
    speeds, betas = _axes(blocks, ("flow", "eff", "pr"), path)
    n_s, n_b = speeds.size, betas.size
    f = units.flow_factor(flow_unit)
    flow = blocks["flow"][2][1:, 1:] * f if f != 1.0 else blocks["flow"][2][1:, 1:]
    notes.append(("flow_unit", f"{units.flow_unit(flow_unit)} in the file"
                  + (" (GasTurb convention; the file does not state it)" if f == 1.0 else
                     f", converted to kg/s (x {fmt(f)})")))
    if speed_ref_rpm is None:
        speed_col, speed = "speed_corr_rel", np.repeat(speeds, n_b)
        notes.append(("speed", "relative corrected speed (1.0 = map design), as in the GasTurb map"))
    else:
        speed_col, speed = "speed_corr_rpm", np.repeat(speeds, n_b) * float(speed_ref_rpm)
        notes.append(("speed", f"GasTurb relative speed x {fmt(speed_ref_rpm)} rpm"))
    notes.append(("beta", "GasTurb beta line (0 = choke end, 1 = surge end)"))
    meta = MapMeta(kind="compressor", name=title or None, speed_column=speed_col, notes=tuple(notes))
    eff = blocks["eff"][2][1:, 1:].ravel() if "eff" in blocks else None
    m = CompressorMap(speed=speed, mass_flow=flow.ravel(), pressure_ratio=blocks["pr"][2][1:, 1:].ravel(),
                      efficiency=eff, beta=np.tile(betas, n_s), meta=meta)
    if "surge" in blocks:
        name, line, g = blocks["surge"]
        if g.shape[0] != 2:
            raise MapValidationError(f"block '{name}' has {g.shape[0]} rows", path=path, line=line,
                                     expected="2 rows (flows, pressure ratios): code 2.0NN")
        m = with_surge_line(m, g[0, 1:] * f, g[1, 1:])
    validate_map(m, path=path)
    return m


def _turbine(blocks, title, notes, path):
    speeds, betas = _axes(blocks, ("flow", "eff"), path)
    n_b = betas.size
    pr = {}
    for r in ("pr_min", "pr_max"):
        name, line, g = blocks[r]
        if g.shape[0] != 2 or not np.array_equal(g[0, 1:], speeds):
            raise MapValidationError(f"block '{name}' does not list the map's {speeds.size} speeds",
                                     path=path, line=line,
                                     expected="code 2.0NN, a row of the speeds, a row of the ratios")
        pr[r] = g[1, 1:]
    ratio = pr["pr_min"][:, None] + betas[None, :] * (pr["pr_max"] - pr["pr_min"])[:, None]
    notes += [("speed", "relative corrected speed (1.0 = map design), as in the GasTurb map"),
              ("flow_unit", "GasTurb corrected turbine flow, map units as given"),
              ("expansion_ratio", "p_in/p_out = PR_min + beta (PR_max - PR_min) (GasTurb beta lines)")]
    meta = MapMeta(kind="turbine", name=title or None, speed_column="speed_param_as_given",
                   flow_column="mass_flow_as_given", notes=tuple(notes))
    m = TurbineMap(speed=np.repeat(speeds, n_b), mass_flow=blocks["flow"][2][1:, 1:].ravel(),
                   expansion_ratio=ratio.ravel(), efficiency=blocks["eff"][2][1:, 1:].ravel(), meta=meta)
    validate_map(m, path=path)
    return m


def read_gasturb(path, **kwargs):
    """Read a GasTurb map file (see :func:`parse_gasturb` for the keyword arguments)."""
    return parse_gasturb(read_text(path), path=path, **kwargs)


# ---- writing ------------------------------------------------------------------------------------

def _full_grid(m) -> bool:
    if m.beta is None:
        return False
    b0 = np.asarray(m.beta)[m.line_points(0)]
    for idx in m.lines():
        b = np.asarray(m.beta)[idx]
        if b.size != b0.size or not np.array_equal(np.sort(b), np.sort(b0)):
            return False
        if np.ptp(np.asarray(m.speed)[idx]) != 0:
            return False
    return np.unique(b0).size == b0.size


def beta_grid(m, n_beta: int | None = None) -> CompressorMap:
    """``m`` on a full beta grid: itself if it has one, else the construction of the module docstring.

    ``n_beta`` (default: the largest number of points on a line, at least 2) equally spaced betas in
    [0, 1]; a line's speed becomes its mean speed. The result carries ``beta``.
    """
    if m.kind != "compressor":
        raise MapValidationError("only compressor maps can be written as GasTurb maps",
                                 expected="a CompressorMap")
    if _full_grid(m) and n_beta is None:
        return m
    n_beta = int(n_beta or max(2, int(np.max(m.line_sizes))))
    if n_beta < 2:
        raise MapValidationError(f"n_beta = {n_beta}", expected="at least 2 beta lines")
    q_all, pr_all = np.asarray(m.flow), np.asarray(m.ratio)
    q_scale = max(float(np.ptp(q_all)), 1e-300)
    pr_scale = max(float(np.ptp(pr_all)), 1e-300)
    betas = np.linspace(0.0, 1.0, n_beta)
    out = {"speed": [], "mass_flow": [], "pressure_ratio": [], "efficiency": [], "beta": []}
    for i, idx in enumerate(m.lines()):
        idx = idx[::-1]  # highest flow (choke, beta 0) first
        q, pr = q_all[idx], pr_all[idx]
        s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(q) / q_scale, np.diff(pr) / pr_scale))])
        if s[-1] <= 0:
            raise MapValidationError(f"speed line {i + 1} has no extent in flow and pressure ratio",
                                     expected="distinct points along each speed line")
        s = s / s[-1]
        out["speed"].append(np.full(n_beta, float(m.line_speeds[i])))
        out["mass_flow"].append(np.interp(betas, s, q))
        out["pressure_ratio"].append(np.interp(betas, s, pr))
        if m.efficiency is not None:
            out["efficiency"].append(np.interp(betas, s, np.asarray(m.efficiency)[idx]))
        out["beta"].append(betas)
    arrays = {k: (np.concatenate(v) if v else None) for k, v in out.items()}
    notes = tuple(m.meta.notes) + (("beta", "constructed: normalised arc length along each speed line "
                                            "from choke (0) to surge (1)"),)
    return CompressorMap(**arrays, meta=dataclasses.replace(m.meta, notes=notes))


def _row(values) -> list[str]:
    cells = [fmt(v) for v in values]
    return ["  " + "  ".join(cells[k:k + VALUES_PER_LINE]) for k in range(0, len(cells), VALUES_PER_LINE)]


def _block(name: str, first_row, rows) -> list[str]:
    out = [name]
    out += _row(first_row)
    for r in rows:
        out += _row(r)
    return out + [""]


def format_gasturb(m, *, n_beta: int | None = None, speed_ref_rpm: float | None = None) -> str:
    """GasTurb text of compressor map ``m`` (module docstring).

    Relative-speed maps are written as they are; rpm maps need ``speed_ref_rpm`` (the speed written is
    speed / speed_ref_rpm; read back with the same ``speed_ref_rpm``). Flow is written in the map's
    kg/s. The map must have efficiency (GasTurb maps always carry an Efficiency block).
    """
    validate_map(m)
    if m.kind != "compressor":
        raise MapValidationError("only compressor maps can be written as GasTurb maps",
                                 expected="a CompressorMap")
    if m.efficiency is None:
        raise MapValidationError("the map has no efficiency, which a GasTurb map must have",
                                 expected="a map with efficiency")
    if m.meta.speed_column == "speed_corr_rpm":
        if speed_ref_rpm is None:
            raise MapValidationError("GasTurb maps hold relative speeds and this map's speed is in rpm",
                                     expected="speed_ref_rpm= (--speed-ref-rpm), the design speed [rpm]")
        scale = 1.0 / float(speed_ref_rpm)
    elif speed_ref_rpm is not None:
        raise MapValidationError("speed_ref_rpm given for a map with relative speed",
                                 expected="no speed_ref_rpm")
    else:
        scale = 1.0
    g = beta_grid(m, n_beta)
    idx0 = g.line_points(0)
    order0 = np.argsort(np.asarray(g.beta)[idx0], kind="stable")
    betas = np.asarray(g.beta)[idx0][order0]
    # the speed of a grid line is exact (all its points share it); np.mean could round it
    speeds = np.array([np.asarray(g.speed)[idx[0]] for idx in g.lines()]) * scale
    nb, ns = betas.size, speeds.size
    code = ns + 1 + (nb + 1) / 1000.0
    blocks = []
    for name, field in (("Mass Flow", "mass_flow"), ("Efficiency", "efficiency"),
                        ("Pressure Ratio", "pressure_ratio")):
        a = np.asarray(getattr(g, field))
        rows = []
        for i in range(ns):
            idx = g.line_points(i)
            idx = idx[np.argsort(np.asarray(g.beta)[idx], kind="stable")]
            rows.append([speeds[i]] + list(a[idx]))
        blocks += _block(name, [float(f"{code:.3f}")] + list(betas), rows)
    s = surge_line(m)
    if s is not None:
        blocks += _block("Surge Line", [float(f"{2 + (s.shape[0] + 1) / 1000.0:.3f}")] + list(s[:, 0]),
                         [[1.0] + list(s[:, 1])])
    title = (m.meta.name or "jturbo map").replace("\n", " ")
    reynolds = m.meta.note("gasturb_reynolds", REYNOLDS_DEFAULT)
    return "\n".join([f"{MAP_TYPE_CODE} {title}", reynolds] + blocks)


def write_gasturb(m, path, *, overwrite: bool = False, **kwargs):
    """Write ``m`` as a GasTurb map file, atomically (see :func:`format_gasturb`)."""
    return atomic_write_text(path, format_gasturb(m, **kwargs), overwrite=overwrite)
