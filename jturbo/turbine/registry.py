"""Turbine family registry: name -> family class (``module:Class``, imported on first use).

Adding a family is one module plus one line here.
"""

from __future__ import annotations

import importlib

from jturbo.turbine.base import AbstractTurbineFamily, FamilyError

_FAMILIES: dict[str, str] = {
    "canova_turbine": "jturbo.turbine.canova:CanovaTurbine",
    "canova_turbine_staged": "jturbo.turbine.canova_staged:CanovaTurbineStaged",
    "jk_effective_area": "jturbo.turbine.effective_area:JKEffectiveArea",
    "vgt_nozzle": "jturbo.turbine.vgt_nozzle:VGTNozzle",
    "mlp_turbine": "jturbo.turbine.mlp:TurbineMLP",
}


def family_names() -> list[str]:
    return list(_FAMILIES)


def family_class(name: str) -> type:
    try:
        target = _FAMILIES[name]
    except KeyError:
        raise FamilyError(f"unknown turbine family '{name}'; known: {', '.join(_FAMILIES)}") from None
    module, cls = target.split(":")
    return getattr(importlib.import_module(module), cls)


def get_family(name: str | AbstractTurbineFamily, **options) -> AbstractTurbineFamily:
    """The family registered as ``name`` (options are the family's dataclass fields)."""
    if isinstance(name, AbstractTurbineFamily):
        return name
    return family_class(name)(**options)
