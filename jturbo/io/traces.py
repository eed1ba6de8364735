"""Readers for cylinder-pressure traces and engine-description files (``shared/data/engine/README.md``).

Trace files
    * CSV with a header naming the angle and pressure columns and their units:
      ``crank_angle_deg`` or ``crank_angle_rad``; ``p_cyl_bar``, ``p_cyl_kPa``, ``p_cyl_MPa``, ``p_cyl_Pa``
      (also ``pressure_<unit>``); optional ``cycle`` (integer cycle index of multi-cycle records).
      Further columns are ignored. Lines starting with ``#`` are comments.
    * Headerless text: two or three numeric columns (angle, pressure[, cycle]) separated by commas,
      semicolons, tabs or blanks; the units must then be given (``angle_unit=``, ``pressure_unit=``).
    * Separators and decimal marks (see :mod:`jturbo.io._delimited`): the first line decides the
      separator (``;`` if it holds one, else ``,``, else a tab, else blanks) and every row must have
      exactly as many fields as that line - a row with more fields is an error (in a ``,`` file it
      asks "decimal comma?"), never silently cut. In ``;``-, tab- or blank-separated files numbers may
      use decimal commas (``-12,5;45,3``), decided once per file; mixing decimal commas and decimal
      points is an error.

Engine files
    CSV rows ``quantity,unit,value`` (header ``quantity,unit,value``; ``quantity;unit;value`` with
    ``;`` rows, whose values may use decimal commas; a row with more fields than the header is an
    error, in a ``,`` file with the question "decimal comma?"). Required: ``bore``, ``stroke``,
    ``conrod_length``, ``compression_ratio``, ``engine_speed``. Known optional quantities fill
    :class:`~jturbo.traces.OperatingPoint`; every other row is kept in ``extras`` (converted to SI where
    the unit is known). Units: m/cm/mm, Pa/kPa/bar/MPa, kg/g/mg, J/kg/kJ/kg/MJ/kg, K/degC, rpm, deg/rad,
    W/kW, g/kWh, ``-``, krpm. Values are checked for plausibility in SI
    (:data:`jturbo.traces.ENGINE_RANGES`): a value outside its range is an error that names the line
    and, where another unit of the same dimension would fit, says so (``bore,m,86`` "looks like mm").

Every malformed file raises :class:`~jturbo.errors.TraceValidationError` naming the file, the line and
the column and what was expected.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jturbo.errors import TraceValidationError
from jturbo.io import _delimited
from jturbo.traces import (
    ENGINE_RANGES,
    EngineGeometry,
    OperatingPoint,
    PressureTrace,
    validate_geometry,
    validate_trace_arrays,
)

ANGLE_UNITS = {"deg": 1.0, "rad": 180.0 / np.pi}
PRESSURE_UNITS = {"pa": 1.0, "kpa": 1e3, "bar": 1e5, "mpa": 1e6}
_PRESSURE_PREFIXES = ("p_cyl_", "pressure_", "p_")
_ANGLE_PREFIXES = ("crank_angle_", "theta_", "angle_", "ca_")

#: unit -> (dimension, factor to SI, offset to SI)
UNITS = {
    "m": ("length", 1.0, 0.0), "cm": ("length", 1e-2, 0.0), "mm": ("length", 1e-3, 0.0),
    "pa": ("pressure", 1.0, 0.0), "kpa": ("pressure", 1e3, 0.0), "bar": ("pressure", 1e5, 0.0),
    "mpa": ("pressure", 1e6, 0.0),
    "kg": ("mass", 1.0, 0.0), "g": ("mass", 1e-3, 0.0), "mg": ("mass", 1e-6, 0.0),
    "j/kg": ("specific_energy", 1.0, 0.0), "kj/kg": ("specific_energy", 1e3, 0.0),
    "mj/kg": ("specific_energy", 1e6, 0.0),
    "k": ("temperature", 1.0, 0.0), "degc": ("temperature", 1.0, 273.15), "c": ("temperature", 1.0, 273.15),
    "rpm": ("speed", 1.0, 0.0), "1/min": ("speed", 1.0, 0.0), "krpm": ("speed", 1e3, 0.0),
    "deg": ("angle", 1.0, 0.0), "rad": ("angle", 180.0 / np.pi, 0.0),
    "w": ("power", 1.0, 0.0), "kw": ("power", 1e3, 0.0),
    "g/kwh": ("bsfc", 1.0 / 3.6e9, 0.0), "kg/j": ("bsfc", 1.0, 0.0),
    "-": ("dimensionless", 1.0, 0.0), "": ("dimensionless", 1.0, 0.0), "1": ("dimensionless", 1.0, 0.0),
}

#: known engine-file quantities -> (dimension, OperatingPoint field or geometry field)
KNOWN_QUANTITIES = {
    "bore": ("length", "bore_m"),
    "stroke": ("length", "stroke_m"),
    "conrod_length": ("length", "conrod_m"),
    "compression_ratio": ("dimensionless", "compression_ratio"),
    "engine_speed": ("speed", "speed_rpm"),
    "intake_pressure": ("pressure", "intake_pressure_Pa"),
    "intake_temperature": ("temperature", "intake_temperature_K"),
    "fuel_mass_per_cycle_per_cylinder": ("mass", "fuel_mass_kg"),
    "fuel_lhv": ("specific_energy", "fuel_lhv_J_kg"),
    "ivc": ("angle", "ivc_deg"),
    "evo": ("angle", "evo_deg"),
    "n_cylinders": ("dimensionless", "n_cylinders"),
    "wall_temperature": ("temperature", "wall_temperature_K"),
    "initial_gas_temperature": ("temperature", "initial_temperature_K"),
}
REQUIRED_QUANTITIES = ("bore", "stroke", "conrod_length", "compression_ratio", "engine_speed")
_GEOMETRY_FIELDS = ("bore_m", "stroke_m", "conrod_m", "compression_ratio")


def _read_text(path) -> str:
    data = Path(path).read_bytes()
    if b"\x00" in data:
        raise TraceValidationError("the file is binary", path=str(path), expected="a UTF-8 text file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise TraceValidationError(f"byte 0x{data[e.start]:02x} is not valid UTF-8", path=str(path),
                                   line=data[: e.start].count(b"\n") + 1, expected="a UTF-8 text file") from None


def _number(cell: str, *, path, line, row, column, decimal: str = ".") -> float:
    value, problem = _delimited.parse_cell(cell, decimal)
    if problem is not None:
        raise TraceValidationError(problem[0], path=path, line=line, row=row, column=column, expected=problem[1])
    return value


def _decimal(cells, separator, *, path) -> str:
    """The file's decimal mark; ``cells`` = ``((line, column), text)``; mixing marks raises."""
    mark, conflict = _delimited.decimal_mark(cells, separator)
    if conflict is not None:
        (line, column), text, (cline, _), ctext = conflict
        problem, expected = _delimited.mixed_marks_problem(text, ctext, f"on line {cline}")
        raise TraceValidationError(problem, path=path, line=line, column=column, expected=expected)
    return mark


def _too_many(n, k, separator, *, path, line, row, head="the header"):
    return TraceValidationError(f"row has {n} fields but {head} has {k}"
                                + _delimited.extra_fields_hint(separator), path=path, line=line, row=row,
                                expected=f"{k} fields per row")


def _lines(text: str):
    """[(file line number, stripped text)] without blank and ``#`` comment lines."""
    return [(i, s.strip()) for i, s in enumerate(text.splitlines(), start=1)
            if s.strip() and not s.strip().startswith("#")]


def _unit_of(name: str, prefixes, units) -> str | None:
    low = name.lower()
    for pre in prefixes:
        if low.startswith(pre) and low[len(pre):] in units:
            return low[len(pre):]
    return None


def _check_unit(unit, table, what):
    if unit is None:
        return None
    u = str(unit).lower()
    if u not in table:
        raise TraceValidationError(f"unknown {what} unit '{unit}'", expected=" / ".join(table))
    return u


def parse_trace(text: str, *, path=None, angle_unit: str | None = None, pressure_unit: str | None = None,
                geometry: EngineGeometry | None = None, operating: OperatingPoint | None = None,
                name: str | None = None, check_units: bool = True) -> PressureTrace:
    """Parse the text of a trace file (see the module docstring) into a validated :class:`PressureTrace`."""
    path = None if path is None else str(path)
    angle_unit = _check_unit(angle_unit, ANGLE_UNITS, "angle")
    pressure_unit = _check_unit(pressure_unit, PRESSURE_UNITS, "pressure")
    lines = _lines(text)
    if not lines:
        raise TraceValidationError("the file holds no data", path=path, expected="crank angle and pressure columns")
    first_line, first = lines[0]
    sep = _delimited.text_separator(first)
    head = _delimited.split_fields(first, sep)
    has_header = not all(_delimited.looks_numeric(c) for c in head)
    if has_header:
        cols = [c.lower() for c in head]
        a_idx = next((j for j, c in enumerate(cols) if _unit_of(c, _ANGLE_PREFIXES, ANGLE_UNITS)), None)
        p_idx = next((j for j, c in enumerate(cols) if _unit_of(c, _PRESSURE_PREFIXES, PRESSURE_UNITS)), None)
        if a_idx is None:
            raise TraceValidationError(
                f"no crank-angle column among {head}", path=path, line=first_line, column="crank_angle",
                expected="a column 'crank_angle_deg' or 'crank_angle_rad'")
        if p_idx is None:
            raise TraceValidationError(
                f"no pressure column among {head}", path=path, line=first_line, column="p_cyl",
                expected="a column 'p_cyl_bar', 'p_cyl_kPa', 'p_cyl_MPa' or 'p_cyl_Pa'")
        a_unit = _unit_of(cols[a_idx], _ANGLE_PREFIXES, ANGLE_UNITS)
        p_unit = _unit_of(cols[p_idx], _PRESSURE_PREFIXES, PRESSURE_UNITS)
        for given, found, what in ((angle_unit, a_unit, "angle"), (pressure_unit, p_unit, "pressure")):
            if given is not None and given != found:
                raise TraceValidationError(f"{what} unit '{given}' was requested but the header says '{found}'",
                                           path=path, line=first_line, expected="matching units")
        c_idx = cols.index("cycle") if "cycle" in cols else None
        names = head
        data_lines = lines[1:]
    else:
        if angle_unit is None or pressure_unit is None:
            raise TraceValidationError(
                "the file has no header, so the units are unknown", path=path, line=first_line,
                expected="a header such as 'crank_angle_deg,p_cyl_bar', or angle_unit= and pressure_unit=")
        if len(head) not in (2, 3):
            raise TraceValidationError(f"{len(head)} columns in a headerless file", path=path, line=first_line,
                                       expected="2 or 3 columns: angle, pressure[, cycle]")
        a_idx, p_idx, c_idx = 0, 1, (2 if len(head) == 3 else None)
        a_unit, p_unit = angle_unit, pressure_unit
        names = [f"crank_angle_{a_unit}", f"p_cyl_{p_unit}"] + (["cycle"] if c_idx is not None else [])
        data_lines = lines
    if not data_lines:
        raise TraceValidationError("the file has a header but no data rows", path=path, line=first_line,
                                   expected="at least 5 data rows")
    k = len(names)
    wanted = [a_idx, p_idx] + ([c_idx] if c_idx is not None else [])
    out = np.empty((len(data_lines), len(wanted)))
    split = [(ln, _delimited.split_fields(s, sep)) for ln, s in data_lines]
    for r, (ln, cells) in enumerate(split):
        if len(cells) < k:
            raise TraceValidationError(
                f"row has {len(cells)} field(s); column '{names[len(cells)]}' is missing", path=path, line=ln,
                row=r + 1, column=names[len(cells)], expected=f"{k} fields: " + ", ".join(names))
        if len(cells) > k:
            raise _too_many(len(cells), k, sep, path=path, line=ln, row=r + 1,
                            head="the header" if has_header else "the first row")
    decimal = _decimal((((ln, names[j]), cells[j]) for ln, cells in split for j in wanted), sep, path=path)
    for r, (ln, cells) in enumerate(split):
        for j, idx in enumerate(wanted):
            out[r, j] = _number(cells[idx], path=path, line=ln, row=r + 1, column=names[idx], decimal=decimal)
    with np.errstate(over="ignore"):  # a huge value becomes inf, which validation names by its row
        theta = out[:, 0] * ANGLE_UNITS[a_unit]
        p = out[:, 1] * PRESSURE_UNITS[p_unit]
    cyc = out[:, 2] if c_idx is not None else None
    first_data_line = data_lines[0][0]
    # validation errors name file lines: only exact when there are no comment lines inside the data
    contiguous = data_lines[-1][0] - first_data_line == len(data_lines) - 1
    th, pp, cc = validate_trace_arrays(theta, p, cyc, path=path,
                                       first_line=first_data_line if contiguous else None,
                                       check_units=check_units)
    if geometry is not None:
        validate_geometry(geometry, path=path)
    return PressureTrace(th, pp, cc, geometry, operating or OperatingPoint(),
                         name or (Path(path).parent.name if path else None), path)


def read_trace(path, *, engine=None, angle_unit: str | None = None, pressure_unit: str | None = None,
               name: str | None = None, check_units: bool = True) -> PressureTrace:
    """Read a trace file; ``engine`` = an engine-file path or ``(geometry, operating)`` from :func:`read_engine`."""
    geometry = operating = None
    if engine is not None:
        geometry, operating = read_engine(engine) if isinstance(engine, (str, Path)) else engine
    return parse_trace(_read_text(path), path=path, angle_unit=angle_unit, pressure_unit=pressure_unit,
                       geometry=geometry, operating=operating, name=name, check_units=check_units)


def _to_si(value: float, unit: str, quantity: str, *, path, line):
    u = unit.strip().lower().replace(" ", "")
    if u not in UNITS:
        if quantity in KNOWN_QUANTITIES:
            raise TraceValidationError(f"unknown unit '{unit}' for '{quantity}'", path=path, line=line,
                                       column="unit", expected=_expected_units(KNOWN_QUANTITIES[quantity][0]))
        return value, unit  # unknown quantity with an unknown unit: kept as given
    dim, factor, offset = UNITS[u]
    if quantity in KNOWN_QUANTITIES and dim != KNOWN_QUANTITIES[quantity][0]:
        raise TraceValidationError(f"unit '{unit}' is a {dim} unit, but '{quantity}' is a "
                                   f"{KNOWN_QUANTITIES[quantity][0]}", path=path, line=line, column="unit",
                                   expected=_expected_units(KNOWN_QUANTITIES[quantity][0]))
    return value * factor + offset, _SI_NAME.get(dim, unit)


#: how a unit key of :data:`UNITS` is written in messages
_DISPLAY = {"pa": "Pa", "kpa": "kPa", "mpa": "MPa", "j/kg": "J/kg", "kj/kg": "kJ/kg", "mj/kg": "MJ/kg",
            "k": "K", "degc": "degC", "c": "degC", "w": "W", "kw": "kW", "g/kwh": "g/kWh"}

_SI_NAME = {"length": "m", "pressure": "Pa", "mass": "kg", "specific_energy": "J/kg", "temperature": "K",
            "speed": "rpm", "angle": "deg", "power": "W", "bsfc": "kg/J", "dimensionless": "-"}


def _expected_units(dim: str) -> str:
    return "one of " + ", ".join(u for u, (d, _, _) in UNITS.items() if d == dim and u)


def _check_range(q: str, v_si: float, unit: str, *, path, line):
    """A known quantity outside :data:`ENGINE_RANGES` raises, naming a unit that would fit if there is one."""
    lo, hi, si = ENGINE_RANGES[q]
    if lo <= v_si <= hi:
        return
    u = unit.strip().lower().replace(" ", "")
    dim, factor, offset = UNITS[u]
    given = (v_si - offset) / factor
    fits = [alt for alt, (d, f, o) in UNITS.items()
            if d == dim and alt and alt != u and (f, o) != (factor, offset) and lo <= given * f + o <= hi]
    mid = np.sqrt(lo * hi)  # the unit that puts the value nearest the middle of the range (log scale)
    fits.sort(key=lambda alt: abs(np.log((given * UNITS[alt][1] + UNITS[alt][2]) / mid)))
    hint = f"; looks like {_DISPLAY.get(fits[0], fits[0])}, not {unit}" if fits else ""
    si_text = "" if (factor, offset) == (1.0, 0.0) else f" = {v_si:.6g} {si}"
    raise TraceValidationError(f"'{q}' is {given:g} {unit}{si_text}, outside the plausible range "
                               f"{lo:g}...{hi:g} {si}{hint}", path=path, line=line, column="value",
                               expected=f"'{q}' of an engine within {lo:g}...{hi:g} {si}, in the unit the "
                                        "'unit' column states")


def parse_engine(text: str, *, path=None) -> tuple[EngineGeometry, OperatingPoint]:
    """Parse an engine file (``quantity,unit,value`` rows) into ``(geometry, operating point)``."""
    path = None if path is None else str(path)
    lines = _lines(text)
    if not lines:
        raise TraceValidationError("the engine file holds no data", path=path,
                                   expected="a header 'quantity,unit,value' and one row per quantity")
    head_line, head = lines[0]
    sep = _delimited.csv_separator(head)
    cols = [c.lower() for c in _delimited.split_fields(head, sep)]
    if cols[:3] != ["quantity", "unit", "value"]:
        raise TraceValidationError(f"header is '{head}'", path=path, line=head_line,
                                   expected="the header 'quantity,unit,value' (or 'quantity;unit;value')")
    rows = []
    for ln, s in lines[1:]:
        cells = _delimited.split_fields(s, sep)
        if len(cells) < 3:
            raise TraceValidationError(f"row has {len(cells)} field(s)", path=path, line=ln,
                                       column="unit" if len(cells) == 1 else "value",
                                       expected="3 fields: quantity, unit, value")
        if len(cells) > len(cols):
            raise _too_many(len(cells), len(cols), sep, path=path, line=ln, row=None)
        rows.append((ln, cells))
    decimal = _decimal((((ln, "value"), cells[2]) for ln, cells in rows), sep, path=path)
    values: dict[str, float] = {}
    extras = []
    seen: dict[str, int] = {}
    units: dict[str, str] = {}
    for ln, cells in rows:
        q, unit, raw = cells[0], cells[1], cells[2]
        if not q:
            raise TraceValidationError("empty quantity name", path=path, line=ln, column="quantity",
                                       expected="a quantity name such as 'bore'")
        if q in seen:
            raise TraceValidationError(f"quantity '{q}' given twice (first on line {seen[q]})", path=path,
                                       line=ln, column="quantity", expected="each quantity once")
        seen[q] = ln
        units[q] = unit
        v = _number(raw, path=path, line=ln, row=None, column="value", decimal=decimal)
        v_si, unit_si = _to_si(v, unit, q, path=path, line=ln)
        if q in KNOWN_QUANTITIES:
            values[KNOWN_QUANTITIES[q][1]] = v_si
        else:
            extras.append((q, v_si, unit_si))
    missing = [q for q in REQUIRED_QUANTITIES if KNOWN_QUANTITIES[q][1] not in values]
    if missing:
        raise TraceValidationError(f"missing quantit{'y' if len(missing) == 1 else 'ies'} "
                                   f"{', '.join(missing)}", path=path, column="quantity",
                                   expected="rows for " + ", ".join(REQUIRED_QUANTITIES))
    for q in ("bore", "stroke", "conrod_length", "engine_speed", "fuel_mass_per_cycle_per_cylinder", "fuel_lhv",
              "intake_pressure", "intake_temperature", "wall_temperature", "initial_gas_temperature"):
        f = KNOWN_QUANTITIES[q][1]
        if f in values and not values[f] > 0:
            raise TraceValidationError(f"'{q}' must be positive, got {values[f]}", path=path, line=seen[q],
                                       column="value", expected="a positive value")
    for q in ENGINE_RANGES:
        f = KNOWN_QUANTITIES[q][1]
        if f in values:
            _check_range(q, values[f], units[q], path=path, line=seen[q])
    geom = EngineGeometry(*(float(values[f]) for f in _GEOMETRY_FIELDS))
    validate_geometry(geom, path=path)
    op_fields = {f: values[f] for f in values if f not in _GEOMETRY_FIELDS}
    if "n_cylinders" in op_fields:
        op_fields["n_cylinders"] = int(round(op_fields["n_cylinders"]))
    return geom, OperatingPoint(**op_fields, extras=tuple(extras))


def read_engine(path) -> tuple[EngineGeometry, OperatingPoint]:
    """Read an engine-description file (see the module docstring)."""
    return parse_engine(_read_text(path), path=path)
