"""Field separators and decimal marks of delimited text files, shared by every jturbo reader.

European spreadsheet exports separate fields by ``;`` and write decimal commas (``1,3167``). A reader
that splits such a row on ``,`` or drops fields beyond the header gets silently wrong numbers, so all
readers (maps, traces, engine files, time series) follow the same rules:

1. The field separator is decided once per file, from its header line (or first data line): the
   reader's rule, typically ``;`` when that line holds a ``;`` and no ``,``, otherwise ``,``.
2. A ``,``-separated file cannot carry decimal commas. A row with more fields than the header is an
   error that says how many fields against how many columns and asks "decimal comma?".
3. In a file separated by ``;``, tabs or blanks a number may use a decimal comma. The decimal mark is
   decided once per file (:func:`decimal_mark`): ``,`` if any cell is a number with a decimal comma.
   A file that has both decimal commas and decimal points is an error (a ``.`` next to decimal commas
   may be a thousands separator: ``1.234,5``); thousands separators are never read.
4. A cell is a plain decimal number in the file's decimal mark (optionally signed, with exponent);
   empty cells, words, ``nan`` and ``inf`` are errors (each reader names file, line, row, column).

This module only classifies text; the readers raise their own error classes with these messages.
"""

from __future__ import annotations

import re

#: a plain decimal number with a decimal point
POINT_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
#: a plain decimal number with a decimal comma (also matches integers)
COMMA_NUMBER = re.compile(r"[+-]?(?:\d+(?:,\d*)?|,\d+)(?:[eE][+-]?\d+)?")
NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)

SEPARATOR_NAMES = {",": "','", ";": "';'", "\t": "tabs", None: "blanks"}


def has_decimal_comma(cell: str) -> bool:
    """``True`` for a number written with a decimal comma, e.g. ``1,3167`` or ``-0,5e3``."""
    c = cell.strip()
    return "," in c and COMMA_NUMBER.fullmatch(c) is not None


def has_decimal_point(cell: str) -> bool:
    c = cell.strip()
    return "." in c and POINT_NUMBER.fullmatch(c) is not None


def looks_numeric(cell: str) -> bool:
    """A number in either decimal mark, or nan/inf (used to tell a header from a data row)."""
    c = cell.strip()
    return bool(POINT_NUMBER.fullmatch(c) or COMMA_NUMBER.fullmatch(c) or NONFINITE.fullmatch(c))


def split_fields(line: str, separator: str | None) -> list[str]:
    """The stripped fields of ``line``; ``separator=None`` splits on runs of blanks and tabs."""
    if separator is None:
        return line.split()
    return [c.strip() for c in line.split(separator)]


def csv_separator(header: str) -> str:
    """``;`` when the header line holds a ``;`` and no ``,``, otherwise ``,``."""
    return ";" if (";" in header and "," not in header) else ","


def text_separator(line: str) -> str | None:
    """Separator of a free text table (traces): ``;``, then ``,``, then a tab, else blanks (``None``)."""
    for sep in (";", ",", "\t"):
        if sep in line:
            return sep
    return None


def decimal_mark(cells, separator: str | None):
    """``(mark, conflict)`` for a file: ``mark`` is ``"."`` or ``","``.

    ``cells`` iterates ``(where, text)`` pairs (``where`` is anything the caller uses to name the
    place, e.g. ``(line, column)``). With ``separator == ","`` the mark is always ``"."``.
    ``conflict`` is ``None``, or ``(where, text, where_comma, text_comma)`` of the first decimal point
    in a file that also has decimal commas: the caller raises an error naming it.
    """
    if separator == ",":
        return ".", None
    comma = point = None
    for where, text in cells:
        if comma is None and has_decimal_comma(text):
            comma = (where, text.strip())
        elif point is None and has_decimal_point(text):
            point = (where, text.strip())
        if comma is not None and point is not None:
            return ",", (point[0], point[1], comma[0], comma[1])
    return ("," if comma is not None else "."), None


def mixed_marks_problem(point_text: str, comma_text: str, comma_place: str) -> tuple[str, str]:
    """``(problem, expected)`` for a file that mixes decimal commas and decimal points."""
    return (f"'{point_text}' has a decimal point, but the file writes decimal commas ('{comma_text}' "
            f"{comma_place}); a '.' beside decimal commas may be a thousands separator",
            "one decimal mark in the whole file (decimal commas or decimal points) and no thousands "
            "separators")


def parse_cell(text: str, decimal: str = "."):
    """``(value, None)`` for a plain decimal number in mark ``decimal``, else ``(None, (problem, expected))``."""
    s = text.strip()
    if decimal == ",":
        if COMMA_NUMBER.fullmatch(s):
            return float(s.replace(",", ".")), None
    elif POINT_NUMBER.fullmatch(s):
        return float(s), None
    if not s:
        return None, ("empty cell", "a number")
    if NONFINITE.fullmatch(s):
        return None, (f"value '{s}' is not finite", "a finite number")
    if decimal == "," and POINT_NUMBER.fullmatch(s):
        return None, (f"'{s}' has a decimal point, but the file writes decimal commas",
                      "one decimal mark in the whole file and no thousands separators")
    if decimal == "." and COMMA_NUMBER.fullmatch(s):
        return None, (f"'{s}' has a decimal comma, but the file's numbers use decimal points",
                      "decimal points, or decimal commas throughout with fields separated by ';'")
    example = "0,0435 or 1,2e5" if decimal == "," else "0.0435 or 1.2e5"
    return None, (f"'{s}' is not a number", f"a decimal number such as {example}")


def extra_fields_hint(separator: str | None) -> str:
    """What to add to "row has N fields but the header has K" for a file with this separator."""
    if separator == ",":
        return (" (decimal comma? a ','-separated file cannot hold decimal commas: write decimal points, "
                "or separate the fields by ';')")
    return ""
