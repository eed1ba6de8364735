"""MVEM components: pure JAX functions on scalars (spec 05 §5.7; Eriksson 2007 model structure).

Each function is elementwise, jit/vmap/grad safe, SI units (Pa, K, kg/s, m^2, rad/s, N m, W).
Signs: a flow is positive from its upstream to its downstream side (spec 05 §5.7: "flows may be
bidirectional: positive from upstream to downstream").

Equations (numbered M.x; the component docstrings repeat them):

- (M.1) control volume, adiabatic, ideal gas, states p and T, volume V, gas (R, cv, cp = cv + R):
  ``m = p V / (R T)``, ``dm/dt = sum_i W_i``, ``dU/dt = sum_i H_i`` with ``U = m cv T`` and H_i = W_i cp
  T_i the enthalpy flow of port i (T_i the upwind temperature), hence
  ``dp/dt = R / (cv V) sum_i H_i`` and ``dT/dt = R T / (p V cv) (sum_i H_i - cv T sum_i W_i)``.
  Isothermal option (spec 05 (4.5)): ``dT/dt = 0``, ``dp/dt = R T / V sum_i W_i``.
- (M.2) compressible restriction, spec 05 (4.3)-(4.4), bidirectional:
  ``W = CdA p_u / sqrt(R T_u) Psi_reg(p_d / p_u)`` with the project's regularised flow function
  (:func:`jturbo.thermo.flow_function_regularized`, a C1 quadratic in the band 1 - delta < Pi <= 1).
- (M.3) incompressible restriction (air filter, intercooler, exhaust system):
  ``W = sqrt(p_u dp / (H T_u))`` for ``dp = p_u - p_d >= p_lin``, linear below:
  ``W = sqrt(p_u / (H T_u)) dp / sqrt(p_lin)`` for ``|dp| < p_lin`` (odd in dp, reverse flow by symmetry).
- (M.4) throttle effective area from plate angle alpha [deg]: ``A = a0 + a1 th + a2 th^2``,
  ``th = alpha pi / 180`` [rad].
- (M.5) intercooler outlet temperature with effectiveness eps: ``T_out = T_in - eps (T_in - T_cool)``;
  VEP4 effectiveness fit ``eps = c1 + c2 (T_in + T_cool)/2 + c3 W``.
- (M.6) engine air flow ``W_ac = eta_vol V_d N p_im / (n_r R T_im)``, N = omega_e / (2 pi) [rev/s].
- (M.7) torque: ``Tq = Tq_ig - Tq_fric - Tq_pump``; ``Tq_ig = eta_ign min(1, lambda) W_f q_lhv eta_ig / omega_e``
  (gross indicated efficiency eta_ig), ``Tq_pump = V_d (p_em - p_im) / (2 pi n_r)``,
  ``Tq_fric = V_d FMEP / (2 pi n_r)``.
- (M.8) turbo shaft: ``J domega/dt = (P_t - P_c) / omega - xi omega``.
"""

from __future__ import annotations

import jax.numpy as jnp

from jturbo.thermo import flow as _flow


# ---- (M.1) control volume -------------------------------------------------------------------------
def volume_mass(p, T, V, R):
    """Gas mass in a volume ``m = p V / (R T)`` [kg] (ideal gas)."""
    return p * V / (R * T)


def volume_derivatives(p, T, V, R, cv, W_net, H_net, isothermal=False):
    """(dp/dt [Pa/s], dT/dt [K/s]) of a control volume, (M.1).

    Args:
        p, T: state [Pa, K]; V volume [m^3]; R, cv gas constants [J/(kg K)].
        W_net: net mass inflow ``sum_i W_i`` [kg/s] (inflows positive).
        H_net: net enthalpy inflow ``sum_i W_i cp_i T_i`` [W] (each port at its upwind temperature).
        isothermal: spec 05 (4.5): temperature held, ``dp/dt = R T W_net / V``.

    Adiabatic: ``dp/dt = R H_net / (cv V)``; ``dT/dt = R T (H_net - cv T W_net) / (p V cv)``. With all
    ports closed both vanish, and the internal energy ``p V cv / R`` of connected volumes is a linear
    invariant of the state (conserved exactly by any Runge-Kutta method).
    """
    if isothermal:
        return R * T * W_net / V, jnp.zeros_like(T)
    dp = R * H_net / (cv * V)
    dT = R * T * (H_net - cv * T * W_net) / (p * V * cv)
    return dp, dT


# ---- (M.2) compressible restriction -----------------------------------------------------------------
def compressible_flow(p1, T1, p2, T2, CdA, R, k, delta=_flow.DEFAULT_DELTA):
    """Signed mass flow side 1 -> side 2 [kg/s] through an orifice of effective area CdA [m^2], (M.2).

    ``W = CdA p_u / sqrt(R T_u) Psi_reg(p_d / p_u)`` with the higher-pressure side upstream (spec 05
    (4.3)-(4.4)); regularised (finite slope) in the band ``1 - delta < Pi <= 1``. For VEP4's linear
    region ``PI_lin`` use ``delta = 1 - PI_lin``. Zero at p1 = p2; negative when p2 > p1.
    """
    pu = jnp.where(p1 >= p2, p1, p2)
    pd = jnp.where(p1 >= p2, p2, p1)
    Tu = jnp.where(p1 >= p2, T1, T2)
    psi = _flow._psi_forward_regularized(pd / pu, jnp.asarray(k, float), jnp.asarray(delta, float))
    w = CdA * pu / jnp.sqrt(R * Tu) * psi
    return jnp.where(p1 >= p2, w, -w)


# ---- (M.3) incompressible restriction ----------------------------------------------------------------
def incompressible_flow(p1, T1, p2, T2, H, p_lin):
    """Signed mass flow side 1 -> side 2 [kg/s] of an incompressible restriction, (M.3).

    ``W = sqrt(p_u / (H T_u)) sqrt(dp)`` for ``|dp| >= p_lin`` and ``sqrt(p_u / (H T_u)) dp / sqrt(p_lin)``
    below (the linear region of Eriksson's model, which keeps dW/d(dp) finite at dp = 0); dp = p_u - p_d,
    H [Pa^2 s^2 / (K kg^2)] the identified constant of ``dp = H T_u W^2 / p_u``; p_lin [Pa].
    Continuous at |dp| = p_lin; odd in dp (reverse flow uses side 2 as upstream).
    """
    fwd = p1 >= p2
    pu = jnp.where(fwd, p1, p2)
    Tu = jnp.where(fwd, T1, T2)
    dp = jnp.abs(p1 - p2)
    g = jnp.sqrt(pu / (H * Tu))
    big = dp >= p_lin
    w = jnp.where(big, g * jnp.sqrt(jnp.where(big, dp, 1.0)), g * dp / jnp.sqrt(p_lin))
    return jnp.where(fwd, w, -w)


# ---- (M.4) throttle ---------------------------------------------------------------------------------
def throttle_area(alpha_deg, a0, a1, a2):
    """Throttle effective area [m^2], (M.4): ``A = a0 + a1 th + a2 th^2``, th = plate angle [rad].

    ``alpha_deg`` is the plate angle in degrees (VEP4: 4 deg ~ closed ... 90 deg wide open; the
    published model computes it from the pedal/throttle position alpha_pct as ``4 + 0.86 alpha_pct``).
    """
    th = alpha_deg * jnp.pi / 180.0
    return a0 + th * (a1 + th * a2)


# ---- (M.5) intercooler ------------------------------------------------------------------------------
def intercooler_outlet_temperature(T_in, T_cool, eps):
    """Intercooler outlet temperature [K], (M.5): ``T_out = T_in - eps (T_in - T_cool)``."""
    return T_in - eps * (T_in - T_cool)


def vep4_intercooler_effectiveness(T_in, T_cool, W, c1, c2, c3):
    """VEP4 effectiveness fit ``eps = c1 + c2 (T_in + T_cool)/2 + c3 W`` [-] (W [kg/s], T [K]).

    The published model uses ``T_out = max(T_cool, T_in - max(0, (T_in - T_cool) eps))``, i.e. eps
    clipped to [0, 1] where T_in > T_cool; :func:`bounded_effectiveness` does that clip smoothly enough.
    """
    return c1 + c2 * 0.5 * (T_in + T_cool) + c3 * W


def bounded_effectiveness(eps):
    """eps clipped to [0, 1] (the published max/min guards)."""
    return jnp.clip(eps, 0.0, 1.0)


# ---- (M.6)-(M.7) engine ---------------------------------------------------------------------------------
def engine_air_flow(eta_vol, V_d, omega_e, p_im, T_im, R, n_r=2.0):
    """Air mass flow into the cylinders [kg/s], (M.6): ``eta_vol V_d omega_e/(2 pi) p_im / (n_r R T_im)``."""
    return eta_vol * V_d * omega_e / (2.0 * jnp.pi) * p_im / (n_r * R * T_im)


def residual_gas_factor(p_em, p_im, r_c, k):
    """Eriksson's volumetric-efficiency pressure factor ``(r_c - (p_em/p_im)^(1/k)) / (r_c - 1)`` [-]."""
    return (r_c - (p_em / p_im) ** (1.0 / k)) / (r_c - 1.0)


def polynomial(coeffs, x):
    """``c0 x^(n-1) + ... + c_{n-1}`` (descending powers, numpy.polyval order)."""
    out = jnp.zeros_like(x)
    for c in coeffs:
        out = out * x + c
    return out


def ignition_efficiency(dtheta_deg, c2, c3):
    """``eta_ign = 1 - c2 (dth/100)^2 - c3 (dth/100)^3`` [-], dth ignition offset from optimum [deg]."""
    x = dtheta_deg / 100.0
    return 1.0 - c2 * x**2 - c3 * x**3


def indicated_torque(W_f, W_air, AFs, q_lhv, eta_ig, eta_ign, omega_e):
    """Gross indicated torque [N m], (M.7): ``eta_ign min(1, lambda) W_f q_lhv eta_ig / omega_e``.

    lambda = W_air / (AFs W_f); rich mixtures burn only the fuel the air can oxidise.
    """
    lam_factor = jnp.minimum(W_air / (AFs * W_f), 1.0)
    return eta_ign * lam_factor * W_f * q_lhv * eta_ig / omega_e


def pumping_torque(p_em, p_im, V_d, n_r=2.0):
    """Pumping torque [N m], (M.7): ``V_d (p_em - p_im) / (2 pi n_r)``."""
    return V_d * (p_em - p_im) / (2.0 * jnp.pi * n_r)


def mean_piston_speed(omega_e, stroke):
    """Mean piston speed ``S_p = 2 s N = s omega_e / pi`` [m/s]."""
    return stroke * omega_e / jnp.pi


def fmep(S_p, bmep, bore, pi_bl, xi_aux):
    """Friction mean effective pressure [Pa] (Heywood/Eriksson 2007):
    ``xi_aux ((0.464 + 0.0072 S_p^1.8) Pi_bl 1e5 + 0.0215 BMEP) sqrt(0.075 / B)`` (S_p [m/s], B [m])."""
    return xi_aux * ((0.464 + 0.0072 * S_p**1.8) * pi_bl * 1e5 + 0.0215 * bmep) * jnp.sqrt(0.075 / bore)


def friction_torque(fmep_pa, V_d, n_r=2.0):
    """Friction torque [N m]: ``V_d FMEP / (2 pi n_r)``."""
    return V_d * fmep_pa / (2.0 * jnp.pi * n_r)


def engine_out_temperature(W_e, T0, K_t):
    """VEP4 engine-out temperature ``T_e = T0 + K_t W_e`` [K] (W_e exhaust flow [kg/s])."""
    return T0 + K_t * W_e


def exhaust_pipe_cooling(T_e, T_amb, W_e, h, A, cp, n_pipes=4.0):
    """Temperature after the exhaust runners [K]: ``T_amb + (T_e - T_amb) exp(-h A / (W_e/n cp))``."""
    return T_amb + (T_e - T_amb) * jnp.exp(-h * A / (W_e / n_pipes * cp))


# ---- (M.8) shaft ------------------------------------------------------------------------------------
OMEGA_FLOOR = 100.0  # rad/s: power/omega is evaluated at max(omega, OMEGA_FLOOR)


def shaft_acceleration(omega, P_t, P_c, J, xi):
    """Turbo shaft ``domega/dt = ((P_t - P_c) / max(omega, 100 rad/s) - xi omega) / J`` [rad/s^2], (M.8)."""
    return ((P_t - P_c) / jnp.maximum(omega, OMEGA_FLOOR) - xi * omega) / J


def first_order_lag(x, u, tau):
    """``dx/dt = (u - x) / tau`` (actuator lag, e.g. VEP4's wastegate position, tau [s])."""
    return (u - x) / tau
