"""The canonical map CSV format (``shared/data/maps/canonical/README.md``): read and write, losslessly.

Layout::

    # jturbo-map: 1                      version line (optional when reading; written first)
    # kind: compressor                   or turbine (required, unless the caller gives the kind)
    # name: ...                          known keys -> MapMeta fields (see jturbo.io._meta)
    # T_ref_K: 298.0
    # <any key>: <value>                 -> MapMeta.notes, in order
    speed_corr_rpm,mass_flow_corr_kg_s,pressure_ratio,efficiency     one CSV header
    50415.7143,0.0435,1.3167,0.5839                                  one row per point

Metadata lines come before the header; blank lines are ignored; a ``#`` line after the header is an
error (it would otherwise be silently separated from the metadata). Column names carry the units
(see :mod:`jturbo.io.columns`). Numbers are written with ``repr``, so ``read(write(m)) == m`` exactly,
``MapMeta`` included (the point order is kept).

Separators and decimal marks (reading; see :mod:`jturbo.io._delimited`). The header line decides the
separator: ``;`` when it holds a ``;`` and no ``,`` (European spreadsheet exports), else ``,``. In a
``;`` file numbers may use decimal commas (``50415,7143;0,0435;...``): they are read as numbers, and
numeric metadata values must then use decimal commas too; a file mixing decimal commas and decimal
points is an error (thousands separators are never read). A ``,`` file cannot hold decimal commas: a
row with more fields than the header is an error naming the line, the counts and "decimal comma?".
The writer always writes ``,`` and decimal points.
"""

from __future__ import annotations

import csv

import numpy as np

from jturbo.errors import MapValidationError
from jturbo.io import _delimited
from jturbo.io._meta import MetaItem, meta_lines, parse_comment, resolve_meta
from jturbo.io._parse import build_map, check_decimal_mark, fmt, looks_numeric, parse_table, read_text
from jturbo.io.atomic import atomic_write_text
from jturbo.io.columns import check_columns, example_header
from jturbo.maps import validate_map

VERSION_KEY = "jturbo-map"


def _cells(line: str, separator: str = ",") -> list[str]:
    return [c.strip() for c in next(csv.reader([line], delimiter=separator))]


def parse_canonical(text: str, *, path=None, kind: str | None = None):
    """Parse canonical-format ``text`` into a :class:`CompressorMap` or :class:`TurbineMap`.

    ``path`` only names the file in error messages; ``kind`` is required when the text has no
    ``# kind:`` line and must agree with it otherwise.
    """
    path = None if path is None else str(path)
    lines = text.splitlines()
    if not any(s.strip() for s in lines):
        raise MapValidationError("the file is empty", path=path,
                                 expected="'# key: value' metadata lines, a CSV header line and data rows")
    items: list[MetaItem] = []
    header = None
    sep = ","
    rows: list[tuple[int, list[str]]] = []
    for no, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            if header is not None:
                raise MapValidationError("a '#' line after the CSV header", path=path, line=no,
                                         expected="metadata lines before the header, then only data rows")
            kv = parse_comment(s)
            if kv is not None:
                items.append(MetaItem(no, *kv))
            continue
        if header is None:
            header = (no, s)
            sep = _delimited.csv_separator(s)
        else:
            rows.append((no, _cells(s, sep)))
    names = [] if header is None else _cells(header[1], sep)
    decimal = check_decimal_mark(rows, names, sep, path=path)
    kind, meta_kwargs = resolve_meta(items, path=path, kind=kind, version_key=VERSION_KEY,
                                     foreign_version_keys={"jturbo-sae": "sae"}, decimal=decimal)
    if header is None:
        raise MapValidationError("the file has metadata but no CSV header", path=path,
                                 expected="a header line such as " + example_header(kind))
    header_line, header_text = header
    blank_separated = len(names) == 1 and len(header_text.split()) > 1
    if all(looks_numeric(c) for c in (header_text.split() if blank_separated else names)):
        hint = ""
        if blank_separated:
            hint = " (fields separated by blanks: is this an SAE text map? use format='sae')"
        raise MapValidationError("the first line after the metadata is data, not a CSV header" + hint,
                                 path=path, line=header_line,
                                 expected="a header of column names, e.g. " + example_header(kind))
    if blank_separated:
        raise MapValidationError("the header has one column name with blanks in it", path=path,
                                 line=header_line, column=names[0],
                                 expected="column names separated by commas, e.g. " + example_header(kind))
    check_columns(names, kind, path=path, line=header_line)
    if not rows:
        raise MapValidationError("the file has a header but no data rows", path=path, line=header_line,
                                 expected="one row per measured point after the header")
    hint = ""
    first = rows[0][1]
    if len(names) > 1 and len(first) == 1:
        other = next((o for o in (";", "\t", ",") if o != sep and o in first[0]), None)
        if other is not None or len(first[0].split()) > 1:
            hint = (f" (the header separates fields by {_delimited.SEPARATOR_NAMES[sep]} but this row by "
                    f"{_delimited.SEPARATOR_NAMES[other]}: fields must be separated as in the header)")
    table = parse_table(rows, names, path=path, hint=hint, decimal=decimal,
                        more_hint=_delimited.extra_fields_hint(sep))
    return build_map(kind, names, table, meta_kwargs, path=path, file_lines=[no for no, _ in rows])


def format_canonical(m) -> str:
    """The canonical-format text of map ``m`` (validated first; numbers with ``repr``)."""
    validate_map(m)
    cols = m.column_names()
    check_columns(list(cols.values()), m.kind)  # e.g. a speed unit the format has no column for
    out = meta_lines(m.meta, VERSION_KEY)
    out.append(",".join(cols.values()))
    arrays = [np.asarray(getattr(m, f)) for f in cols]
    for i in range(m.n_points):
        out.append(",".join(fmt(a[i]) for a in arrays))
    return "\n".join(out) + "\n"


def read_canonical(path, *, kind: str | None = None):
    """Read a canonical map CSV file (see :func:`parse_canonical`)."""
    return parse_canonical(read_text(path), path=path, kind=kind)


def write_canonical(m, path, *, overwrite: bool = False):
    """Write ``m`` as a canonical map CSV file, atomically; refuses to replace a file unless ``overwrite``."""
    return atomic_write_text(path, format_canonical(m), overwrite=overwrite)
