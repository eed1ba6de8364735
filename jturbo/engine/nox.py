"""Extended Zeldovich thermal NO (spec 06 §6.3, (2.24)-(2.27)), pure JAX.

With N in quasi-steady state and O, O2, OH, H, N2 at their equilibrium values in the burned gas
(Heywood, Internal Combustion Engine Fundamentals, 1988, eq. 11.8; Lavoie, Heywood & Keck, 1970)::

    (2.24)  (1/V) d[NO]/dt = 2 R1 (1 - alpha^2) / (1 + alpha R1 / (R2 + R3)),   alpha = [NO]/[NO]_e
    (2.25)  R1 = k1+ [O]_e [N2]_e        (O + N2 -> NO + N)
    (2.26)  R2 = k2- [NO]_e [O]_e        (NO + O -> N + O2)
    (2.27)  R3 = k3- [NO]_e [H]_e        (NO + H -> N + OH)
    k1+ = 7.6e13 exp(-38000/T),  k2- = 1.5e9 T exp(-19500/T),  k3- = 2.0e14 exp(-23650/T)   [cm^3/(mol s)]

Concentrations [mol/cm^3], T [K]; the rate returned is in mol/(m^3 s) (SI). The constants are the
spec's (Heywood Table 11.1). ``k1_scale`` multiplies k1+ (a calibration handle; 1 = the table).
Measured (tests/engine/test_chemistry.py): with these constants the initial rate ([NO] = 0) is 0.65-0.68 of
Cantera's GRI-Mech 3.0 net NO production at equilibrium O/H/OH/N2 and quasi-steady N (2200-2700 K); with
GRI's own k1+ in the same formula it agrees within 10 %: the difference is the k1+ constant (GRI's
N + NO <=> N2 + O is 1.5x Heywood's), not the model form.
"""

from __future__ import annotations

import jax.numpy as jnp

from jturbo.engine.species import I_H, I_N2, I_NO, I_O

K1F_A, K1F_TA = 7.6e13, 38000.0
K2R_A, K2R_TA = 1.5e9, 19500.0
K3R_A, K3R_TA = 2.0e14, 23650.0


def zeldovich_rates(T):
    """(k1+, k2-, k3-) [cm^3/(mol s)] at T [K], spec (2.25)-(2.27)."""
    return (K1F_A * jnp.exp(-K1F_TA / T), K2R_A * T * jnp.exp(-K2R_TA / T), K3R_A * jnp.exp(-K3R_TA / T))


def no_formation_rate(T, C_eq, C_NO, k1_scale=1.0, k1f=None):
    """d[NO]/dt [mol/(m^3 s)] by (2.24) at T [K].

    ``C_eq``: equilibrium concentrations of the 12 equilibrium species [mol/m^3] (SPECIES order; O, H, N2,
    NO used); ``C_NO``: actual NO concentration [mol/m^3]. ``k1f`` overrides k1+ [cm^3/(mol s)] (to test
    the form with another mechanism's rate constant).
    """
    k1, k2, k3 = zeldovich_rates(T)
    if k1f is not None:
        k1 = k1f
    c = 1e-6  # mol/m^3 -> mol/cm^3
    O, H, N2, NOe = C_eq[..., I_O] * c, C_eq[..., I_H] * c, C_eq[..., I_N2] * c, C_eq[..., I_NO] * c
    R1 = k1_scale * k1 * O * N2
    R2 = k2 * NOe * O
    R3 = k3 * NOe * H
    alpha = C_NO * c / (NOe + 1e-300)
    return 2.0 * R1 * (1.0 - alpha**2) / (1.0 + alpha * R1 / (R2 + R3 + 1e-300)) / c
