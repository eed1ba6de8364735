"""Turbine family registry: name -> family class (``module:Class``, imported on first use).

Adding a family is one module plus one line here (:class:`jturbo.family.Registry`).
"""

from __future__ import annotations

from jturbo.family import Registry
from jturbo.turbine.base import AbstractTurbineFamily, FamilyError  # noqa: F401  (re-exported)

REGISTRY = Registry("turbine", AbstractTurbineFamily, {
    "canova_turbine": "jturbo.turbine.canova:CanovaTurbine",
    "canova_turbine_staged": "jturbo.turbine.canova_staged:CanovaTurbineStaged",
    "jk_effective_area": "jturbo.turbine.effective_area:JKEffectiveArea",
    "vgt_nozzle": "jturbo.turbine.vgt_nozzle:VGTNozzle",
    "mlp_turbine": "jturbo.turbine.mlp:TurbineMLP",
})

family_names = REGISTRY.family_names
family_class = REGISTRY.family_class
get_family = REGISTRY.get_family
