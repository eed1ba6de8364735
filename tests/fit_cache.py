"""Cheap fits of every registered family, shared by the test modules that exercise all families.

One fit per (family, map variant) per test process (``functools.lru_cache``), with a small iteration cap:
these tests check what is done WITH a fit (reports, JSON, figures, traceable predictions), not how good
the fit is. Compressor families are fitted to the bundled GT35V map, turbine families to the TurboTools
fixed-geometry sample map; ``efficiency=False`` drops the efficiency column first (a map without
efficiency data). Compiled solvers are shared with the lab tests through JAX's persistent cache.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import jturbo
from jturbo.cli.compare import enable_compilation_cache
from jturbo.compressor import registry as compressor_registry
from jturbo.turbine import registry as turbine_registry
from testpaths import CANONICAL, JAX_CACHE

COMPRESSOR_MAP = CANONICAL / "gt35v_compressor.csv"
TURBINE_MAP = CANONICAL / "turbotools_fixed_turbine.csv"
COMPRESSOR_FAMILIES = tuple(compressor_registry.family_names())
TURBINE_FAMILIES = tuple(turbine_registry.family_names())
ALL_FAMILIES = COMPRESSOR_FAMILIES + TURBINE_FAMILIES
#: iteration cap of every least-squares stage (a cheap fit; the tests do not judge its quality)
MAX_STEPS = 20
#: the families whose first fit in a process costs 20-55 s (compilation of their multistart / kernels)
DATA_DRIVEN = frozenset({"mls", "mlp", "mlp_model1", "hybrid", "mlp_turbine"})


def family_params(names=ALL_FAMILIES):
    """``pytest.param`` per family name, the data-driven ones marked ``slow`` (deselect: ``-m "not slow"``)."""
    import pytest

    return [pytest.param(n, marks=pytest.mark.slow) if n in DATA_DRIVEN else n for n in names]

enable_compilation_cache(JAX_CACHE)


def kind_of_family(name: str) -> str:
    return "compressor" if name in COMPRESSOR_FAMILIES else "turbine"


def map_path(name: str) -> Path:
    """The bundled map a family is fitted to here."""
    return COMPRESSOR_MAP if kind_of_family(name) == "compressor" else TURBINE_MAP


@functools.lru_cache(maxsize=None)
def bundled_map(kind: str, efficiency: bool = True):
    m = jturbo.read_map(COMPRESSOR_MAP if kind == "compressor" else TURBINE_MAP)
    return m if efficiency else dataclasses.replace(m, efficiency=None)


@functools.lru_cache(maxsize=None)
def family_fit(name: str, efficiency: bool = True):
    """The cheap fit of family ``name`` to its bundled map (without its efficiency column if not
    ``efficiency``)."""
    return jturbo.fit(bundled_map(kind_of_family(name), efficiency), family=name, max_steps=MAX_STEPS)
