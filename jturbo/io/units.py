"""Unit tables for importing foreign maps: flow and speed units -> jturbo's canonical units.

Canonical units (``shared/data/maps/canonical/README.md``): corrected mass flow in kg/s, corrected speed
in rpm (or relative to design, ``speed_corr_rel``, or percent for turbines). Conversion factors are exact
definitions: 1 lb = 0.45359237 kg (international avoirdupois pound), 1 min = 60 s, 1 h = 3600 s,
1 rad/s = 60 / (2 pi) rpm, 1 krpm = 1000 rpm, 1 rev/s = 60 rpm.

Relative speeds are not converted to rpm (the design speed is not known): ``rel`` (1.0 = design) and
``pct`` (100 = design) keep the map's own corrected-speed unit and are stored in the canonical column
for that unit (:func:`speed_target`).
"""

from __future__ import annotations

import math

from jturbo.errors import JturboError

LB_KG = 0.45359237

#: flow unit -> factor to kg/s (the unit's value times the factor is kg/s)
FLOW_UNITS = {
    "kg/s": 1.0,
    "g/s": 1e-3,
    "kg/min": 1.0 / 60.0,
    "kg/h": 1.0 / 3600.0,
    "lb/s": LB_KG,
    "lb/min": LB_KG / 60.0,
    "lb/h": LB_KG / 3600.0,
}
#: other spellings accepted for the flow units
FLOW_ALIASES = {"lbm/s": "lb/s", "lbm/min": "lb/min", "lbm/h": "lb/h", "lbs/min": "lb/min",
                "lbs/s": "lb/s", "kg/hr": "kg/h", "lb/hr": "lb/h"}

#: absolute speed unit -> factor to rpm
SPEED_UNITS = {
    "rpm": 1.0,
    "krpm": 1000.0,
    "rad/s": 60.0 / (2.0 * math.pi),
    "rev/s": 60.0,
}
#: relative speed units: the map's own unit, kept (value for design speed)
RELATIVE_SPEED_UNITS = {"rel": 1.0, "pct": 100.0}
SPEED_ALIASES = {"1/min": "rpm", "min-1": "rpm", "rps": "rev/s", "hz": "rev/s", "%": "pct",
                 "percent": "pct", "relative": "rel", "frac": "rel"}


class UnitError(JturboError, ValueError):
    """An unknown unit name."""


def _lookup(unit: str, table: dict, aliases: dict, what: str) -> str:
    key = str(unit).strip().lower().replace(" ", "")
    key = aliases.get(key, key)
    if key not in table:
        raise UnitError(f"unknown {what} unit '{unit}' (expected one of: {', '.join(table)})")
    return key


def flow_unit(unit: str) -> str:
    """The canonical spelling of flow unit ``unit`` (e.g. ``"lbm/min"`` -> ``"lb/min"``); raises
    :class:`UnitError` for an unknown unit."""
    return _lookup(unit, FLOW_UNITS, FLOW_ALIASES, "flow")


def flow_factor(unit: str) -> float:
    """Factor converting a flow in ``unit`` to kg/s (``lb/min`` -> 0.45359237 / 60)."""
    return FLOW_UNITS[flow_unit(unit)]


def speed_unit(unit: str) -> str:
    """The canonical spelling of speed unit ``unit``; raises :class:`UnitError` for an unknown unit."""
    return _lookup(unit, {**SPEED_UNITS, **RELATIVE_SPEED_UNITS}, SPEED_ALIASES, "speed")


def speed_target(unit: str, kind: str) -> tuple[str, float]:
    """``(canonical speed column, factor)`` for speeds given in ``unit`` on a map of ``kind``.

    Absolute units go to ``speed_corr_rpm`` (value x factor = rpm). Relative units: compressors store
    ``speed_corr_rel`` (``pct`` divided by 100), turbines ``speed_corr_pct`` (``rel`` times 100).
    """
    u = speed_unit(unit)
    if u in SPEED_UNITS:
        return "speed_corr_rpm", SPEED_UNITS[u]
    if kind == "compressor":
        return "speed_corr_rel", 1.0 / RELATIVE_SPEED_UNITS[u]
    return "speed_corr_pct", 100.0 / RELATIVE_SPEED_UNITS[u]


def convert_flow(values, unit: str):
    """``values`` (array-like) in ``unit`` -> kg/s. A factor of 1 returns the values unchanged."""
    f = flow_factor(unit)
    return values if f == 1.0 else values * f


def convert_speed(values, unit: str, kind: str = "compressor"):
    """``values`` in ``unit`` -> the canonical speed unit of :func:`speed_target`."""
    _, f = speed_target(unit, kind)
    return values if f == 1.0 else values * f
