"""Temperature-dependent ideal-gas properties from NASA 7-coefficient polynomials (spec 01 §1.5, spec 06 §6.2).

Species (in this order, :data:`SPECIES`): N2, O2, CO2, H2O, Ar. For each species and temperature range
the polynomials give (T in K, R_u the universal gas constant)::

    cp/R_u     = a1 + a2 T + a3 T^2 + a4 T^3 + a5 T^4
    h/(R_u T)  = a1 + a2 T/2 + a3 T^2/3 + a4 T^3/4 + a5 T^4/5 + a6/T
    s0/R_u     = a1 ln T + a2 T + a3 T^2/2 + a4 T^3/3 + a5 T^4/4 + a7

with the low-temperature set below ``T_MID = 1000 K`` and the high-temperature set above it.
``h`` is the absolute (chemical) enthalpy: it contains the enthalpy of formation at 298.15 K
(-241.8 kJ/mol for H2O, -393.5 kJ/mol for CO2, 0 for N2, O2, Ar), as a cycle model with combustion needs.
``s0`` is the standard-state entropy at p0 = 1 bar (no pressure or mixing term).

Coefficient sources:
    * O2 (TPIS89), CO2 (L7/88), H2O (L8/89): GRI-Mech 3.0 thermodynamic data (Smith et al., 1999,
      http://combustion.berkeley.edu/gri-mech/version30/text30.html), taken there from Burcat's /
      NASA Glenn thermochemical database; ranges 200-1000-3500 K.
    * N2 and Ar: NASA TM-4513 (McBride, Gordon & Reno, 1993, as distributed in Burcat's database),
      range 200-1000-6000 K (Ar: constant cp = 5/2 R_u).
    The fits reproduce the JANAF tables to about 0.1 % in cp at 300 and 1000 K (tested).

Validity: 200-3500 K. Outside it the kernels do **not** evaluate the polynomials (which diverge):
cp is held at its value at the nearest bound, and h and s0 are continued consistently with that
constant cp (h linearly, s0 logarithmically), so values, h' = cp and T s0' = cp stay continuous and
finite. The two polynomial sets are constrained to meet at 1000 K (cp, h and s0 jumps below 1e-7
relative, tested); the derivative dcp/dT has a small jump there.

Mixtures are ideal: molar properties are mole-fraction weighted; mass-specific ones divide by the
mixture molar mass. Composition arrays have the species on the last axis and broadcast against T.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jturbo.thermo._checks import require
from jturbo.thermo.gas import R_UNIVERSAL, Gas

SPECIES = ("N2", "O2", "CO2", "H2O", "Ar")

#: molar masses [kg/mol] (IUPAC standard atomic weights)
MOLAR_MASS = np.array([28.0134e-3, 31.9988e-3, 44.0095e-3, 18.01528e-3, 39.948e-3])

T_MIN = 200.0
T_MID = 1000.0
T_MAX = 3500.0

#: a1..a7 for T_MIN <= T < T_MID, rows in SPECIES order
NASA7_LOW = np.array(
    [
        [3.53100528, -1.23660987e-04, -5.02999437e-07, 2.43530612e-09, -1.40881235e-12, -1046.97628, 2.96747468],
        [3.78245636, -2.99673416e-03, 9.84730201e-06, -9.68129509e-09, 3.24372837e-12, -1063.94356, 3.65767573],
        [2.35677352, 8.98459677e-03, -7.12356269e-06, 2.45919022e-09, -1.43699548e-13, -48371.9697, 9.90105222],
        [4.19864056, -2.03643410e-03, 6.52040211e-06, -5.48797062e-09, 1.77197817e-12, -30293.7267, -0.849032208],
        [2.5, 0.0, 0.0, 0.0, 0.0, -745.375, 4.37967491],
    ]
)
#: a1..a7 for T_MID <= T <= T_MAX
NASA7_HIGH = np.array(
    [
        [2.95257626, 1.39690057e-03, -4.92631691e-07, 7.86010367e-11, -4.60755321e-15, -923.948645, 5.87189252],
        [3.28253784, 1.48308754e-03, -7.57966669e-07, 2.09470555e-10, -2.16717794e-14, -1088.45772, 5.45323129],
        [3.85746029, 4.41437026e-03, -2.21481404e-06, 5.23490188e-10, -4.72084164e-14, -48759.1660, 2.27163806],
        [3.03399249, 2.17691804e-03, -1.64072518e-07, -9.70419870e-11, 1.68200992e-14, -30004.2971, 4.96677010],
        [2.5, 0.0, 0.0, 0.0, 0.0, -745.375, 4.37967491],
    ]
)

#: dry air mole fractions (U.S. Standard Atmosphere 1976: N2 0.78084, O2 0.209476, Ar 0.00934,
#: CO2 0.000314; trace gases folded in by normalisation). Molar mass 28.965 g/mol -> R = 287.05 J/(kg K).
X_AIR = np.array([0.78084, 0.209476, 0.000314, 0.0, 0.00934])
X_AIR = X_AIR / X_AIR.sum()

#: default diesel fuel hydrogen-to-carbon atom ratio (CH_1.8, Heywood, Internal Combustion Engine
#: Fundamentals, §3.2)
DIESEL_H_TO_C = 1.8


def _coeffs(T):
    """Coefficient set per species for each T: shape T.shape + (5, 7)."""
    T = jnp.asarray(T)
    lo = jnp.asarray(NASA7_LOW)
    hi = jnp.asarray(NASA7_HIGH)
    return jnp.where((T < T_MID)[..., None, None], lo, hi)


def _cp_R_poly(T, a):
    T = T[..., None]
    return a[..., 0] + T * (a[..., 1] + T * (a[..., 2] + T * (a[..., 3] + T * a[..., 4])))


def _h_RT_poly(T, a):
    T = T[..., None]
    return (
        a[..., 0]
        + T * (a[..., 1] / 2 + T * (a[..., 2] / 3 + T * (a[..., 3] / 4 + T * a[..., 4] / 5)))
        + a[..., 5] / T
    )


def _s_R_poly(T, a):
    T = T[..., None]
    return (
        a[..., 0] * jnp.log(T)
        + T * (a[..., 1] + T * (a[..., 2] / 2 + T * (a[..., 3] / 3 + T * a[..., 4] / 4)))
        + a[..., 6]
    )


def _clamped(T):
    T = jnp.asarray(T, dtype=float)
    return T, jnp.clip(T, T_MIN, T_MAX)


def species_cp_molar(T):
    """Molar cp of each species [J/(mol K)], shape ``T.shape + (5,)``; T [K].

    NASA-7 cp/R_u polynomial; held constant at the bound outside 200-3500 K (module docstring).
    """
    _, Tc = _clamped(T)
    return R_UNIVERSAL * _cp_R_poly(Tc, _coeffs(Tc))


def species_h_molar(T):
    """Molar absolute enthalpy of each species [J/mol] (includes formation enthalpy), T [K].

    NASA-7 h/(R_u T) polynomial inside 200-3500 K; outside, ``h(Tb) + cp(Tb) (T - Tb)`` with Tb the
    nearest bound, so dh/dT = cp everywhere.
    """
    T, Tc = _clamped(T)
    a = _coeffs(Tc)
    h_b = R_UNIVERSAL * Tc[..., None] * _h_RT_poly(Tc, a)
    cp_b = R_UNIVERSAL * _cp_R_poly(Tc, a)
    return h_b + cp_b * (T - Tc)[..., None]


def species_s0_molar(T):
    """Molar standard-state entropy of each species at 1 bar [J/(mol K)], T [K].

    NASA-7 s0/R_u polynomial inside 200-3500 K; outside, ``s0(Tb) + cp(Tb) ln(T / Tb)``.
    """
    T, Tc = _clamped(T)
    a = _coeffs(Tc)
    s_b = R_UNIVERSAL * _s_R_poly(Tc, a)
    cp_b = R_UNIVERSAL * _cp_R_poly(Tc, a)
    T_pos = jnp.where(T > 0, T, Tc)  # keep log finite for nonsensical T <= 0
    return s_b + cp_b * jnp.log(T_pos / Tc)[..., None]


# --- composition ---------------------------------------------------------------------------------


def mixture_molar_mass(X):
    """Mixture molar mass M = sum_i X_i M_i [kg/mol]; X mole fractions, species on the last axis."""
    return jnp.sum(jnp.asarray(X) * MOLAR_MASS, axis=-1)


def mixture_R(X):
    """Mixture specific gas constant R = R_u / M [J/(kg K)]."""
    return R_UNIVERSAL / mixture_molar_mass(X)


def mole_to_mass_fractions(X):
    """Mass fractions Y_i = X_i M_i / sum_j X_j M_j."""
    xm = jnp.asarray(X) * MOLAR_MASS
    return xm / jnp.sum(xm, axis=-1, keepdims=True)


def mass_to_mole_fractions(Y):
    """Mole fractions X_i = (Y_i / M_i) / sum_j (Y_j / M_j)."""
    ym = jnp.asarray(Y) / MOLAR_MASS
    return ym / jnp.sum(ym, axis=-1, keepdims=True)


def diesel_exhaust_mole_fractions(lam=1.0, h_to_c=DIESEL_H_TO_C):
    """Mole fractions of complete lean combustion products of CH_y fuel in dry air (order :data:`SPECIES`).

    Per mole of fuel carbon, with air excess ratio ``lam`` (lambda = 1 stoichiometric) and y = h_to_c:
    O2 demand ``o = 1 + y/4``, air moles ``n = lam * o / X_O2,air``; products
    N2 = n X_N2,air, O2 = (lam - 1) o, CO2 = 1 + n X_CO2,air, H2O = y/2, Ar = n X_Ar,air; normalised.
    (Worked at lam = 1, y = 1.8: o = 1.45, n = 1.45 / 0.209482 = 6.92183, products N2 5.40500,
    CO2 1.00217, H2O 0.9, Ar 0.06465, total 7.37183 mol -> X_N2 = 0.73320, X_CO2 = 0.13595,
    X_H2O = 0.12209, X_Ar = 0.00877; R = 286.0 J/(kg K).)

    Dissociation, CO, H2, unburned fuel and humidity are not represented. Rich mixtures (lam < 1)
    raise :class:`~jturbo.thermo.ThermoInputError` when called eagerly; under tracing lam is clipped to
    >= 1 (stoichiometric products).
    """
    require(jnp.asarray(lam) >= 1.0, f"air excess ratio lambda must be >= 1 (lean combustion), got {lam}")
    require(jnp.asarray(h_to_c) >= 0.0, f"fuel H/C ratio must be >= 0, got {h_to_c}")
    lam = jnp.maximum(jnp.asarray(lam, dtype=float), 1.0)
    y = jnp.asarray(h_to_c, dtype=float)
    o = 1.0 + y / 4.0
    n_air = lam * o / X_AIR[1]
    n = jnp.stack(
        [
            n_air * X_AIR[0],
            (lam - 1.0) * o,
            1.0 + n_air * X_AIR[2],
            jnp.broadcast_to(y / 2.0, jnp.shape(n_air)),
            n_air * X_AIR[4],
        ],
        axis=-1,
    )
    return n / jnp.sum(n, axis=-1, keepdims=True)


# --- mixture properties --------------------------------------------------------------------------


def mixture_cp(T, X):
    """Mass-specific cp of an ideal mixture [J/(kg K)]: ``sum_i X_i cp_i(T) / M``; T [K], X mole fractions."""
    X = jnp.asarray(X)
    return jnp.sum(X * species_cp_molar(T), axis=-1) / mixture_molar_mass(X)


def mixture_h(T, X, sensible: bool = False):
    """Mass-specific enthalpy [J/kg]: ``sum_i X_i h_i(T) / M``.

    ``sensible=True`` returns h(T) - h(298.15 K) (no formation enthalpy), i.e. the heat needed to
    warm the mixture from 298.15 K at constant pressure.
    """
    X = jnp.asarray(X)
    h = jnp.sum(X * species_h_molar(T), axis=-1)
    if sensible:
        h = h - jnp.sum(X * species_h_molar(298.15), axis=-1)
    return h / mixture_molar_mass(X)


def mixture_s0(T, X):
    """Mass-specific standard-state entropy [J/(kg K)] at 1 bar, without the mixing term.

    For a fixed composition the isentropic relation is ``s0(T2) - s0(T1) = R ln(p2/p1)``.
    """
    X = jnp.asarray(X)
    return jnp.sum(X * species_s0_molar(T), axis=-1) / mixture_molar_mass(X)


def mixture_k(T, X):
    """Ratio of specific heats k(T) = cp / (cp - R) [-] of the mixture."""
    cp = mixture_cp(T, X)
    return cp / (cp - mixture_R(X))


def mixture_gas(T, X) -> Gas:
    """:class:`Gas` (R, cp(T)) of the mixture at temperature T, for the constant-property formulas."""
    return Gas(R=mixture_R(X), cp=mixture_cp(T, X))


# --- air and diesel exhaust ---------------------------------------------------------------------


def cp_air(T):
    """cp of dry air [J/(kg K)] at T [K] (NASA-7 mixture, :data:`X_AIR`); 1005.8 at 300 K, 1141 at 1000 K."""
    return mixture_cp(T, X_AIR)


def h_air(T, sensible: bool = False):
    """Enthalpy of dry air [J/kg] at T [K] (see :func:`mixture_h`)."""
    return mixture_h(T, X_AIR, sensible=sensible)


def k_air(T):
    """Ratio of specific heats of dry air at T [K]; 1.400 at 300 K."""
    return mixture_k(T, X_AIR)


def air_gas(T) -> Gas:
    """:class:`Gas` of dry air at T [K] (R = 287.05 J/(kg K), cp(T))."""
    return mixture_gas(T, X_AIR)


def cp_exhaust(T, lam=1.0, h_to_c=DIESEL_H_TO_C):
    """cp of diesel exhaust [J/(kg K)] at T [K] for air excess ratio ``lam`` (default stoichiometric)."""
    return mixture_cp(T, diesel_exhaust_mole_fractions(lam, h_to_c))


def h_exhaust(T, lam=1.0, h_to_c=DIESEL_H_TO_C, sensible: bool = False):
    """Enthalpy of diesel exhaust [J/kg] at T [K] (see :func:`mixture_h`)."""
    return mixture_h(T, diesel_exhaust_mole_fractions(lam, h_to_c), sensible=sensible)


def k_exhaust(T, lam=1.0, h_to_c=DIESEL_H_TO_C):
    """Ratio of specific heats of diesel exhaust at T [K]."""
    return mixture_k(T, diesel_exhaust_mole_fractions(lam, h_to_c))


def exhaust_gas(T, lam=1.0, h_to_c=DIESEL_H_TO_C) -> Gas:
    """:class:`Gas` of diesel exhaust at T [K] (R of the products, cp(T))."""
    return mixture_gas(T, diesel_exhaust_mole_fractions(lam, h_to_c))
