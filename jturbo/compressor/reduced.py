"""Reduced (dimensionless) map coordinates shared by the ZSLM and ellipse families.

With the scales of :mod:`jturbo.compressor.scales` (T_ref, p_ref, tip radius r_c, gas R, cp, k):

- reduced speed ``n = Ma = U_c / a_ref`` (tip Mach number, spec (2.37)), ``a_ref = sqrt(k R T_ref)``;
- reference flow ``W_ref = rho_ref * pi r_c^2 * a_ref`` [map flow unit], ``rho_ref = p_ref / (R T_ref)``:
  the flow through the impeller tip circle at sonic speed;
- reduced flow ``q = m_corr / W_ref``; then the flow coefficient of spec (2.38) is ``Phi = q / n``
  (because ``Phi = m / (rho pi r_c^2 U_c)``);
- head ratio ``h = Pi^((k-1)/k) - 1`` = isentropic temperature rise / T_ref; the head parameter of
  spec (2.39) is ``Psi = 2 h / ((k - 1) n^2)`` (because ``cp T_ref / a_ref^2 = 1 / (k - 1)``).

These keep every family's parameters of order one on any map, whatever the flow unit, and make the
limits of spec 02 §2.8 explicit: ``n -> 0`` is standstill, ``h = 0`` is ``Pi = 1``.
"""

from __future__ import annotations

import numpy as np

from jturbo.arrays import array_namespace
from jturbo.compressor.scales import Scales, mach


def reference_flow(scales: Scales):
    """W_ref = p_ref / (R T_ref) * pi r_c^2 * sqrt(k R T_ref) [map flow unit]."""
    rho = scales.p_ref_Pa / (scales.R * scales.T_ref_K)
    return rho * np.pi * scales.radius_m**2 * array_namespace(scales).sqrt(scales.k * scales.R * scales.T_ref_K)


def reduced_speed(scales: Scales, speed):
    """n = Ma, the tip Mach number of the map speed (spec (2.37))."""
    return mach(scales, speed)


def reduced_flow(scales: Scales, mass_flow):
    """q = m_corr / W_ref."""
    return mass_flow / reference_flow(scales)


def mass_flow_from_reduced(scales: Scales, q):
    """m_corr = q * W_ref [map flow unit]."""
    return q * reference_flow(scales)


def head_exponent(scales: Scales):
    """(k - 1) / k."""
    return (scales.k - 1.0) / scales.k


def head_from_pressure_ratio(scales: Scales, pressure_ratio):
    """h = Pi^((k-1)/k) - 1 (isentropic temperature rise over T_ref)."""
    return pressure_ratio ** head_exponent(scales) - 1.0


def pressure_ratio_from_head(scales: Scales, h):
    """Pi = (1 + h)^(k/(k-1)), for h > -1."""
    return (1.0 + h) ** (1.0 / head_exponent(scales))


def head_from_psi(scales: Scales, psi, n):
    """h = (k - 1) / 2 * Psi * n^2 (spec (2.39) in reduced form)."""
    return 0.5 * (scales.k - 1.0) * psi * n**2
