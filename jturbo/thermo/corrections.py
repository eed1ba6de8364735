"""Corrected (referred) map variables and their inverses (spec 01 §1.2-1.3, (1.1)-(1.3), (1.5)-(1.9)).

Units: mass flow [kg/s], temperatures [K], pressures [Pa] (any unit works for pressures as long as
p0 and p_ref share it), speeds in any unit (rpm in jturbo maps; the correction is a pure factor).
The compressor uses its inlet total state (T01, p01), the turbine its inlet total state (T03, p03)
and its own reference (T_ref,t, p_ref,t): the formulas are the same, so one function serves both.
All functions are elementwise and broadcast.
"""

from __future__ import annotations

import jax.numpy as jnp


def corrected_mass_flow(m, T0, p0, T_ref, p_ref):
    """Corrected mass flow [kg/s], spec (1.1) (compressor) and (1.5) (turbine).

    ``m_corr = m * sqrt(T0 / T_ref) / (p0 / p_ref)``; m the physical flow [kg/s], (T0, p0) the inlet
    total state, (T_ref, p_ref) the map's reference state.
    """
    return jnp.asarray(m) * jnp.sqrt(jnp.asarray(T0) / T_ref) / (jnp.asarray(p0) / p_ref)


def mass_flow_from_corrected(m_corr, T0, p0, T_ref, p_ref):
    """Physical mass flow [kg/s] from corrected flow: inverse of spec (1.1)/(1.5).

    ``m = m_corr * (p0 / p_ref) / sqrt(T0 / T_ref)``.
    """
    return jnp.asarray(m_corr) * (jnp.asarray(p0) / p_ref) / jnp.sqrt(jnp.asarray(T0) / T_ref)


def corrected_speed(N, T0, T_ref):
    """Corrected speed, spec (1.3) (compressor) and (1.8) (turbine): ``N_corr = N / sqrt(T0 / T_ref)``."""
    return jnp.asarray(N) / jnp.sqrt(jnp.asarray(T0) / T_ref)


def speed_from_corrected(N_corr, T0, T_ref):
    """Physical speed from corrected speed: inverse of spec (1.3)/(1.8), ``N = N_corr * sqrt(T0 / T_ref)``."""
    return jnp.asarray(N_corr) * jnp.sqrt(jnp.asarray(T0) / T_ref)


def turbine_flow_parameter(m, T0, p0):
    """Turbine flow parameter TFP = m * sqrt(T03) / p03 [kg K^0.5 / (s Pa)], spec (1.6).

    Also Moraal's compressor flow parameter phi = m_c sqrt(T01) / p01 (M13). The value depends on the
    pressure unit (Pa here unless p0 is given in another unit).
    """
    return jnp.asarray(m) * jnp.sqrt(jnp.asarray(T0)) / jnp.asarray(p0)


def mass_flow_from_flow_parameter(tfp, T0, p0):
    """Mass flow [kg/s] from the flow parameter: inverse of spec (1.6), ``m = TFP * p03 / sqrt(T03)``."""
    return jnp.asarray(tfp) * jnp.asarray(p0) / jnp.sqrt(jnp.asarray(T0))


def turbine_speed_parameter(N, T0):
    """Turbine speed parameter TSP = N / sqrt(T03) [speed unit / K^0.5], spec (1.9) (Moraal M13 for compressors)."""
    return jnp.asarray(N) / jnp.sqrt(jnp.asarray(T0))


def speed_from_speed_parameter(tsp, T0):
    """Speed from the speed parameter: inverse of spec (1.9), ``N = TSP * sqrt(T03)``."""
    return jnp.asarray(tsp) * jnp.sqrt(jnp.asarray(T0))


def flow_parameter_from_corrected(m_corr, T_ref, p_ref):
    """Flow parameter from corrected flow: ``TFP = m_corr * sqrt(T_ref) / p_ref`` (from (1.5) and (1.6))."""
    return jnp.asarray(m_corr) * jnp.sqrt(T_ref) / p_ref


def corrected_from_flow_parameter(tfp, T_ref, p_ref):
    """Corrected flow [kg/s] from the flow parameter: ``m_corr = TFP * p_ref / sqrt(T_ref)``."""
    return jnp.asarray(tfp) * p_ref / jnp.sqrt(T_ref)


def rereference_mass_flow(m_corr, T_ref_from, p_ref_from, T_ref_to, p_ref_to):
    """Corrected flow re-expressed for another reference state (apply (1.1) inverse then (1.1))."""
    return jnp.asarray(m_corr) * jnp.sqrt(T_ref_from / jnp.asarray(T_ref_to)) * (p_ref_to / jnp.asarray(p_ref_from))


def rereference_speed(N_corr, T_ref_from, T_ref_to):
    """Corrected speed re-expressed for another reference temperature (apply (1.3) inverse then (1.3))."""
    return jnp.asarray(N_corr) * jnp.sqrt(T_ref_from / jnp.asarray(T_ref_to))


def compressor_pressure_ratio(p01, p02):
    """Compressor total-to-total pressure ratio ``Pi_c = p02 / p01`` [-], spec (1.2)."""
    return jnp.asarray(p02) / jnp.asarray(p01)


def turbine_expansion_ratio(p03, p04):
    """Turbine expansion ratio ``Pi_t = p03 / p04`` [-] (>= 1 for forward flow), spec (1.7).

    jturbo uses this convention throughout; for sources giving p04/p03 use :func:`invert_ratio`.
    """
    return jnp.asarray(p03) / jnp.asarray(p04)


def invert_ratio(ratio):
    """``1 / ratio``: converts a turbine p04/p03 ratio to the p03/p04 convention of (1.7) and back."""
    return 1.0 / jnp.asarray(ratio)
