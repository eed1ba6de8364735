"""Import a foreign tabular map (supplier CSV/TXT export, digitised map, Excel sheet) into a typed map.

:func:`import_map` reads a table whose columns hold flow, speed, pressure (or expansion) ratio and
optionally efficiency, in any order, any units of :mod:`jturbo.io.units`, with or without a header,
and returns a validated :class:`~jturbo.maps.CompressorMap` / :class:`~jturbo.maps.TurbineMap` in the
canonical units (corrected flow kg/s, corrected speed rpm or relative), ready for
:func:`jturbo.io.write_map`.

Text files (``.csv``, ``.txt``, ``.dat``, anything not a spreadsheet):

- lines starting with ``#`` and blank lines are skipped;
- the **delimiter** is detected from the data lines (:func:`sniff_delimiter`): tab if the lines hold
  tabs, else ``;`` if they hold semicolons, else ``,`` -- unless every blank-separated token looks
  like a decimal-comma number (``1,25 80,3``), then blanks -- else blanks (any run of spaces);
- a **decimal comma** is detected for ``;``-, tab- and blank-separated files whose number cells look
  like ``d,d`` (``0,1234``); those commas are read as decimal points;
- a first row with any non-numeric cell is the **header**; without one the columns are positional.

Spreadsheets (``.xlsx``, ``.xlsm``, ``.xls``, ``.ods``) are read with :func:`pandas.read_excel`
(openpyxl for ``.xlsx``; the optional ``excel`` extra), sheet ``sheet`` (default the first); a
"line" in messages is the spreadsheet row number.

Columns (``columns=``) are roles: ``flow``, ``speed``, ``pressure_ratio`` (aliases ``pr``, ``ratio``;
for turbines ``expansion_ratio``), ``efficiency`` (``eff``, ``eta``), ``beta``, ``vane_position``,
``T_in`` [K] and ``p_in`` [Pa] (inlet state, for uncorrected data) and ``skip`` (ignore a column).
Given as ``"flow,speed,pressure_ratio"`` they are positional -- unless the file has a header in
which every role is a column name (case-insensitive), then they are matched by name. Given as
``"flow=Mass Flow [lb/min],speed=N,pressure_ratio=PR"`` each role names a header column: exact
(case- and blank-insensitive) or the one column whose name starts with the text.

Conversions (each recorded as a ``# key: value`` note of the map):

- flow to kg/s with :data:`jturbo.io.units.FLOW_UNITS` (1 lb/min = 0.45359237/60 kg/s);
- speed to rpm (``krpm`` x 1000, ``rad/s`` x 60/(2 pi)); ``rel``/``pct`` kept relative;
- ``flow_basis="uncorrected"``: physical flow corrected with spec (1.1)/(1.5),
  ``m_corr = m sqrt(T_in/T_ref) / (p_in/p_ref)``; ``speed_basis="uncorrected"`` with (1.3)/(1.8),
  ``N_corr = N / sqrt(T_in/T_ref)``; both need ``T_ref``/``p_ref`` and the inlet state (the ``T_in``
  / ``p_in`` arguments, or columns of those roles);
- efficiency given in percent (any value > 1.5) is divided by 100.

Speed lines are the groups of :func:`jturbo.maps.group_speed_lines`: speeds sorted, a new line where
the gap to the previous distinct speed exceeds ``speed_rel_tol`` (default 1 %) of the speed. That
absorbs the scatter of digitised maps (80.3, 79.8, 80.1 krpm are one line); ``snap_speeds=True``
replaces each point's speed by its line's mean (the raw speeds are otherwise kept as read).

Every problem raises :class:`~jturbo.errors.MapValidationError` naming the file, the line, the
column (header name, or role and position) and what was expected.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jturbo.errors import MapValidationError
from jturbo.io import units
from jturbo.io._parse import MAP_CLASSES, parse_number
from jturbo.maps import DEFAULT_SPEED_REL_TOL, KINDS, MapMeta, group_speed_lines, validate_map

SPREADSHEET_SUFFIXES = (".xlsx", ".xlsm", ".xls", ".ods")
#: efficiency columns whose maximum exceeds this are taken as percent
PERCENT_THRESHOLD = 1.5
#: role name -> accepted spellings
ROLE_ALIASES = {
    "flow": ("flow", "mass_flow", "w", "wc", "m"),
    "speed": ("speed", "n", "nc"),
    "ratio": ("pressure_ratio", "pr", "ratio", "expansion_ratio", "er", "pi"),
    "efficiency": ("efficiency", "eff", "eta"),
    "beta": ("beta",),
    "vane_position": ("vane_position", "vane"),
    "T_in": ("t_in",),
    "p_in": ("p_in",),
    "skip": ("skip", "-", "_"),
}
REQUIRED = ("flow", "speed", "ratio")
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+(?:[eE][+-]?\d+)?")


def _role(name: str) -> str:
    key = name.strip().lower()
    for role, spellings in ROLE_ALIASES.items():
        if key in spellings:
            return role
    known = ", ".join(s[0] for s in ROLE_ALIASES.values())
    raise MapValidationError(f"unknown column role '{name}' in --columns", expected=f"one of {known}")


@dataclass(frozen=True)
class ColumnSpec:
    """Parsed ``columns=``: ``roles`` in order; ``names`` (same length) the header names, or ``None``
    for positional columns."""

    roles: tuple[str, ...]
    names: tuple[str, ...] | None

    @classmethod
    def parse(cls, columns) -> "ColumnSpec":
        if isinstance(columns, dict):
            items = [(str(k), str(v)) for k, v in columns.items()]
        else:
            parts = [p.strip() for p in (columns.split(",") if isinstance(columns, str) else columns)]
            if not parts or any(not p for p in parts):
                raise MapValidationError(f"--columns {columns!r} has an empty entry",
                                         expected="roles separated by commas, e.g. flow,speed,pressure_ratio")
            named = ["=" in p for p in parts]
            if any(named) and not all(named):
                raise MapValidationError(f"--columns {columns!r} mixes 'role=name' and positional entries",
                                         expected="either all positional (flow,speed,pressure_ratio) or all "
                                                  "named (flow=Mass Flow,speed=N,...)")
            items = [tuple(s.strip() for s in p.split("=", 1)) if "=" in p else (p, None) for p in parts]
        roles = tuple(_role(r) for r, _ in items)
        seen = [r for r in roles if r != "skip"]
        for r in set(seen):
            if seen.count(r) > 1:
                raise MapValidationError(f"--columns names the role '{r}' twice", expected="each role once")
        missing = [r for r in REQUIRED if r not in roles]
        if missing:
            raise MapValidationError("--columns lacks " + ", ".join(missing),
                                     expected="at least flow, speed and pressure_ratio")
        names = tuple(n for _, n in items) if items[0][1] is not None else None
        if names is not None and "skip" in roles:
            raise MapValidationError("'skip' is only for positional --columns",
                                     expected="named columns without skip (unnamed columns are ignored)")
        return cls(roles, names)


# ---- reading the table ----------------------------------------------------------------------------

@dataclass
class Table:
    """Cells of a file: ``header`` (names or ``None``), ``rows`` = [(file line, [cell, ...])]."""

    path: str
    header: list[str] | None
    header_line: int | None
    rows: list[tuple[int, list[str]]]
    delimiter: str
    decimal: str


def _decode(data: bytes, path: str) -> str:
    """UTF-8 (optional byte-order mark), else Windows-1252 (older supplier exports)."""
    if b"\x00" in data:
        raise MapValidationError("the file is binary, not a text table", path=path,
                                 expected="a CSV/TXT text file or an .xlsx spreadsheet")
    for encoding in ("utf-8-sig", "cp1252"):
        try:
            return data.decode(encoding)
        except UnicodeDecodeError:
            continue
    raise MapValidationError("the file is neither UTF-8 nor Windows-1252 text", path=path,
                             expected="a text file")


def sniff_delimiter(lines: list[str]) -> tuple[str, str]:
    """``(delimiter, decimal)`` of data ``lines``: delimiter ``"\\t"``, ``";"``, ``","`` or ``" "``
    (any run of blanks); decimal ``"."`` or ``","`` (see the module docstring for the rules)."""
    sample = lines[:50]
    if not sample:
        return ",", "."
    if all("\t" in s for s in sample):
        delim = "\t"
    elif all(";" in s for s in sample):
        delim = ";"
    elif any("," in s for s in sample):
        tokens = [t for s in sample for t in s.split()]
        ws_comma = all(len(s.split()) >= 2 for s in sample) and all(
            _DECIMAL_COMMA.fullmatch(t) for t in tokens if "," in t)
        delim = " " if ws_comma else ","
    else:
        delim = " "
    decimal = "."
    if delim != ",":
        cells = [c.strip() for s in sample for c in _split(s, delim)]
        if any(_DECIMAL_COMMA.fullmatch(c) for c in cells):
            decimal = ","
    return delim, decimal


def _split(line: str, delim: str) -> list[str]:
    if delim == " ":
        return line.split()
    return [c.strip() for c in next(csv.reader([line], delimiter=delim))]


def _is_number(cell: str, decimal: str) -> bool:
    try:
        parse_number(_decimal_point(cell, decimal))
        return True
    except MapValidationError:
        return False


def _decimal_point(cell: str, decimal: str) -> str:
    return cell.replace(",", ".") if decimal == "," else cell


def read_text_table(path, *, delimiter: str | None = None, decimal: str | None = None) -> Table:
    """Cells of a CSV/TXT table (delimiter and decimal mark detected unless given)."""
    spath = str(path)
    text = _decode(Path(path).read_bytes(), spath)
    numbered = [(no, s.strip()) for no, s in enumerate(text.splitlines(), start=1)]
    numbered = [(no, s) for no, s in numbered if s and not s.startswith("#")]
    if not numbered:
        raise MapValidationError("the file has no data lines", path=spath,
                                 expected="one row per map point (flow, speed, pressure ratio ...)")
    data_lines = [s for _, s in numbered]
    # the header (if any) must not decide the decimal mark: sniff again without it when present
    first_delim, _ = sniff_delimiter(data_lines)
    first_cells = _split(data_lines[0], first_delim)
    has_header = not all(_is_number(c, ",") or _is_number(c, ".") for c in first_cells if c)
    body = data_lines[1:] if has_header else data_lines
    d, dec = sniff_delimiter(body or data_lines)
    delim = delimiter if delimiter is not None else d
    dec = decimal if decimal is not None else dec
    rows = [(no, _strip_trailing(_split(s, delim))) for no, s in numbered]
    header, header_line = None, None
    if has_header:
        header_line, header = rows[0][0], rows[0][1]
        rows = rows[1:]
    if not rows:
        raise MapValidationError("the file has a header but no data rows", path=spath, line=header_line,
                                 expected="one row per map point after the header")
    return Table(spath, header, header_line, rows, delim, dec)


def _strip_trailing(cells: list[str]) -> list[str]:
    while cells and cells[-1] == "":
        cells.pop()
    return cells


def read_sheet_table(path, *, sheet=None) -> Table:
    """Cells of a spreadsheet sheet (``sheet`` name or index; default the first), via pandas."""
    import pandas as pd

    try:
        frame = pd.read_excel(path, sheet_name=0 if sheet is None else sheet, header=None, dtype=object)
    except ImportError as e:
        raise MapValidationError(f"cannot read spreadsheets: {e}", path=str(path),
                                 expected="openpyxl installed (pip install 'jturbo[excel]')") from None
    except ValueError as e:  # e.g. "Worksheet named 'X' not found"
        raise MapValidationError(str(e), path=str(path), expected="an existing sheet name") from None
    label = f"{path}, sheet '{sheet}'" if sheet is not None else str(path)
    rows = []
    for i, rec in enumerate(frame.itertuples(index=False, name=None), start=1):
        cells = ["" if (v is None or (isinstance(v, float) and np.isnan(v))) else
                 (repr(float(v)) if isinstance(v, (int, float, np.integer, np.floating)) and
                  not isinstance(v, bool) else str(v).strip()) for v in rec]
        cells = _strip_trailing(cells)
        if cells and not (len(cells) == 1 and cells[0].startswith("#")):
            rows.append((i, cells))
    if not rows:
        raise MapValidationError("the sheet is empty", path=label, expected="one row per map point")
    header, header_line = None, None
    if not all(_is_number(c, ".") for c in rows[0][1] if c):
        header_line, header = rows[0]
        rows = rows[1:]
    if not rows:
        raise MapValidationError("the sheet has a header but no data rows", path=label, line=header_line,
                                 expected="one row per map point after the header")
    return Table(label, header, header_line, rows, "cell", ".")


def read_table(path, *, sheet=None, delimiter=None, decimal=None) -> Table:
    """:func:`read_sheet_table` for spreadsheet suffixes, else :func:`read_text_table`."""
    if Path(path).suffix.lower() in SPREADSHEET_SUFFIXES:
        return read_sheet_table(path, sheet=sheet)
    if sheet is not None:
        raise MapValidationError("--sheet given for a text file", path=str(path),
                                 expected="--sheet only with .xlsx/.xls/.ods files")
    return read_text_table(path, delimiter=delimiter, decimal=decimal)


# ---- columns -> arrays ---------------------------------------------------------------------------

def _norm(name: str) -> str:
    return " ".join(name.lower().split())


def _find_column(table: Table, wanted: str) -> int:
    header = [_norm(h) for h in table.header]
    w = _norm(wanted)
    if w in header:
        return header.index(w)
    starts = [i for i, h in enumerate(header) if h.startswith(w)]
    if len(starts) == 1:
        return starts[0]
    listed = ", ".join(f"'{h}'" for h in table.header)
    problem = f"no column named '{wanted}'" if not starts else f"'{wanted}' matches several columns"
    raise MapValidationError(problem, path=table.path, line=table.header_line,
                             expected=f"one of the header's columns: {listed}")


def _positions(table: Table, spec: ColumnSpec) -> tuple[dict[str, int], dict[str, str]]:
    """role -> column index, and role -> the column's label for messages."""
    if spec.names is not None:
        if table.header is None:
            raise MapValidationError("--columns names header columns but the file has no header",
                                     path=table.path, line=table.rows[0][0],
                                     expected="positional --columns (flow,speed,pressure_ratio) for a "
                                              "header-less file")
        pos = {r: _find_column(table, n) for r, n in zip(spec.roles, spec.names)}
        return pos, {r: table.header[i] for r, i in pos.items()}
    if table.header is not None:
        header = [_norm(h) for h in table.header]
        by_name = {}
        for r in spec.roles:
            hits = [i for i, h in enumerate(header) if h in ROLE_ALIASES[r]]
            if r != "skip" and len(hits) == 1:
                by_name[r] = hits[0]
        if all(r in by_name for r in spec.roles if r != "skip"):
            return by_name, {r: table.header[i] for r, i in by_name.items()}
        if len(table.header) != len(spec.roles):
            raise MapValidationError(
                f"the header has {len(table.header)} columns but --columns lists {len(spec.roles)} "
                "and does not name them", path=table.path, line=table.header_line,
                expected="one positional role per column (use 'skip' for a column to ignore), or "
                         "role=name pairs: " + ",".join(f"ROLE={h}" for h in table.header[:3]) + ",...")
    pos = {r: i for i, r in enumerate(spec.roles) if r != "skip"}
    labels = {}
    for r, i in pos.items():
        name = table.header[i] if table.header is not None else None
        labels[r] = f"{name}" if name else f"{i + 1} ({r})"
    return pos, labels


def _column_values(table: Table, pos: dict[str, int], labels: dict[str, str],
                   n_expected: int | None) -> tuple[dict[str, np.ndarray], list[int]]:
    out = {r: np.empty(len(table.rows)) for r in pos}
    lines = []
    width = max(pos.values()) + 1
    for k, (line, cells) in enumerate(table.rows):
        lines.append(line)
        if n_expected is not None and len(cells) > n_expected:
            raise MapValidationError(
                f"row has {len(cells)} fields but {'the header has' if table.header else '--columns lists'}"
                f" {n_expected} columns", path=table.path, line=line,
                expected=f"{n_expected} fields per row" + ("" if table.header else
                                                           " (use 'skip' in --columns for extra columns)"))
        if len(cells) < width:
            missing = [r for r, i in pos.items() if i >= len(cells)]
            r = min(missing, key=lambda x: pos[x])
            raise MapValidationError(f"row has {len(cells)} field(s): value missing", path=table.path,
                                     line=line, column=labels[r],
                                     expected=f"at least {width} fields per row")
        for r, i in pos.items():
            cell = cells[i]
            try:
                out[r][k] = parse_number(_decimal_point(cell, table.decimal))
            except MapValidationError as e:
                problem = e.problem if cell else "empty cell"
                raise MapValidationError(problem, path=table.path, line=line, column=labels[r],
                                         expected="a number" + (" with a decimal comma" if
                                                                table.decimal == "," else "")) from None
    return out, lines


# ---- the import -----------------------------------------------------------------------------------

def _fmt_factor(f: float) -> str:
    return repr(float(f))


def import_map(path, *, columns, flow_unit: str, speed_unit: str, kind: str = "compressor",
               flow_basis: str = "corrected", speed_basis: str = "corrected",
               T_ref: float | None = None, p_ref: float | None = None,
               T_in: float | None = None, p_in: float | None = None,
               sheet=None, delimiter: str | None = None, decimal: str | None = None,
               speed_rel_tol: float = DEFAULT_SPEED_REL_TOL, snap_speeds: bool = False,
               name: str | None = None, source: str | None = None):
    """Read the tabular map ``path`` and return it as a validated canonical map (module docstring).

    Args:
        path: ``.csv``/``.txt``/... text table or ``.xlsx``/``.xls``/``.ods`` spreadsheet.
        columns: roles, positional (``"flow,speed,pressure_ratio,efficiency"``) or naming header
            columns (``"flow=Mass Flow [lb/min],speed=N,pressure_ratio=PR"``); a list or dict also works.
        flow_unit: one of :data:`jturbo.io.units.FLOW_UNITS` (``"lb/min"``, ``"kg/s"``, ...); for
            turbines also ``"as_given"`` (mass flow, unit unknown) or ``"parameter_as_given"``.
        speed_unit: ``"rpm"``, ``"krpm"``, ``"rad/s"``, ``"rev/s"`` or relative ``"rel"``/``"pct"``.
        kind: ``"compressor"`` (default) or ``"turbine"``.
        flow_basis, speed_basis: ``"corrected"`` (default) or ``"uncorrected"`` (then corrected with
            spec (1.1)/(1.3), needing ``T_ref``, ``p_ref`` and ``T_in``/``p_in`` or such columns).
        T_ref, p_ref: reference state of the correction [K], [Pa] (kept in ``MapMeta``).
        T_in, p_in: inlet total state of uncorrected data [K], [Pa], when not given per point.
        sheet: spreadsheet sheet name or 0-based index. delimiter/decimal: override detection.
        speed_rel_tol: speed-line grouping tolerance; snap_speeds: speeds := their line's mean.
        name, source: metadata (default name: the file's stem; source: the file name).

    Returns a :class:`~jturbo.maps.CompressorMap` or :class:`~jturbo.maps.TurbineMap`.
    Raises :class:`~jturbo.errors.MapValidationError` (file, line, column, expectation) or
    :class:`~jturbo.io.units.UnitError`.
    """
    if kind not in KINDS:
        raise MapValidationError(f"unknown kind '{kind}'", expected="compressor or turbine")
    for what, basis in (("flow_basis", flow_basis), ("speed_basis", speed_basis)):
        if basis not in ("corrected", "uncorrected"):
            raise MapValidationError(f"unknown {what} '{basis}'", expected="corrected or uncorrected")
    as_given = {"as_given": "mass_flow_as_given", "parameter_as_given": "flow_parameter_as_given"}
    if kind == "turbine" and str(flow_unit).lower() in as_given:
        flow_col, f_factor, f_unit = as_given[str(flow_unit).lower()], 1.0, str(flow_unit).lower()
        if flow_basis == "uncorrected":
            raise MapValidationError("flow_basis 'uncorrected' needs a flow unit of mass",
                                     expected="a flow unit such as kg/s or lb/min")
    else:
        f_unit = units.flow_unit(flow_unit)
        flow_col, f_factor = "mass_flow_corr_kg_s", units.FLOW_UNITS[f_unit]
    speed_col, s_factor = units.speed_target(speed_unit, kind)
    s_unit = units.speed_unit(speed_unit)
    spec = ColumnSpec.parse(columns)
    for r in spec.roles:
        if r == "beta" and kind == "turbine" or r == "vane_position" and kind == "compressor":
            raise MapValidationError(f"column role '{r}' is not part of a {kind} map",
                                     expected="flow, speed, pressure_ratio, efficiency, ...")
    for p in (T_ref, p_ref, T_in, p_in):
        if p is not None and not (np.isfinite(p) and p > 0):
            raise MapValidationError(f"reference/inlet value {p!r}", expected="a positive number (K or Pa)")
    if (T_ref is None) != (p_ref is None):
        raise MapValidationError("only one of T_ref, p_ref given", expected="both (--T-ref K --p-ref Pa) "
                                                                            "or neither")

    table = read_table(path, sheet=sheet, delimiter=delimiter, decimal=decimal)
    pos, labels = _positions(table, spec)
    n_expected = len(table.header) if table.header is not None else (
        len(spec.roles) if spec.names is None else None)
    vals, file_lines = _column_values(table, pos, labels, n_expected)

    notes: list[tuple[str, str]] = [("imported_from", Path(str(path)).name)]
    if table.delimiter != "cell":
        delim_name = {"\t": "tab", " ": "blanks", ";": "semicolon", ",": "comma"}[table.delimiter]
        notes.append(("import_delimiter", delim_name + (", decimal comma" if table.decimal == "," else "")))
    flow = vals["flow"] * f_factor if f_factor != 1.0 else vals["flow"].copy()
    notes.append(("import_flow_unit", f"{f_unit}" + ("" if f_factor == 1.0 else
                                                     f" (x {_fmt_factor(f_factor)} -> kg/s)")))
    speed = vals["speed"] * s_factor if s_factor != 1.0 else vals["speed"].copy()
    notes.append(("import_speed_unit", f"{s_unit}" + ("" if s_factor == 1.0 else
                                                      f" (x {_fmt_factor(s_factor)})")))
    if "uncorrected" in (flow_basis, speed_basis):
        flow, speed = _correct(flow, speed, vals, flow_basis, speed_basis, T_ref, p_ref, T_in, p_in,
                               table, notes)
    eff = vals.get("efficiency")
    if eff is not None and eff.size and np.nanmax(eff) > PERCENT_THRESHOLD:
        eff = eff / 100.0
        notes.append(("import_efficiency", "given in percent, divided by 100"))
    ratio = vals["ratio"]
    line = group_speed_lines(speed, vals.get("vane_position"), speed_rel_tol)
    if snap_speeds:
        means = np.array([speed[line == i].mean() for i in range(int(line.max()) + 1)])
        spread = max(float(np.ptp(speed[line == i]) / means[i]) for i in range(means.size))
        speed = means[line]
        notes.append(("import_speeds", f"snapped to the line means (largest spread {spread:.3g} of the "
                                       "speed)"))

    meta = MapMeta(kind=kind, name=name if name is not None else Path(str(path)).stem,
                   source=source if source is not None else Path(str(path)).name,
                   T_ref_K=None if T_ref is None else float(T_ref),
                   p_ref_Pa=None if p_ref is None else float(p_ref),
                   speed_column=speed_col, flow_column=flow_col, notes=tuple(notes),
                   speed_rel_tol=float(speed_rel_tol))
    cls = MAP_CLASSES[kind]
    fields = {"speed": speed, "mass_flow": flow, "efficiency": eff}
    fields["pressure_ratio" if kind == "compressor" else "expansion_ratio"] = ratio
    if kind == "compressor":
        fields["beta"] = vals.get("beta")
    else:
        fields["vane_position"] = vals.get("vane_position")
    m = cls(**fields, meta=meta)
    validate_map(m, path=table.path, file_lines=file_lines)
    return m


def _correct(flow, speed, vals, flow_basis, speed_basis, T_ref, p_ref, T_in, p_in, table, notes):
    """Spec (1.1)/(1.5) for the flow, (1.3)/(1.8) for the speed, with the inlet state per point."""
    from jturbo.thermo.corrections import corrected_mass_flow, corrected_speed

    if T_ref is None:
        raise MapValidationError("uncorrected data need the reference state", path=table.path,
                                 expected="T_ref and p_ref (--T-ref K --p-ref Pa)")
    n = flow.shape[0]

    def inlet(role, scalar, unit):
        if role in vals:
            return vals[role]
        if scalar is None:
            raise MapValidationError(f"uncorrected data need the inlet {role[0]}", path=table.path,
                                     expected=f"--{role.replace('_', '-')} {unit} or a '{role}' column")
        return np.full(n, float(scalar))

    Tin = inlet("T_in", T_in, "K")
    if flow_basis == "uncorrected":
        pin = inlet("p_in", p_in, "Pa")
        flow = np.asarray(corrected_mass_flow(flow, Tin, pin, T_ref, p_ref))
        notes.append(("import_flow_basis", "uncorrected, corrected with spec (1.1): m sqrt(T_in/T_ref) "
                                           "/ (p_in/p_ref)"))
    if speed_basis == "uncorrected":
        speed = np.asarray(corrected_speed(speed, Tin, T_ref))
        notes.append(("import_speed_basis", "uncorrected, corrected with spec (1.3): N / sqrt(T_in/T_ref)"))
    return flow, speed
