"""Species set and NASA-7 ideal-gas properties of the engine-cycle zones (spec 06 §6.2), pure JAX.

Species (order :data:`SPECIES`, index constants ``I_*``): N2, O2, CO2, H2O, CO, H2, OH, H, O, NO, N, Ar and the
fuel vapour n-dodecane C12H26 (the thesis uses tridecane C13H28; n-dodecane is the usual diesel surrogate
with published, validated thermochemistry). Per species and temperature range (T in K, R_u universal gas
constant), as in :mod:`jturbo.thermo.nasa` (whose polynomial kernels are reused)::

    cp/R_u    = a1 + a2 T + a3 T^2 + a4 T^3 + a5 T^4
    h/(R_u T) = a1 + a2 T/2 + a3 T^2/3 + a4 T^3/4 + a5 T^4/5 + a6/T       (absolute: includes h_f)
    s0/R_u    = a1 ln T + a2 T + a3 T^2/2 + a4 T^3/3 + a5 T^4/4 + a7      (p0 = 1 bar)

Each species has its own switch temperature ``T_SWITCH`` (1000 K; 1391 K for C12H26).
Coefficient sources (copied as numbers, no code):
    * N2 ... Ar: GRI-Mech 3.0 thermodynamic data (Smith et al., 1999), identical to the set Cantera ships
      as ``gri30.yaml`` -- so the equilibrium tests against Cantera compare the solver, not the data.
    * C12H26: Wang, Ra, Jia & Reitz, Fuel 136 (2014) 25-36 (n-dodecane-PAH mechanism, as distributed with
      Cantera as ``nDodecane_Reitz.yaml``), range 300-1391-5000 K.
Outside 200-3500 K the polynomials are not evaluated: cp is held at the bound and h, s0 continued
consistently (h linearly, s0 logarithmically), as in :mod:`jturbo.thermo.nasa`.

``frozen_T`` (optional, all property functions): evaluate cp at that fixed temperature for every T
(calorically perfect gas, h linear in T). Used to compare the cycle with constant-gamma models; default
None = temperature-dependent NASA properties.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jturbo.thermo.gas import R_UNIVERSAL
from jturbo.thermo.nasa import _cp_R_poly, _h_RT_poly, _s_R_poly

SPECIES = ("N2", "O2", "CO2", "H2O", "CO", "H2", "OH", "H", "O", "NO", "N", "Ar", "C12H26")
(I_N2, I_O2, I_CO2, I_H2O, I_CO, I_H2, I_OH, I_H, I_O, I_NO, I_N, I_AR, I_FUEL) = range(13)
N_SPECIES = len(SPECIES)

#: element order of :data:`ELEMENTS_MATRIX`
ELEMENTS = ("C", "H", "O", "N", "Ar")
#: atoms of each element (columns C, H, O, N, Ar) per molecule (rows in SPECIES order)
ELEMENTS_MATRIX = np.array(
    [
        [0, 0, 0, 2, 0], [0, 0, 2, 0, 0], [1, 0, 2, 0, 0], [0, 2, 1, 0, 0], [1, 0, 1, 0, 0], [0, 2, 0, 0, 0],
        [0, 1, 1, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 1, 1, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1],
        [12, 26, 0, 0, 0],
    ],
    dtype=float,
)
_ATOMIC_MASS = np.array([12.011e-3, 1.008e-3, 15.999e-3, 14.007e-3, 39.948e-3])
#: molar masses [kg/mol] from the element composition (IUPAC standard atomic weights)
MOLAR_MASS = ELEMENTS_MATRIX @ _ATOMIC_MASS

T_MIN = 200.0
T_MAX = 3500.0
T_SWITCH = np.array([1000.0] * 12 + [1391.0])

# fmt: off
NASA7_HIGH = np.array([
    [2.92664, 0.0014879768, -5.68476e-07, 1.0097038e-10, -6.753351e-15, -922.7977, 5.980528],
    [3.28253784, 0.00148308754, -7.57966669e-07, 2.09470555e-10, -2.16717794e-14, -1088.45772, 5.45323129],
    [3.85746029, 0.00441437026, -2.21481404e-06, 5.23490188e-10, -4.72084164e-14, -48759.166, 2.27163806],
    [3.03399249, 0.00217691804, -1.64072518e-07, -9.7041987e-11, 1.68200992e-14, -30004.2971, 4.9667701],
    [2.71518561, 0.00206252743, -9.98825771e-07, 2.30053008e-10, -2.03647716e-14, -14151.8724, 7.81868772],
    [3.3372792, -4.94024731e-05, 4.99456778e-07, -1.79566394e-10, 2.00255376e-14, -950.158922, -3.20502331],
    [3.09288767, 0.000548429716, 1.26505228e-07, -8.79461556e-11, 1.17412376e-14, 3858.657, 4.4766961],
    [2.50000001, -2.30842973e-11, 1.61561948e-14, -4.73515235e-18, 4.98197357e-22, 25473.6599, -0.446682914],
    [2.56942078, -8.59741137e-05, 4.19484589e-08, -1.00177799e-11, 1.22833691e-15, 29217.5791, 4.78433864],
    [3.2606056, 0.0011911043, -4.2917048e-07, 6.9457669e-11, -4.0336099e-15, 9920.9746, 6.3693027],
    [2.4159429, 0.00017489065, -1.1902369e-07, 3.0226245e-11, -2.0360982e-15, 56133.773, 4.6496096],
    [2.5, 0.0, 0.0, 0.0, 0.0, -745.375, 4.366],
    [38.5095037, 0.0563550048, -1.914932e-05, 2.96024862e-09, -1.7124415e-13, -54884.3465, -172.670922],
])
NASA7_LOW = np.array([
    [3.298677, 0.0014082404, -3.963222e-06, 5.641515e-09, -2.444854e-12, -1020.8999, 3.950372],
    [3.78245636, -0.00299673416, 9.84730201e-06, -9.68129509e-09, 3.24372837e-12, -1063.94356, 3.65767573],
    [2.35677352, 0.00898459677, -7.12356269e-06, 2.45919022e-09, -1.43699548e-13, -48371.9697, 9.90105222],
    [4.19864056, -0.0020364341, 6.52040211e-06, -5.48797062e-09, 1.77197817e-12, -30293.7267, -0.849032208],
    [3.57953347, -0.00061035368, 1.01681433e-06, 9.07005884e-10, -9.04424499e-13, -14344.086, 3.50840928],
    [2.34433112, 0.00798052075, -1.9478151e-05, 2.01572094e-08, -7.37611761e-12, -917.935173, 0.683010238],
    [3.99201543, -0.00240131752, 4.61793841e-06, -3.88113333e-09, 1.3641147e-12, 3615.08056, -0.103925458],
    [2.5, 7.05332819e-13, -1.99591964e-15, 2.30081632e-18, -9.27732332e-22, 25473.6599, -0.446682853],
    [3.1682671, -0.00327931884, 6.64306396e-06, -6.12806624e-09, 2.11265971e-12, 29122.2592, 2.05193346],
    [4.2184763, -0.004638976, 1.1041022e-05, -9.3361354e-09, 2.803577e-12, 9844.623, 2.2808464],
    [2.5, 0.0, 0.0, 0.0, 0.0, 56104.637, 4.1939087],
    [2.5, 0.0, 0.0, 0.0, 0.0, -745.375, 4.366],
    [-2.62181594, 0.147237711, -9.43970271e-05, 3.07441268e-08, -4.0360223e-12, -40065.4253, 50.0994626],
])
# fmt: on

#: dry air mole fractions in SPECIES order (N2 0.78084, O2 0.209476, Ar 0.00934, CO2 0.000314; normalised)
X_AIR = np.zeros(N_SPECIES)
X_AIR[[I_N2, I_O2, I_AR, I_CO2]] = [0.78084, 0.209476, 0.00934, 0.000314]
X_AIR = X_AIR / X_AIR.sum()

#: mol O2 per mol C12H26 for complete combustion: C12H26 + 18.5 O2 -> 12 CO2 + 13 H2O
FUEL_O2_STOICH = 18.5
#: products per mol of fuel burned completely (species rates), including the O2 consumed
FUEL_COMBUSTION_STOICH = np.zeros(N_SPECIES)
FUEL_COMBUSTION_STOICH[[I_FUEL, I_O2, I_CO2, I_H2O]] = [-1.0, -FUEL_O2_STOICH, 12.0, 13.0]


def _coeffs(T):
    lo, hi = jnp.asarray(NASA7_LOW), jnp.asarray(NASA7_HIGH)
    return jnp.where((T[..., None] < T_SWITCH)[..., None], lo, hi)


def _eval_T(T, frozen_T):
    T = jnp.asarray(T, dtype=float)
    Tc = jnp.clip(T, T_MIN, T_MAX) if frozen_T is None else jnp.full_like(T, frozen_T)
    return T, Tc


def species_cp(T, frozen_T=None):
    """Molar cp of every species [J/(mol K)], shape ``T.shape + (13,)``."""
    _, Tc = _eval_T(T, frozen_T)
    return R_UNIVERSAL * _cp_R_poly(Tc, _coeffs(Tc))


def species_h(T, frozen_T=None):
    """Molar absolute enthalpy of every species [J/mol] (with formation enthalpy); dh/dT = cp everywhere."""
    T, Tc = _eval_T(T, frozen_T)
    a = _coeffs(Tc)
    return R_UNIVERSAL * (Tc[..., None] * _h_RT_poly(Tc, a) + _cp_R_poly(Tc, a) * (T - Tc)[..., None])


def species_s0(T, frozen_T=None):
    """Molar standard entropy at 1 bar of every species [J/(mol K)]."""
    T, Tc = _eval_T(T, frozen_T)
    a = _coeffs(Tc)
    Tpos = jnp.where(T > 0, T, Tc)
    return R_UNIVERSAL * (_s_R_poly(Tc, a) + _cp_R_poly(Tc, a) * jnp.log(Tpos / Tc)[..., None])


def species_g0_RT(T):
    """Standard Gibbs energy g0/(R_u T) = h/(R_u T) - s0/R_u of every species [-] (equilibrium)."""
    T = jnp.asarray(T, dtype=float)
    return species_h(T) / (R_UNIVERSAL * T[..., None]) - species_s0(T) / R_UNIVERSAL


def temperature_from_enthalpy(H, n, T_guess=1200.0, iterations: int = 8, frozen_T=None):
    """T [K] with ``sum_k n_k h_k(T) = H`` (H [J], n moles on the last axis) by Newton's method.

    h is strictly increasing (cp > 0), so Newton from ``T_guess`` converges; 8 steps reach 1e-10 K from
    1200 K for 250-3500 K. Differentiated through the converged iterations.
    """
    n = jnp.asarray(n)
    T = jnp.broadcast_to(jnp.asarray(T_guess, dtype=float), jnp.shape(H))

    def step(_, T):
        f = jnp.sum(n * species_h(T, frozen_T), axis=-1) - H
        cp = jnp.sum(n * species_cp(T, frozen_T), axis=-1)
        return jnp.clip(T - f / cp, 150.0, 6000.0)

    import jax

    return jax.lax.fori_loop(0, iterations, step, T)
