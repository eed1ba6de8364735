"""Paths of the shared turbine maps (a plain module, importable by the turbine test files and conftest)."""

from __future__ import annotations

from testpaths import CANONICAL, TURBINE_MAPS

TURBOTOOLS = CANONICAL / "turbotools_fixed_turbine.csv"
NPSS_TURBINES = [p for p in TURBINE_MAPS if p.name.startswith("npss_")]
