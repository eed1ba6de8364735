"""Time-series CSV reader/writer (actuator experiments and other sampled signals).

File layout (UTF-8 text)::

    # source: synthetic (jturbo.actuator.reference)     <- optional '# key: value' metadata lines, top only
    # experiment: pwm_steps
    time_s,pwm_pct,supply_voltage_V,p_tank_Pa,p_actuator_Pa,position_mm   <- header: time_s first
    0.000,20.0,13.9,33000.0,97500.0,0.00
    ...

Channels are any subset of :data:`jturbo.timeseries.CANONICAL_CHANNELS` after ``time_s``, in their SI
units. Every problem raises :class:`~jturbo.errors.TimeSeriesValidationError` naming the file, the file
line, the data row and the column: unknown or duplicate channel names, missing required channels, ragged
rows, cells that are not finite numbers, time that does not strictly increase, and gaps in the sampling
(a time step larger than ``max_gap_factor`` times the median step).

Separators and decimal marks (see :mod:`jturbo.io._delimited`): the header line decides the separator,
``;`` when it holds a ``;`` and no ``,``, else ``,``. In a ``;`` file numbers may use decimal commas
(``0,010;20,0;...``), decided once per file (mixing decimal commas and points is an error). A row with
more fields than the header is an error; in a ``,`` file it asks "decimal comma?". The writer always
writes ``,`` and decimal points.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from jturbo.errors import TimeSeriesValidationError
from jturbo.io import _delimited
from jturbo.timeseries import ACTUATOR_INPUTS, CANONICAL_CHANNELS, TIME, TimeSeries

_META = re.compile(r"#\s*([A-Za-z_][A-Za-z0-9_ .-]*?)\s*:\s*(.*)$")

#: default limit for a sampling gap, in multiples of the median time step
MAX_GAP_FACTOR = 5.0


def _err(problem, path, **kw):
    return TimeSeriesValidationError(problem, path=str(path), **kw)


def read_timeseries(path, *, required=(), max_gap_factor: float | None = MAX_GAP_FACTOR) -> TimeSeries:
    """Read and validate a time-series CSV file; ``required`` lists channels that must be present.

    ``max_gap_factor=None`` disables the gap check.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise _err(f"cannot read the file ({e.strerror})", path) from None
    if b"\x00" in raw:
        raise _err("the file is binary, not a time-series CSV", path, expected="a UTF-8 text file")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise _err(f"byte 0x{raw[e.start]:02x} is not valid UTF-8", path, line=raw[: e.start].count(b"\n") + 1,
                   expected="a UTF-8 text file") from None

    meta: dict[str, str] = {}
    header = None
    header_line = 0
    sep = ","
    rows: list[tuple[int, list[str]]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if header is not None:
                raise _err("metadata/comment line after the header", path, line=lineno,
                           expected="'# key: value' lines only at the top of the file")
            if s.strip("# ") == "":
                continue
            m = _META.match(s)
            if not m:
                raise _err(f"malformed metadata line {s!r}", path, line=lineno, expected="'# key: value'")
            meta[m.group(1).strip()] = m.group(2).strip()
            continue
        if header is None:
            sep = _delimited.csv_separator(s)
            header, header_line = _delimited.split_fields(s, sep), lineno
            continue
        cells = _delimited.split_fields(s, sep)
        rows.append((lineno, cells))

    if header is None:
        raise _err("no header line", path, expected=f"a header starting with '{TIME}'")
    if header[0] != TIME:
        raise _err(f"first column is '{header[0]}'", path, line=header_line, column=header[0],
                   expected=f"'{TIME}' as the first column")
    seen = set()
    for name in header[1:]:
        if name not in CANONICAL_CHANNELS:
            raise _err(f"unknown channel '{name}'", path, line=header_line, column=name,
                       expected="one of " + ", ".join(CANONICAL_CHANNELS))
        if name in seen:
            raise _err(f"channel '{name}' appears twice", path, line=header_line, column=name,
                       expected="each channel once")
        seen.add(name)
    for name in required:
        if name not in seen:
            raise _err(f"required channel '{name}' is missing", path, line=header_line,
                       expected="channels " + ", ".join((TIME,) + tuple(required)))
    if len(rows) < 2:
        raise _err(f"{len(rows)} data row(s)", path, expected="at least 2 data rows")

    k = len(header)
    table = np.empty((len(rows), k))
    for r, (lineno, cells) in enumerate(rows):
        if len(cells) != k:
            hint = _delimited.extra_fields_hint(sep) if len(cells) > k else ""
            raise _err(f"row has {len(cells)} field(s) but the header has {k}{hint}", path, line=lineno,
                       row=r + 1, expected=f"{k} fields: " + sep.join(header))
    mark, conflict = _delimited.decimal_mark(
        (((lineno, header[j]), c) for lineno, cells in rows for j, c in enumerate(cells)), sep)
    if conflict is not None:
        (lineno, column), text, (cline, _), ctext = conflict
        problem, expected = _delimited.mixed_marks_problem(text, ctext, f"on line {cline}")
        raise _err(problem, path, line=lineno, column=column, expected=expected)
    for r, (lineno, cells) in enumerate(rows):
        for j, cell in enumerate(cells):
            value, problem = _delimited.parse_cell(cell, mark)
            if problem is not None:
                what = problem[0] if cell else "empty cell"
                if "not finite" in what or "is not a number" in what:
                    what = f"'{cell}' is not a finite number"
                raise _err(what, path, line=lineno, row=r + 1, column=header[j],
                           expected="a finite decimal number")
            table[r, j] = value

    t = table[:, 0]
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise _err(f"time {t[i]:.10g} s does not increase (previous row {t[i - 1]:.10g} s)", path,
                   line=rows[i][0], row=i + 1, column=TIME, expected="strictly increasing time")
    if max_gap_factor is not None and dt.size >= 2:
        med = float(np.median(dt))
        gap = np.flatnonzero(dt > max_gap_factor * med)
        if gap.size:
            i = int(gap[0]) + 1
            raise _err(f"sampling gap of {dt[i - 1]:.6g} s before this row (median step {med:.6g} s)", path,
                       line=rows[i][0], row=i + 1, column=TIME,
                       expected=f"steps at most {max_gap_factor:g} x the median step")
    channels = {name: table[:, j] for j, name in enumerate(header) if j > 0}
    return TimeSeries(t, channels, meta)


def read_actuator_experiment(path, **kw) -> TimeSeries:
    """:func:`read_timeseries` requiring the actuator inputs ``pwm_pct`` and ``supply_voltage_V``."""
    return read_timeseries(path, required=ACTUATOR_INPUTS, **kw)


def format_timeseries(ts: TimeSeries) -> str:
    """The CSV text of ``ts`` (metadata lines, header, rows; floats written with 10 significant digits)."""
    ts.validate()
    for name in ts.names:
        if name not in CANONICAL_CHANNELS:
            raise TimeSeriesValidationError(f"unknown channel '{name}'", column=name,
                                            expected="one of " + ", ".join(CANONICAL_CHANNELS))
    lines = []
    for key, value in ts.meta.items():
        v = str(value).replace("\n", " ")
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_ .-]*", key) or key != key.strip():
            raise TimeSeriesValidationError(f"metadata key {key!r} cannot be written",
                                            expected="letters, digits, '_', '.', '-', spaces")
        lines.append(f"# {key}: {v}")
    lines.append(",".join((TIME,) + ts.names))
    cols = [np.asarray(ts.time_s, dtype=float)] + [np.asarray(ts[k], dtype=float) for k in ts.names]
    block = np.column_stack(cols)
    lines.extend(",".join(f"{x:.10g}" for x in row) for row in block)
    return "\n".join(lines) + "\n"


def write_timeseries(ts: TimeSeries, path, *, overwrite: bool = False) -> Path:
    """Write ``ts`` to ``path`` atomically (refuses to replace an existing file unless ``overwrite``)."""
    from jturbo.io.atomic import atomic_write_text

    return atomic_write_text(path, format_timeseries(ts), overwrite=overwrite)
