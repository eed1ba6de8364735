"""The whitespace "SAE" text map format of 1-D engine codes (GT-POWER / WAVE style): read and write.

jturbo reads and writes this dialect (version 1)::

    # jturbo-sae: 1                                   version line (optional when reading; written first)
    # kind: compressor                                 metadata: the same '# key: value' lines as the
    # name: GT35V sample                               canonical format (kind, name, source, T_ref_K,
    # T_ref_K: 298.0                                   p_ref_Pa, impeller_tip_diameter_m /
    # p_ref_Pa: 100000.0                               rotor_inlet_diameter_m, any other key -> notes)
    # columns: speed_corr_rpm mass_flow_corr_kg_s pressure_ratio efficiency
    # speed line 1: speed_corr_rpm = 50415.7143        separator comment (structure only, not kept)
    50415.7143  0.0435  1.3167  0.5839                 one row per point, fields separated by blanks
    50415.7143  0.0599  1.3043  0.6336
                                                       blank line between speed lines
    # speed line 2: speed_corr_rpm = 64198.7143
    ...
    # surge line: mass_flow_corr_kg_s pressure_ratio   optional trailing surge-line block (compressors)
    0.0435  1.3167                                     rows of flow, pressure ratio
    0.0600  1.7000

Rules:

- Lines starting with ``#`` are comments. ``# key: value`` lines are metadata wherever they stand
  (see :mod:`jturbo.io._meta`); a comment without a colon is kept as the note ``("comment", text)``.
  Comments starting with ``speed line`` / ``speed-line`` (any case) only separate speed lines; blank
  lines are ignored. Speed lines are the groups of equal speed (as in every jturbo map), not the blocks.
- Columns. ``# columns:`` names the data columns, in any order, with the canonical names (which carry
  the units: see :mod:`jturbo.io.columns`). Without it, a first non-comment line made only of words is
  the header; otherwise the columns are positional — compressor: speed [rpm, corrected], corrected mass
  flow [kg/s], pressure ratio, and an optional efficiency; turbine: speed [rpm, corrected], corrected
  mass flow [kg/s], expansion ratio p_in/p_out, optional efficiency (note the turbine order: flow
  before ratio, unlike the canonical CSV). Optional ``beta`` (compressor) and ``vane_position``
  (turbine) columns need the ``# columns:`` line.
- Surge line (compressors only). A comment starting with ``surge line`` / ``surge-line`` begins the
  trailing block; every later data row is a (flow, pressure ratio) pair in the map's flow unit. It is
  kept as the note ``surge_line`` (see :mod:`jturbo.io.surge`), which the writer writes back as this
  block. The inline form ``# surge_line: q1 pr1; q2 pr2`` is read too.
- Separators and decimal marks (see :mod:`jturbo.io._delimited`). Fields are separated by blanks or
  tabs only. A data or header line with a ``;``, or with a field holding a ``,`` that is not a number
  with one decimal comma (e.g. ``24.95,55864,1.2065``), is an error naming the separator and the
  line (such a file is a CSV: ``format='canonical'``). Numbers may use decimal commas
  (``50415,7143  0,0435  1,3167``); the mark is decided once per file, numeric metadata must use it
  too, and a file mixing decimal commas and decimal points is an error.
- Writing: points are grouped by speed line (lines in order of first appearance, points of a line in
  file order: :func:`sae_point_order`); for maps already grouped, as all measured maps are, the order is
  unchanged and canonical -> SAE -> canonical gives back an equal map, ``MapMeta`` included. Numbers are
  written with ``repr`` (exact round trip).
"""

from __future__ import annotations

import re

import numpy as np

from jturbo.errors import MapValidationError
from jturbo.io import _delimited
from jturbo.io._meta import COMMENT_KEY, MetaItem, meta_lines, parse_comment, resolve_meta
from jturbo.io._parse import build_map, check_decimal_mark, fmt, looks_numeric, parse_table, read_text
from jturbo.io.atomic import atomic_write_text
from jturbo.io.columns import check_columns, example_header
from jturbo.io.surge import SURGE_KEY, check_surge_points, format_surge_value, parse_surge_value
from jturbo.maps import validate_map

VERSION_KEY = "jturbo-sae"
_SPEED_LINE = re.compile(r"speed[ -]line\b", re.IGNORECASE)
_SURGE_LINE = re.compile(r"surge[ -]line\b", re.IGNORECASE)

#: positional columns when a file names none
DEFAULT_COLUMNS = {
    "compressor": ("speed_corr_rpm", "mass_flow_corr_kg_s", "pressure_ratio", "efficiency"),
    "turbine": ("speed_corr_rpm", "mass_flow_corr_kg_s", "expansion_ratio", "efficiency"),
}


def _body(s: str) -> str:
    return s[1:].strip()


def _check_separator(s: str, fields: list[str], *, path, line):
    """Blank-separated fields only: a ';' or a comma-joined field is an error naming the separator."""
    csv_hint = "a map in a CSV file is read with format='canonical' (--format canonical, or a .csv name)"
    if ";" in s:
        raise MapValidationError(f"fields separated by ';' ('{s[:60]}')", path=path, line=line,
                                 expected="fields separated by blanks in an SAE text map; " + csv_hint)
    joined = next((f for f in fields if "," in f and not _delimited.has_decimal_comma(f)), None)
    if joined is not None:
        raise MapValidationError(f"fields separated by commas ('{joined[:60]}')", path=path, line=line,
                                 expected="fields separated by blanks in an SAE text map (a number may "
                                          "have one decimal comma); " + csv_hint)


def parse_sae(text: str, *, path=None, kind: str | None = None):
    """Parse SAE-format ``text`` into a :class:`CompressorMap` or :class:`TurbineMap`.

    ``path`` only names the file in errors; ``kind`` is required when the text has no ``# kind:`` line.
    """
    path = None if path is None else str(path)
    lines = text.splitlines()
    if not any(s.strip() for s in lines):
        raise MapValidationError("the file is empty", path=path,
                                 expected="'#' header lines and rows of speed, flow, ratio, efficiency")
    items: list[MetaItem] = []
    columns = None  # (line, names)
    rows: list[tuple[int, list[str]]] = []
    surge_marker = None
    surge_rows: list[tuple[int, list[str]]] = []
    for no, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            body = _body(s)
            if _SPEED_LINE.match(body):
                continue
            if _SURGE_LINE.match(body):
                if surge_marker is not None:
                    raise MapValidationError(
                        f"second surge-line block (the first starts at line {surge_marker})",
                        path=path, line=no, expected="one surge-line block")
                surge_marker = no
                continue
            kv = parse_comment(s)
            if kv is None:
                continue
            if kv[0].lower() == "columns":
                if columns is not None:
                    raise MapValidationError(f"second '# columns:' line (the first is line {columns[0]})",
                                             path=path, line=no, expected="one '# columns:' line")
                if rows or surge_marker is not None:
                    raise MapValidationError("'# columns:' line after the data rows", path=path, line=no,
                                             expected="the '# columns:' line before the first data row")
                if "," in kv[1] or ";" in kv[1]:
                    raise MapValidationError("'# columns:' names separated by ',' or ';'", path=path, line=no,
                                             expected="column names separated by blanks, e.g. "
                                                      + example_header(kind or "compressor", " "))
                columns = (no, kv[1].split())
                continue
            items.append(MetaItem(no, *kv))
            continue
        fields = s.split()
        _check_separator(s, fields, path=path, line=no)
        if surge_marker is not None:
            surge_rows.append((no, fields))
        elif columns is None and not rows and not any(looks_numeric(f) for f in fields):
            columns = (no, fields)
        else:
            rows.append((no, fields))

    names_for_marks = [] if columns is None else columns[1]
    decimal = check_decimal_mark(rows + surge_rows, names_for_marks, None, path=path)

    def metadata(kind):
        return resolve_meta(items, path=path, kind=kind, version_key=VERSION_KEY,
                            foreign_version_keys={"jturbo-map": "canonical"}, decimal=decimal)

    kind, meta_kwargs = metadata(kind)  # the kind decides which columns are valid
    if columns is not None:
        col_line, names = columns
        if not names:
            raise MapValidationError("'# columns:' line names no columns", path=path, line=col_line,
                                     expected="column names, e.g. " + example_header(kind, " "))
        check_columns(names, kind, path=path, line=col_line)
    if not rows:
        where = {} if columns is None else {"line": columns[0]}
        raise MapValidationError("the file has no data rows", path=path, **where,
                                 expected="one row per measured point (speed, flow, ratio, efficiency)")
    if columns is None:
        first_line, first = rows[0]
        n = len(first)
        if n not in (3, 4):
            raise MapValidationError(
                f"first data row has {n} field(s) and the file names no columns", path=path, line=first_line,
                row=1, expected="3 or 4 fields (speed, flow, ratio[, efficiency]) or a '# columns:' line")
        names = list(DEFAULT_COLUMNS[kind][:n])
    table = parse_table(rows, names, path=path, decimal=decimal)

    if surge_marker is not None:
        if kind != "compressor":
            raise MapValidationError("a surge-line block in a turbine map", path=path, line=surge_marker,
                                     expected="surge lines only in compressor maps")
        if not surge_rows:
            raise MapValidationError("the surge-line block has no rows", path=path, line=surge_marker,
                                     expected="rows of flow, pressure ratio after the '# surge line' comment")
        _, flow_col = check_columns(names, kind, path=path)
        pts = parse_table(surge_rows, [flow_col, "pressure_ratio"], path=path, row_name="surge-line row",
                          hint=" (surge-line rows are flow, pressure ratio)", decimal=decimal)
        check_surge_points(pts, path=path, lines=[no for no, _ in surge_rows], flow_column=flow_col)
        items.append(MetaItem(surge_marker, SURGE_KEY, format_surge_value(pts)))
        kind, meta_kwargs = metadata(kind)
    return build_map(kind, names, table, meta_kwargs, path=path, file_lines=[no for no, _ in rows])


def sae_point_order(m) -> np.ndarray:
    """Point order of the SAE writer: speed lines in order of first appearance, file order inside."""
    line = np.asarray(m.line)
    _, first = np.unique(line, return_index=True)
    rank = np.empty(m.n_lines, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(m.n_lines)
    return np.argsort(rank[line], kind="stable")


def _note_ok(key: str, value: str):
    text = value if key == COMMENT_KEY else key
    if _SPEED_LINE.match(text) or _SURGE_LINE.match(text):
        raise MapValidationError(f"note {key!r}: {value!r} would read back as an SAE structure comment",
                                 expected="a note not starting with 'speed line' or 'surge line'")


def _aligned(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[j]) for r in rows) for j in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def format_sae(m) -> str:
    """The SAE-format text of map ``m`` (validated first; numbers with ``repr``; grouped by speed line)."""
    validate_map(m)
    cols = m.column_names()
    check_columns(list(cols.values()), m.kind)  # e.g. a speed unit the format has no column for
    out = meta_lines(m.meta, VERSION_KEY, reserved=("columns",), note_ok=_note_ok, include_surge=False)
    ratio_field = "pressure_ratio" if m.kind == "compressor" else "expansion_ratio"
    order = ["speed", "mass_flow", ratio_field, "efficiency", "beta", "vane_position"]
    fields = [f for f in order if f in cols]
    out.append("# columns: " + " ".join(cols[f] for f in fields))
    idx = sae_point_order(m)
    arrays = [np.asarray(getattr(m, f)) for f in fields]
    text_rows = [[fmt(a[i]) for a in arrays] for i in idx]
    aligned = _aligned(text_rows)
    line = np.asarray(m.line)[idx]
    k = 0
    for pos, i in enumerate(idx):
        if pos == 0 or line[pos] != line[pos - 1]:
            k += 1
            label = f"# speed line {k}: {m.meta.speed_column} = {fmt(np.asarray(m.speed)[i])}"
            if getattr(m, "vane_position", None) is not None:
                label += f", vane_position = {fmt(m.vane_position[i])}"
            out += ["", label]
        out.append(aligned[pos])
    surge = m.meta.note(SURGE_KEY) if m.kind == "compressor" else None
    if surge is not None:
        pts = parse_surge_value(surge, flow_column=m.meta.flow_column)
        out += ["", f"# surge line: {m.meta.flow_column} pressure_ratio"]
        out += _aligned([[fmt(q), fmt(pr)] for q, pr in pts])
    return "\n".join(out) + "\n"


def read_sae(path, *, kind: str | None = None):
    """Read an SAE text map file (see :func:`parse_sae`)."""
    return parse_sae(read_text(path), path=path, kind=kind)


def write_sae(m, path, *, overwrite: bool = False):
    """Write ``m`` as an SAE text map, atomically; refuses to replace a file unless ``overwrite``."""
    return atomic_write_text(path, format_sae(m), overwrite=overwrite)
