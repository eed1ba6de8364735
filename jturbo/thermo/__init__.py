"""Thermodynamics layer (pure JAX, float64): gas properties, corrected variables, efficiencies,
dimensionless groups and orifice flow (spec 01, spec 03 §3.2, spec 05 §5.1).

Every function is elementwise on scalars or broadcasting arrays and safe under ``jit``, ``vmap`` and
``grad`` (no Python branching on values). Modules:

* :mod:`~jturbo.thermo.gas` — constants and the :class:`Gas` pytree (R, cp; k derived)
* :mod:`~jturbo.thermo.nasa` — cp(T), h(T), s0(T), k(T) from NASA-7 polynomials; air, diesel exhaust, mixtures
* :mod:`~jturbo.thermo.corrections` — (1.1)-(1.3), (1.5)-(1.9) and inverses
* :mod:`~jturbo.thermo.efficiency` — (1.4), (1.10)-(1.12), outlet temperatures, powers
* :mod:`~jturbo.thermo.groups` — (2.37)-(2.39), (2.45) and inverses
* :mod:`~jturbo.thermo.flow` — orifice flow (4.1)-(4.4), regularised and bidirectional; (2.48)-(2.52)
"""

from types import ModuleType as _ModuleType

from jturbo import _config  # noqa: F401  (float64 before any array is made)
from jturbo.thermo._checks import ThermoInputError
from jturbo.thermo.corrections import (
    compressor_pressure_ratio,
    corrected_from_flow_parameter,
    corrected_mass_flow,
    corrected_speed,
    flow_parameter_from_corrected,
    invert_ratio,
    mass_flow_from_corrected,
    mass_flow_from_flow_parameter,
    rereference_mass_flow,
    rereference_speed,
    speed_from_corrected,
    speed_from_speed_parameter,
    turbine_expansion_ratio,
    turbine_flow_parameter,
    turbine_speed_parameter,
)
from jturbo.thermo.efficiency import (
    compressor_efficiency_from_power,
    compressor_isentropic_efficiency,
    compressor_outlet_temperature,
    compressor_power,
    compressor_power_from_efficiency,
    isentropic_temperature_ratio,
    thermomechanical_efficiency,
    turbine_isentropic_efficiency,
    turbine_outlet_temperature,
    turbine_power,
    turbine_power_from_efficiency,
)
from jturbo.thermo.flow import (
    DEFAULT_DELTA,
    choked_flow_function,
    critical_pressure_ratio,
    effective_expansion_ratio,
    flow_function,
    flow_function_regularized,
    orifice_mass_flow,
    orifice_mass_flow_bidirectional,
    orifice_mass_flow_regularized,
    polytropic_exponent,
    polytropic_flow_function,
    polytropic_reduced_mass_flow,
    zero_flow_expansion_ratio,
)
from jturbo.thermo.gas import (
    AIR,
    CP_AIR,
    CP_EXHAUST,
    EXHAUST,
    K_AIR,
    K_EXHAUST,
    R_AIR,
    R_EXHAUST,
    R_UNIVERSAL,
    Gas,
)
from jturbo.thermo.groups import (
    blade_speed_ratio,
    blade_tip_speed,
    expansion_ratio_from_blade_speed_ratio,
    flow_coefficient,
    head_coefficient,
    inlet_mach_number,
    mass_flow_from_flow_coefficient,
    pressure_ratio_from_head_coefficient,
    speed_from_mach_number,
    speed_from_tip_speed,
    spouting_velocity,
)
from jturbo.thermo.nasa import (
    MOLAR_MASS,
    SPECIES,
    X_AIR,
    air_gas,
    cp_air,
    cp_exhaust,
    diesel_exhaust_mole_fractions,
    exhaust_gas,
    h_air,
    h_exhaust,
    k_air,
    k_exhaust,
    mass_to_mole_fractions,
    mixture_cp,
    mixture_gas,
    mixture_h,
    mixture_k,
    mixture_molar_mass,
    mixture_R,
    mixture_s0,
    mole_to_mass_fractions,
    species_cp_molar,
    species_h_molar,
    species_s0_molar,
)

__all__ = [
    name for name, obj in globals().items() if not name.startswith("_") and not isinstance(obj, _ModuleType)
]
