"""Isentropic and thermo-mechanical efficiencies, outlet temperatures and powers (spec 01 (1.4), (1.10)-(1.12)).

Temperatures [K], mass flows [kg/s], powers [W]; ratios as in spec 01: compressor
``Pi_c = p02 / p01 >= 1``, turbine expansion ratio ``Pi_t = p03 / p04 >= 1``. Gas properties come from
a :class:`~jturbo.thermo.gas.Gas` (air for the compressor, exhaust for the turbine by default); pass a
``Gas`` with array leaves, e.g. :func:`~jturbo.thermo.nasa.air_gas` at a mean temperature, for
temperature-dependent properties.

At zero pressure rise (Pi = 1) the efficiency definitions are 0/0 and return NaN: that is the
mathematics, not a failure; maps do not contain such points.
"""

from __future__ import annotations

from jturbo.arrays import asarray
from jturbo.thermo.gas import AIR, EXHAUST, Gas


def isentropic_temperature_ratio(Pi, k):
    """Isentropic temperature ratio ``T2s / T1 = Pi**((k - 1) / k)`` for pressure ratio Pi = p2/p1 [-]."""
    return asarray(Pi) ** ((k - 1.0) / k)


def compressor_isentropic_efficiency(T01, T02, Pi_c, gas: Gas = AIR):
    """Compressor isentropic (total-to-total) efficiency [-], spec (1.4).

    ``eta_c = (Pi_c**((k-1)/k) - 1) / (T02/T01 - 1)``, k of ``gas``.
    """
    return (isentropic_temperature_ratio(Pi_c, gas.k) - 1.0) / (asarray(T02) / T01 - 1.0)


def compressor_outlet_temperature(T01, Pi_c, eta_c, gas: Gas = AIR):
    """Compressor outlet total temperature [K]: (1.4) solved for T02.

    ``T02 = T01 * (1 + (Pi_c**((k-1)/k) - 1) / eta_c)``.
    """
    return asarray(T01) * (1.0 + (isentropic_temperature_ratio(Pi_c, gas.k) - 1.0) / eta_c)


def compressor_power(m_c, T01, T02, gas: Gas = AIR):
    """Compressor power [W], spec (1.11): ``P_c = m_c * cp_c * (T02 - T01)``."""
    return asarray(m_c) * gas.cp * (asarray(T02) - T01)


def compressor_power_from_efficiency(m_c, T01, Pi_c, eta_c, gas: Gas = AIR):
    """Compressor power [W] from (1.11) with T02 from (1.4): ``m_c cp T01 (Pi_c**((k-1)/k) - 1) / eta_c``.

    With corrected flow and T01 = T_ref this is the corrected power of the Canova model, spec (2.44).
    """
    return asarray(m_c) * gas.cp * T01 * (isentropic_temperature_ratio(Pi_c, gas.k) - 1.0) / eta_c


def compressor_efficiency_from_power(P_c, m_c, T01, Pi_c, gas: Gas = AIR):
    """Compressor efficiency [-] from power [W], spec (2.44): ``eta_c = m_c cp T01 (Pi_c**((k-1)/k) - 1) / P_c``."""
    return asarray(m_c) * gas.cp * T01 * (isentropic_temperature_ratio(Pi_c, gas.k) - 1.0) / P_c


def turbine_isentropic_efficiency(T03, T04, Pi_t, gas: Gas = EXHAUST):
    """Turbine isentropic (total-to-total) efficiency [-], spec (1.10).

    ``eta_t = (1 - T04/T03) / (1 - (1/Pi_t)**((k-1)/k))`` with Pi_t = p03/p04, k of ``gas``.
    """
    return (1.0 - asarray(T04) / T03) / (1.0 - isentropic_temperature_ratio(1.0 / asarray(Pi_t), gas.k))


def turbine_outlet_temperature(T03, Pi_t, eta_t, gas: Gas = EXHAUST):
    """Turbine outlet total temperature [K]: (1.10) solved for T04.

    ``T04 = T03 * (1 - eta_t * (1 - (1/Pi_t)**((k-1)/k)))``.
    """
    return asarray(T03) * (1.0 - eta_t * (1.0 - isentropic_temperature_ratio(1.0 / asarray(Pi_t), gas.k)))


def turbine_power(m_t, T03, T04, gas: Gas = EXHAUST):
    """Turbine power [W]: ``P_t = m_t * cp_t * (T03 - T04)`` (the turbine counterpart of (1.11))."""
    return asarray(m_t) * gas.cp * (asarray(T03) - T04)


def turbine_power_from_efficiency(m_t, T03, Pi_t, eta_t, gas: Gas = EXHAUST):
    """Turbine power [W] with T04 from (1.10): ``P_t = m_t cp_t T03 eta_t (1 - (1/Pi_t)**((k-1)/k))``."""
    return (
        asarray(m_t)
        * gas.cp
        * T03
        * eta_t
        * (1.0 - isentropic_temperature_ratio(1.0 / asarray(Pi_t), gas.k))
    )


def thermomechanical_efficiency(m_c, T01, T02, m_t, T03, Pi_t, air: Gas = AIR, exhaust: Gas = EXHAUST):
    """Turbine thermo-mechanical efficiency eta_tm = eta_m * eta_t [-], spec (1.12).

    ``eta_tm = m_c cp_c (T02 - T01) / (m_t cp_t T03 (1 - (1/Pi_t)**((k_t-1)/k_t)))``: compressor power over
    the turbine's isentropic power, so it needs no (heat-flux-biased) T04.
    """
    P_c = compressor_power(m_c, T01, T02, air)
    P_is = asarray(m_t) * exhaust.cp * T03 * (
        1.0 - isentropic_temperature_ratio(1.0 / asarray(Pi_t), exhaust.k)
    )
    return P_c / P_is
