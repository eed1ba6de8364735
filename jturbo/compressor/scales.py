"""Reference scales that turn a map's corrected variables into the dimensionless groups of spec 01 §1.4.

The grey-box families work in (Ma, Phi, Psi). Those need the reference state (T_ref, p_ref), the impeller
tip radius r_c and the speed in rpm. Maps often lack some of them (relative-speed gas-turbine maps, maps
without a diameter or a reference state). Then the groups only need a *consistent* scale (spec 01 §1.4),
and :func:`scales_for` picks a documented nominal one and records which quantities are nominal, so every
fit report can say so:

- T_ref, p_ref absent: 298.15 K and 101325 Pa (the result is then a shape fit, not a correction).
- speed not in rpm (relative or percent): the top mapped speed line is given a tip Mach number of
  ``NOMINAL_TOP_MACH`` (1.2, a typical design tip Mach number of a centrifugal stage).
- radius absent: r_c is chosen so that the largest flow coefficient on the map is ``NOMINAL_PHI_MAX``
  (0.12, typical of the choke end of centrifugal compressors). This keeps Phi of order 0.1 on any map,
  whatever its flow unit, so the families' constraints (e.g. Canova's pole k3 > Phi) are equally well
  conditioned on an automotive map in kg/s and on a gas-turbine map in map units.

``Scales`` is a pytree of floats: maps with different scales reuse the same compiled fits.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jturbo import thermo
from jturbo.maps import CompressorMap

NOMINAL_T_REF_K = 298.15
NOMINAL_P_REF_PA = 101325.0
NOMINAL_TOP_MACH = 1.2
NOMINAL_PHI_MAX = 0.12


class Scales(NamedTuple):
    """Reference scales of one map (floats; a JAX pytree, so maps with other scales reuse compiled fits).

    T_ref_K [K], p_ref_Pa [Pa], radius_m [m] (impeller tip radius r_c), rpm_per_unit (map speed unit -> rpm),
    gas (:class:`jturbo.thermo.Gas`, air).
    """

    T_ref_K: float
    p_ref_Pa: float
    radius_m: float
    rpm_per_unit: float
    gas: thermo.Gas = thermo.AIR

    @property
    def R(self):
        return self.gas.R

    @property
    def cp(self):
        return self.gas.cp

    @property
    def k(self):
        return self.gas.k

    def rpm(self, speed):
        """Map speed -> rpm."""
        return speed * self.rpm_per_unit


def scales_for(m: CompressorMap) -> tuple[Scales, tuple[str, ...]]:
    """The scales of a compressor map and the names of those that are nominal (see module docstring)."""
    nominal = []
    meta = m.meta
    T_ref = meta.T_ref_K
    p_ref = meta.p_ref_Pa
    if T_ref is None:
        T_ref = NOMINAL_T_REF_K
        nominal.append("T_ref_K")
    if p_ref is None:
        p_ref = NOMINAL_P_REF_PA
        nominal.append("p_ref_Pa")
    air = thermo.AIR
    R, k = float(air.R), float(air.k)
    a_ref = float(np.sqrt(k * R * T_ref))
    speed = np.asarray(m.speed, dtype=float)
    flow = np.asarray(m.mass_flow, dtype=float)
    radius = meta.diameter_m / 2.0 if meta.diameter_m else None
    unit = meta.speed_unit
    if unit == "rpm":
        rpm_per_unit = 1.0
    else:
        rpm_per_unit = 1.0  # replaced below by the nominal scale
    if unit != "rpm":
        nominal.append("speed_rpm")
    if radius is None:
        nominal.append("radius_m")
    if unit != "rpm":
        # tip speed per unit speed follows from the nominal top Mach number; if the radius is unknown as
        # well, it is fixed below by the flow coefficient rule and the rpm scale follows from both.
        u_top = NOMINAL_TOP_MACH * a_ref
    rho = p_ref / (R * T_ref)
    if radius is None:
        # Phi = m / (rho pi r^2 U) (spec (2.38) with U = pi N r / 30); pick r so that max Phi = NOMINAL_PHI_MAX
        if unit == "rpm":
            # U = pi N r / 30 -> Phi = 30 m / (rho pi^2 r^3 N)
            r3 = np.max(30.0 * flow / (rho * np.pi**2 * np.maximum(speed, 1e-12) * NOMINAL_PHI_MAX))
            radius = float(np.cbrt(r3))
        else:
            # U scales with speed: U = u_top * N / N_top
            u = u_top * speed / np.max(speed)
            r2 = np.max(flow / (rho * np.pi * np.maximum(u, 1e-12) * NOMINAL_PHI_MAX))
            radius = float(np.sqrt(r2))
    if unit != "rpm":
        # rpm per unit such that U(N_top) = u_top for the chosen radius
        rpm_per_unit = float(u_top * 30.0 / (np.pi * radius * np.max(speed)))
    return Scales(float(T_ref), float(p_ref), float(radius), float(rpm_per_unit), air), tuple(nominal)


def tip_speed(scales: Scales, speed):
    """Blade tip speed U_c = pi N r_c / 30 [m/s] for a map speed (spec 01 §1.4)."""
    return thermo.blade_tip_speed(scales.rpm(speed), scales.radius_m)


def mach(scales: Scales, speed):
    """Tip Mach number Ma = U_c / sqrt(k R T_ref), spec (2.37)."""
    return thermo.inlet_mach_number(scales.rpm(speed), scales.radius_m, scales.T_ref_K, scales.gas)


def flow_coefficient(scales: Scales, speed, mass_flow):
    """Phi = m_corr R T_ref / ((pi^2/30) r_c^3 p_ref N), spec (2.38)."""
    return thermo.flow_coefficient(mass_flow, scales.rpm(speed), scales.radius_m, scales.T_ref_K,
                                   scales.p_ref_Pa, scales.gas)


def mass_flow_from_phi(scales: Scales, speed, phi):
    """Inverse of :func:`flow_coefficient`: m_corr [map flow unit]."""
    return thermo.mass_flow_from_flow_coefficient(phi, scales.rpm(speed), scales.radius_m, scales.T_ref_K,
                                                  scales.p_ref_Pa, scales.gas)


def head_parameter(scales: Scales, speed, pressure_ratio):
    """Psi = 2 cp T_ref (Pi^((k-1)/k) - 1) / U_c^2, spec (2.39)."""
    return thermo.head_coefficient(pressure_ratio, scales.rpm(speed), scales.radius_m, scales.T_ref_K,
                                   scales.gas)


def pressure_ratio_from_psi(scales: Scales, speed, psi):
    """Inverse of :func:`head_parameter`: Pi = (1 + Psi U_c^2 / (2 cp T_ref))^(k/(k-1))."""
    return thermo.pressure_ratio_from_head_coefficient(psi, scales.rpm(speed), scales.radius_m,
                                                       scales.T_ref_K, scales.gas)
