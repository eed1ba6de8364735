"""Paths of the shared turbine maps (a plain module, importable by the turbine test files and conftest)."""

from __future__ import annotations

from testpaths import CANONICAL

TURBOTOOLS = CANONICAL / "turbotools_fixed_turbine.csv"
NPSS_TURBINES = sorted(CANONICAL.glob("npss_*_turbine.csv"))
