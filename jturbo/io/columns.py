"""Which column names a map file may use, and checking a header against them.

The names are those of ``shared/data/maps/canonical/README.md``; they carry the units. Each kind has
one speed column (one of several units), one flow column, the ratio, and optional extras.
"""

from __future__ import annotations

import difflib

from jturbo.errors import MapValidationError
from jturbo.maps import (
    COMPRESSOR_FLOW_COLUMNS,
    COMPRESSOR_SPEED_COLUMNS,
    KINDS,
    TURBINE_FLOW_COLUMNS,
    TURBINE_SPEED_COLUMNS,
)

#: role -> allowed names, per kind. Roles "speed", "flow", "ratio" are required; the others optional.
ROLES = {
    "compressor": {
        "speed": COMPRESSOR_SPEED_COLUMNS,
        "flow": COMPRESSOR_FLOW_COLUMNS,
        "ratio": ("pressure_ratio",),
        "efficiency": ("efficiency",),
        "beta": ("beta",),
    },
    "turbine": {
        "speed": TURBINE_SPEED_COLUMNS,
        "flow": TURBINE_FLOW_COLUMNS,
        "ratio": ("expansion_ratio",),
        "efficiency": ("efficiency",),
        "vane_position": ("vane_position",),
    },
}
REQUIRED_ROLES = ("speed", "flow", "ratio")


def valid_columns(kind: str) -> tuple[str, ...]:
    return tuple(c for names in ROLES[kind].values() for c in names)


def example_header(kind: str, sep: str = ",") -> str:
    """A typical header for ``kind``, for error messages."""
    ratio = "pressure_ratio" if kind == "compressor" else "expansion_ratio"
    return sep.join(("speed_corr_rpm", "mass_flow_corr_kg_s", ratio, "efficiency"))


def suggest(name: str, choices) -> str | None:
    """The closest of ``choices`` to ``name`` (case-insensitive), or ``None`` if none is close."""
    lowered = {c.lower(): c for c in choices}
    hit = difflib.get_close_matches(name.lower(), list(lowered), n=1, cutoff=0.6)
    return lowered[hit[0]] if hit else None


def check_columns(names, kind: str, *, path=None, line=None) -> tuple[str, str]:
    """Check a header's column names for ``kind``; return ``(speed_column, flow_column)``.

    Raises :class:`MapValidationError` for an empty, duplicated, unknown (with the closest valid name
    suggested) or missing column, or two columns for the same quantity.
    """
    valid = valid_columns(kind)
    other = next(k for k in KINDS if k != kind)
    seen = {}
    for pos, name in enumerate(names, start=1):
        if not name:
            raise MapValidationError(f"column {pos} of the header has no name", path=path, line=line,
                                     expected="one of " + ", ".join(valid))
        if name in seen:
            raise MapValidationError(f"column '{name}' appears twice (positions {seen[name]} and {pos})",
                                     path=path, line=line, column=name, expected="each column once")
        seen[name] = pos
        if name not in valid:
            close = suggest(name, valid)
            problem = f"unknown column '{name}' for a {kind} map"
            if name in valid_columns(other):
                problem = f"column '{name}' belongs to {other} maps, but this is a {kind} map"
            if close:
                problem += f"; did you mean '{close}'?"
            raise MapValidationError(problem, path=path, line=line, column=name,
                                     expected="one of " + ", ".join(valid))
    chosen = {}
    for role, allowed in ROLES[kind].items():
        present = [n for n in names if n in allowed]
        if len(present) > 1:
            raise MapValidationError(f"two {role} columns: " + ", ".join(f"'{p}'" for p in present),
                                     path=path, line=line, column=present[1],
                                     expected=f"exactly one of {', '.join(allowed)}")
        if not present and role in REQUIRED_ROLES:
            raise MapValidationError(f"missing {role} column", path=path, line=line,
                                     expected=("one of " if len(allowed) > 1 else "") + ", ".join(allowed))
        if present:
            chosen[role] = present[0]
    return chosen["speed"], chosen["flow"]
