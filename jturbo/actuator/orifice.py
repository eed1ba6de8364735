"""Compressible orifice flow for the actuator's passages, spec (4.1)-(4.4), regularised near Pi = 1.

A thin adapter over :mod:`jturbo.thermo.flow` (the package-wide implementation), fixing what the
actuator needs: air, one gas temperature on both sides (isothermal volumes, spec (4.5)), and the C1
quadratic regularisation of ``Psi`` in the band ``1 - delta < Pi <= 1`` (finite slope at zero flow, so
gradients stay finite and the ODE is not stiff there; see :func:`jturbo.thermo.flow.flow_function_regularized`).

- (4.1) ``Pi = p_d / p_u``; (4.2) ``Pi_crit = (2/(g+1))**(g/(g-1))``
- (4.3) ``m = p_u / sqrt(R*T_u) * CdA * Psi(Pi)``  [kg/s]
- (4.4) ``Psi`` subsonic/choked.
"""

from __future__ import annotations

from jturbo.thermo.flow import (
    critical_pressure_ratio,
    flow_function,
    flow_function_regularized,
    orifice_mass_flow_bidirectional,
)
from jturbo.thermo.gas import AIR

R_AIR = AIR.R  # J/(kg K)
GAMMA_AIR = AIR.k
DELTA = 0.01  # width of the regularised band of Psi near Pi = 1

__all__ = ["R_AIR", "GAMMA_AIR", "DELTA", "pi_crit", "psi", "psi_exact", "mass_flow_bidirectional"]


def pi_crit():
    """Critical pressure ratio of air, spec (4.2) (0.528)."""
    return critical_pressure_ratio(GAMMA_AIR)


def psi_exact(pi):
    """Unregularised flow function Psi(Pi) of air, spec (4.4) (unbounded slope at Pi -> 1)."""
    return flow_function(pi, GAMMA_AIR)


def psi(pi):
    """Regularised flow function of air (finite slope at Pi = 1; reverse flow for Pi > 1)."""
    return flow_function_regularized(pi, GAMMA_AIR, DELTA)


def mass_flow_bidirectional(p1, p2, T, cda):
    """Signed mass flow [kg/s] from side 1 to side 2 (positive when p1 > p2), spec (4.3).

    Pressures [Pa], common temperature ``T`` [K], effective area ``cda`` = Cd*A [m^2]. Zero at p1 = p2
    with a finite, continuous slope (regularised Psi).
    """
    return orifice_mass_flow_bidirectional(p1, T, p2, T, 1.0, cda, AIR, DELTA)
