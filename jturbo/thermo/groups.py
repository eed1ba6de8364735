"""Dimensionless groups of the grey-box models (spec 01 §1.4, (2.37)-(2.39), (2.45)).

Units: speeds N in rpm, radii r in m (r = D / 2; pass a nominal scale when the map has no diameter,
spec 01 §1.4: the groups only need a consistent scale), temperatures [K], pressures [Pa], mass flows
[kg/s]. Compressor groups use the corrected variables with the reference state (T_ref, p_ref); gas
properties come from a :class:`~jturbo.thermo.gas.Gas` (air for compressors, exhaust for turbines).

Singular points (inherent to the definitions): Phi, Psi and their inverses divide by N (or U), so
N = 0 gives inf/NaN; U/C divides by the spouting velocity, which is 0 at Pi_t = 1 (U/C -> +inf).
"""

from __future__ import annotations

import numpy as np

from jturbo.arrays import array_namespace, asarray
from jturbo.thermo.efficiency import isentropic_temperature_ratio
from jturbo.thermo.gas import AIR, EXHAUST, Gas


def blade_tip_speed(N, r):
    """Blade tip speed ``U = pi * N * r / 30`` [m/s]; N [rpm], r tip radius [m] (spec 01 §1.4)."""
    return np.pi * asarray(N) * r / 30.0


def speed_from_tip_speed(U, r):
    """Speed [rpm] from tip speed [m/s]: ``N = 30 U / (pi r)``."""
    return 30.0 * asarray(U) / (np.pi * r)


def inlet_mach_number(N, r, T_ref, gas: Gas = AIR):
    """Inlet (tip) Mach number, spec (2.37): ``Ma = U_c / sqrt(k R T_ref)`` with U_c = pi N r / 30.

    N is the corrected speed [rpm] when T_ref is the map reference temperature [K].
    """
    return blade_tip_speed(N, r) / array_namespace(T_ref, gas.k).sqrt(gas.k * gas.R * T_ref)


def speed_from_mach_number(Ma, r, T_ref, gas: Gas = AIR):
    """Corrected speed [rpm] from inlet Mach number: inverse of spec (2.37)."""
    return speed_from_tip_speed(asarray(Ma) * array_namespace(T_ref, gas.k).sqrt(gas.k * gas.R * T_ref), r)


def flow_coefficient(m_corr, N, r, T_ref, p_ref, gas: Gas = AIR):
    """Flow coefficient, spec (2.38): ``Phi = m_corr R T_ref / ((pi**2 / 30) r**3 p_ref N)`` [-].

    Equivalent to Moraal (M25) ``Phi = m / (rho01 (pi/4) D**2 U_c)`` with rho01 = p_ref / (R T_ref).
    """
    return asarray(m_corr) * gas.R * T_ref / ((np.pi**2 / 30.0) * r**3 * p_ref * asarray(N))


def mass_flow_from_flow_coefficient(Phi, N, r, T_ref, p_ref, gas: Gas = AIR):
    """Corrected mass flow [kg/s] from the flow coefficient: inverse of spec (2.38)."""
    return asarray(Phi) * (np.pi**2 / 30.0) * r**3 * p_ref * asarray(N) / (gas.R * T_ref)


def head_coefficient(Pi_c, N, r, T_ref, gas: Gas = AIR):
    """Head (work) coefficient, spec (2.39): ``Psi = 2 cp T_ref (Pi_c**((k-1)/k) - 1) / U_c**2`` [-]."""
    U = blade_tip_speed(N, r)
    return 2.0 * gas.cp * T_ref * (isentropic_temperature_ratio(Pi_c, gas.k) - 1.0) / U**2


def pressure_ratio_from_head_coefficient(Psi, N, r, T_ref, gas: Gas = AIR):
    """Pressure ratio from the head coefficient: inverse of spec (2.39).

    ``Pi_c = (1 + Psi U_c**2 / (2 cp T_ref))**(k/(k-1))``. A head below the physical minimum
    (base <= 0, i.e. Pi_c <= 0) is clipped to Pi_c = 0 (zero gradient there) instead of NaN.
    """
    U = blade_tip_speed(N, r)
    base = 1.0 + asarray(Psi) * U**2 / (2.0 * gas.cp * T_ref)
    k = gas.k
    pos = base > 0.0
    xp = array_namespace(base, k)
    return xp.where(pos, xp.where(pos, base, 1.0) ** (k / (k - 1.0)), 0.0)


def spouting_velocity(Pi_t, T0, gas: Gas = EXHAUST):
    """Isentropic (spouting) velocity ``C = sqrt(2 cp T0 (1 - (1/Pi_t)**((k-1)/k)))`` [m/s], Pi_t = p03/p04.

    Returns 0 for Pi_t <= 1 (no expansion), with a finite (zero) gradient there.
    """
    x = 1.0 - isentropic_temperature_ratio(1.0 / asarray(Pi_t), gas.k)
    inner = 2.0 * gas.cp * T0 * x
    pos = inner > 0.0
    xp = array_namespace(inner)
    return xp.where(pos, xp.sqrt(xp.where(pos, inner, 1.0)), 0.0)


def blade_speed_ratio(N_corr, r, Pi_t, T_ref, gas: Gas = EXHAUST):
    """Turbine blade (tip) speed ratio U/C [-], spec (2.45).

    ``U/C = (pi N_corr r / 30) / sqrt(2 cp_t T_ref (1 - (1/Pi_t)**((k_t-1)/k_t)))``; N_corr [rpm],
    r rotor inlet radius [m], Pi_t = p03/p04. Tends to +inf as Pi_t -> 1 (returns inf at Pi_t <= 1).
    """
    return blade_tip_speed(N_corr, r) / spouting_velocity(Pi_t, T_ref, gas)


def expansion_ratio_from_blade_speed_ratio(uc, N_corr, r, T_ref, gas: Gas = EXHAUST):
    """Expansion ratio p03/p04 from U/C: inverse of spec (2.45).

    ``Pi_t = (1 - (U/uc)**2 / (2 cp T_ref))**(-k/(k-1))``. Where U/C is so small that the required
    spouting velocity exceeds its maximum sqrt(2 cp T_ref) (infinite expansion), returns +inf.
    """
    U = blade_tip_speed(N_corr, r)
    base = 1.0 - (U / asarray(uc)) ** 2 / (2.0 * gas.cp * T_ref)
    k = gas.k
    pos = base > 0.0
    xp = array_namespace(base, k)
    return xp.where(pos, xp.where(pos, base, 1.0) ** (-k / (k - 1.0)), np.inf)
