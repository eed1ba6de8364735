"""Turbine map families (spec 03): one module per family, a registry, and the fitted-model type.

Families: ``canova_turbine`` / ``canova_turbine_staged`` (Canova grey box, thesis §2.5),
``jk_effective_area`` (Jensen & Kristensen, fixed geometry), ``vgt_nozzle`` (Moraal's modified nozzle),
``mlp_turbine`` (a small MLP with physics penalties). See :mod:`jturbo.turbine.base` for the contract.
"""

from jturbo.turbine.base import AbstractTurbineFamily, FamilyError, TurbineFit
from jturbo.turbine.registry import family_names, get_family
from jturbo.turbine.scales import TurbineScales, scales_for

__all__ = ["AbstractTurbineFamily", "FamilyError", "TurbineFit", "TurbineScales", "family_names", "get_family",
           "scales_for"]
