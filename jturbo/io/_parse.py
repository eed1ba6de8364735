"""Pieces shared by the map readers: reading text, parsing one number, building and validating a map.

Every failure raises :class:`~jturbo.errors.MapValidationError` naming the file, the file line, the data
row and the column, so the readers themselves only decide *what* to parse.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jturbo.errors import MapValidationError
from jturbo.io import _delimited
from jturbo.io.columns import check_columns
from jturbo.maps import CompressorMap, MapMeta, TurbineMap, validate_map

MAP_CLASSES = {"compressor": CompressorMap, "turbine": TurbineMap}


def read_text(path) -> str:
    """The file's text (UTF-8, an optional byte-order mark removed); a binary file is a validation error."""
    data = Path(path).read_bytes()
    if b"\x00" in data:
        raise MapValidationError("the file is binary, not a text map", path=str(path),
                                 expected="a UTF-8 text file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise MapValidationError(f"byte 0x{data[e.start]:02x} is not valid UTF-8 text", path=str(path),
                                 line=line, expected="a UTF-8 text file") from None


def looks_numeric(text: str) -> bool:
    """A number with a decimal point or a decimal comma, or nan/inf (tells a header from data)."""
    return _delimited.looks_numeric(text)


def parse_number(text: str, *, path=None, line=None, row=None, column=None, decimal: str = ".") -> float:
    """The value of a plain decimal number written with ``decimal`` (``"."`` or ``","``).

    Anything else (empty, word, nan, inf, the other decimal mark) raises :class:`MapValidationError`.
    """
    value, problem = _delimited.parse_cell(text, decimal)
    if problem is not None:
        raise MapValidationError(problem[0], path=path, line=line, row=row, column=column,
                                 expected=problem[1])
    return value


def check_decimal_mark(rows, names, separator, *, path) -> str:
    """The decimal mark of a map file's data ``rows`` (see :func:`jturbo.io._delimited.decimal_mark`).

    A file mixing decimal commas and decimal points raises, naming the line of the first point.
    """
    def cells():
        for line, fields in rows:
            for j, c in enumerate(fields):
                yield (line, names[j] if j < len(names) else None), c

    mark, conflict = _delimited.decimal_mark(cells(), separator)
    if conflict is not None:
        (line, column), text, (cline, _), ctext = conflict
        problem, expected = _delimited.mixed_marks_problem(text, ctext, f"on line {cline}")
        raise MapValidationError(problem, path=path, line=line, column=column, expected=expected)
    return mark


def parse_table(rows, names, *, path, hint: str = "", row_name: str | None = None, decimal: str = ".",
                more_hint: str = "") -> np.ndarray:
    """``rows`` = [(file line, [cell text, ...]), ...] -> float array (n, len(names)).

    Ragged rows (fewer *or more* fields than columns) and bad cells raise, naming the line, the data
    row and the column; ``hint`` is added to a ragged-row message, ``more_hint`` to a too-many-fields
    one (e.g. "decimal comma?"). ``decimal`` is the file's decimal mark. Rows that are not map points
    (e.g. a surge line) pass ``row_name``: errors then say "<row_name> k" instead.
    """
    k = len(names)
    out = np.empty((len(rows), k), dtype=np.float64)
    for r, (line, cells) in enumerate(rows):
        row = None if row_name else r + 1
        prefix = f"{row_name} {r + 1}: " if row_name else ""
        if len(cells) != k:
            column = None
            if len(cells) < k:
                column = names[len(cells)]
                problem = f"row has {len(cells)} field(s) but there are {k} columns: value missing"
            else:
                problem = f"row has {len(cells)} fields but the header has {k} columns" + more_hint
            raise MapValidationError(prefix + problem + hint, path=path, line=line, row=row, column=column,
                                     expected=f"{k} fields: " + ", ".join(names))
        for j, cell in enumerate(cells):
            try:
                out[r, j] = parse_number(cell, path=path, line=line, row=row, column=names[j],
                                         decimal=decimal)
            except MapValidationError as e:
                if not prefix:
                    raise
                raise MapValidationError(prefix + e.problem, path=path, line=line, column=names[j],
                                         expected=e.expected) from None
    return out


def build_map(kind: str, names, table: np.ndarray, meta_kwargs: dict, *, path=None, file_lines=None):
    """A validated :class:`CompressorMap` / :class:`TurbineMap` from canonical column names and values.

    ``names`` must have passed :func:`jturbo.io.columns.check_columns`; ``meta_kwargs`` are further
    :class:`MapMeta` fields. Value checks are :func:`jturbo.maps.validate_map`'s, given ``file_lines``
    (the file line of each point) so that errors name the line.
    """
    speed_col, flow_col = check_columns(names, kind, path=path)
    cls = MAP_CLASSES[kind]
    meta = MapMeta(kind=kind, speed_column=speed_col, flow_column=flow_col, **meta_kwargs)
    field_of = {c: f for f, c in cls.columns_for(meta).items()}
    kwargs = {f: None for f in cls._optional_fields}
    for j, c in enumerate(names):
        kwargs[field_of[c]] = table[:, j].copy()
    m = cls(**kwargs, meta=meta)
    validate_map(m, path=path, file_lines=file_lines)
    return m


def fmt(x) -> str:
    """Shortest text that reads back to exactly the same float64 (``repr``)."""
    return repr(float(x))
