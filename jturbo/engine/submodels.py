"""Sub-models of the multi-zone diesel cycle (spec 06 §6.3, thesis §2.3), pure scalar JAX functions, SI units.

Each function states its equation; where the seed's equation is illegible the published form is used and
cited. Angles in degrees, times in s, pressures in Pa, temperatures in K, masses in kg.
"""

from __future__ import annotations

import jax.numpy as jnp

SIGMA_SB = 5.670374419e-8
R_U = 8.314462618
ATM = 101325.0
CAL = 4.184

# n-dodecane liquid / vapour properties (Yaws, Chemical Properties Handbook, 1999)
FUEL_T_BOIL = 489.5  # K, normal boiling point
FUEL_H_FG = 2.56e5  # J/kg at the boiling point
FUEL_M = 0.17034  # kg/mol
FUEL_SURFACE_TENSION = 0.026  # N/m (diesel, ~350 K)
FUEL_VISCOSITY = 2.5e-3  # Pa s (diesel, ~320 K)
FUEL_DIFFUSION_VOLUME = 12 * 15.9 + 26 * 2.31  # Fuller atomic diffusion volumes
AIR_DIFFUSION_VOLUME = 19.7


# --- injection (2.3)-(2.4) -----------------------------------------------------------------------

def start_of_injection_deg(soi_command_deg, speed_rpm, C1):
    """(2.3) actual start of injection = command + hydraulic delay: ``theta_SOI = theta_cmd + 6 n C1``,
    C1 the injection start delay [s] (ISD; the seed's f(V) dependence is illegible: constant delay)."""
    return soi_command_deg + 6.0 * speed_rpm * C1


def injection_velocity(p_rail, p_cyl, rho_f, C_d):
    """Bernoulli nozzle-exit velocity ``U_0 = C_d sqrt(2 (p_f - p_a) / rho_f)`` [m/s]."""
    return C_d * jnp.sqrt(2.0 * jnp.maximum(p_rail - p_cyl, 1.0) / rho_f)


def injection_duration_s(volume_m3, n_holes, d_hole, C_d, p_rail, p_cyl, rho_f, C2):
    """(2.4) effective injection duration ``Delta_t = C2 V_inj / (n_h (pi d_0^2/4) C_d sqrt(2 dp / rho_f))``
    [s]: the injected volume through the holes at the Bernoulli rate, C2 the calibration factor (published
    form of the seed's partly illegible ``C2 V_f,inj ET`` relation; Heywood §10.2)."""
    area = n_holes * jnp.pi * d_hole**2 / 4.0
    return C2 * volume_m3 / (area * injection_velocity(p_rail, p_cyl, rho_f, C_d))


# --- spray: break-up, penetration, entrainment (2.5)-(2.9) ---------------------------------------

def breakup_time(rho_f, d0, C_d, rho_a, dp):
    """(2.9) ``t_b = 4.351 rho_f d_0 / (C_d^2 sqrt(rho_a dp))`` [s] (Hiroyasu & Arai 1990, in the form of
    Jung & Assanis, SAE 2001-01-1246)."""
    return 4.351 * rho_f * d0 / (C_d**2 * jnp.sqrt(rho_a * dp))


def tip_penetration(t, rho_f, d0, rho_a, dp):
    """Hiroyasu-Arai spray tip penetration [m] (SAE 900475): ``S = 0.39 sqrt(2 dp/rho_f) t`` before the
    break-up time ``t_b = 28.65 rho_f d_0 / sqrt(rho_a dp)``, ``S = 2.95 (dp/rho_a)^0.25 sqrt(d_0 t)`` after."""
    t_b = 28.65 * rho_f * d0 / jnp.sqrt(rho_a * dp)
    s1 = 0.39 * jnp.sqrt(2.0 * dp / rho_f) * t
    s2 = 2.95 * (dp / rho_a) ** 0.25 * jnp.sqrt(d0 * jnp.maximum(t, 0.0))
    return jnp.where(t < t_b, s1, s2)


def _smooth_max(a, b, width):
    return 0.5 * (a + b + jnp.sqrt((a - b) ** 2 + width**2))


def spray_velocity(t, rho_f, d0, rho_a, dp):
    """Spray (tip) velocity U(t) = dS/dt of :func:`tip_penetration` [m/s]: constant ``0.39 sqrt(2 dp/rho_f)``
    before break-up, ``1.475 (dp/rho_a)^0.25 sqrt(d_0/t)`` after; joined smoothly (smooth max of 1/U, width
    1 % of the liquid-core 1/U) so that entrainment has a derivative in SOI."""
    u1 = 0.39 * jnp.sqrt(2.0 * dp / rho_f)
    tpos = jnp.maximum(t, 1e-12)
    inv_u2 = jnp.sqrt(tpos) / (1.475 * (dp / rho_a) ** 0.25 * jnp.sqrt(d0))
    return 1.0 / _smooth_max(1.0 / u1, inv_u2, 0.01 / u1)


def entrained_mass(m_fuel, u0, u, C_a):
    """(2.5)-(2.8) air entrained by a spray parcel of fuel mass m_f [kg]: the ideal conical jet conserves
    momentum section by section, ``m_f U_0 = (m_f + m_a) U`` (fuel and air at the same speed, rho_f >> rho_a),
    so ``m_a = C_a m_f (U_0/U - 1)``; C_a the entrainment factor for wall and piston collisions."""
    return C_a * m_fuel * jnp.maximum(u0 / u - 1.0, 0.0)


def radial_velocity_factor(i_radial, n_radial):
    """U(r)/U_axis of radial parcel i of n: Gaussian self-similar round-jet profile
    ``exp(-ln 2 (r/r_half)^2)`` at the parcel centre ``r = (i + 1/2)/n`` of the spray radius, r_half = 1/2
    (Schlichting, Boundary-Layer Theory, round jet). Assumption: the seed does not give the profile."""
    r = (i_radial + 0.5) / n_radial
    return jnp.exp(-jnp.log(2.0) * (r / 0.5) ** 2)


def sauter_mean_diameter(u0, d0, rho_f, rho_a, mu_a):
    """Sauter mean diameter after break-up [m] (Hiroyasu, Arai & Tabata, SAE 890464, complete-spray branch):
    ``d32/d0 = 0.38 Re^0.25 We^-0.32 (mu_f/mu_a)^0.37 (rho_f/rho_a)^-0.47``, Re = U0 d0 rho_f/mu_f,
    We = U0^2 d0 rho_f/sigma."""
    re = u0 * d0 * rho_f / FUEL_VISCOSITY
    we = u0**2 * d0 * rho_f / FUEL_SURFACE_TENSION
    return d0 * 0.38 * re**0.25 * we**-0.32 * (FUEL_VISCOSITY / mu_a) ** 0.37 * (rho_f / rho_a) ** -0.47


# --- evaporation (2.10) --------------------------------------------------------------------------

def air_viscosity(T):
    """Sutherland's law for air [Pa s]: ``1.716e-5 (T/273.15)^1.5 (273.15 + 110.4)/(T + 110.4)``."""
    return 1.716e-5 * (T / 273.15) ** 1.5 * (273.15 + 110.4) / (T + 110.4)


def fuel_vapour_diffusivity(T, p):
    """Binary diffusion coefficient of dodecane vapour in air [m^2/s], Fuller, Schettler & Giddings (1966):
    ``D = 1e-7 T^1.75 sqrt(1/M_a + 1/M_f) / (p/atm (v_a^(1/3) + v_f^(1/3))^2)`` (M in g/mol)."""
    m = jnp.sqrt(1.0 / 28.97 + 1.0 / (FUEL_M * 1e3))
    return 1e-7 * T**1.75 * m / ((p / ATM) * (AIR_DIFFUSION_VOLUME ** (1 / 3) + FUEL_DIFFUSION_VOLUME ** (1 / 3)) ** 2)


def fuel_vapour_pressure(T_drop):
    """Saturation pressure of n-dodecane [Pa], Clausius-Clapeyron from the normal boiling point:
    ``p_vs = atm exp(h_fg M/R_u (1/T_b - 1/T))``."""
    return ATM * jnp.exp(FUEL_H_FG * FUEL_M / R_U * (1.0 / FUEL_T_BOIL - 1.0 / T_drop))


def evaporation_rate(d, n_drops, p, T_gas, T_drop, u_rel, rho_a):
    """(2.10) ``dm_v/dt = pi d N_d D_v Sh (p/(R_v T_film)) ln(p/(p - p_vs))`` [kg/s] for N_d drops of diameter
    d [m] at uniform temperature T_drop; T_film = (T_gas + T_drop)/2 (1/2 rule), R_v = R_u/M_f;
    Sh = 2 + 0.6 Re^(1/2) Sc^(1/3) (Ranz-Marshall) with the relative velocity u_rel; p_vs capped at 0.9 p."""
    T_film = 0.5 * (T_gas + T_drop)
    D = fuel_vapour_diffusivity(T_film, p)
    mu = air_viscosity(T_film)
    sh = 2.0 + 0.6 * jnp.sqrt(rho_a * u_rel * d / mu + 1e-12) * (mu / (rho_a * D)) ** (1.0 / 3.0)
    pvs = jnp.minimum(fuel_vapour_pressure(T_drop), 0.9 * p)
    return jnp.pi * d * n_drops * D * sh * p / (R_U / FUEL_M * T_film) * jnp.log(p / (p - pvs))


# --- turbulence (2.11)-(2.14) --------------------------------------------------------------------

C_EPS2 = 1.92


def k_epsilon_rhs(k, eps, rho, drho_dt):
    """(2.11)-(2.12) 0-D k-epsilon with compression production:
    ``dk/dt = (2/3) k/rho drho/dt - eps``, ``deps/dt = (4/3) eps/rho drho/dt - C_eps2 eps^2/k`` (C_eps2 = 1.92)."""
    return (2.0 / 3.0) * k / rho * drho_dt - eps, (4.0 / 3.0) * eps / rho * drho_dt - C_EPS2 * eps**2 / k


def k_epsilon_ivc(mean_piston_speed, beta_k, l_I):
    """(2.13)-(2.14) ``k_IVC = (3/2) (beta_k v_mp)^2`` [m^2/s^2], ``eps_IVC = k_IVC^1.5 / l_I`` [m^2/s^3]."""
    k = 1.5 * (beta_k * mean_piston_speed) ** 2
    return k, k**1.5 / l_I


# --- ignition (2.15)-(2.16) ----------------------------------------------------------------------

def ignition_delay_s(p, T, A_id=3.45):
    """(2.15) ``tau_id = A_id (p/atm)^-1.02 exp(2100/T)`` [ms] (Watson, Pilley & Marzouk, SAE 800036), returned
    in s. (2.16): ignition where ``integral_SOI^SOC dt / tau_id = 1``."""
    return 1e-3 * A_id * (p / ATM) ** -1.02 * jnp.exp(2100.0 / T)


# --- combustion (2.17)-(2.22) --------------------------------------------------------------------

KR_A = 7.68e8
KR_E = 77.3e3


def laminar_time(c_fuel, c_o2, T):
    """(2.19) Kong-Reitz laminar time [s] (Kong, Han & Reitz, SAE 950278):
    ``tau_lam = A^-1 [fuel]^0.75 [O2]^-1.5 exp(E/(R_u T))``, A = 7.68e8, E = 77.3 kJ/mol, concentrations in
    mol/cm^3 (given here in mol/m^3)."""
    cf = jnp.maximum(c_fuel, 0.0) * 1e-6 + 1e-30
    co = jnp.maximum(c_o2, 0.0) * 1e-6 + 1e-30
    return cf**0.75 * co**-1.5 * jnp.exp(KR_E / (R_U * T)) / KR_A


def turbulent_time(k, eps, C4=0.142):
    """(2.20) ``tau_turb = C4 k / eps`` [s]."""
    return C4 * k / eps


def delay_coefficient(x_burned):
    """(2.21) ``f = (1 - exp(-x)) / 0.632``, x the burned fraction of the zone (thesis Figure 2.9)."""
    return (1.0 - jnp.exp(-x_burned)) / 0.632


def characteristic_time(tau_lam, tau_turb, x_burned):
    """(2.18) ``tau_b = tau_lam + f tau_turb``."""
    return tau_lam + delay_coefficient(x_burned) * tau_turb


def burn_rate(m_available, m_equilibrium, tau_b):
    """(2.17) ``dm_b/dt = (m - m*) / tau_b`` [kg/s] (m* the equilibrium amount; 0 for fuel in lean gas)."""
    return (m_available - m_equilibrium) / tau_b


# --- wall heat (2.23) ----------------------------------------------------------------------------

def woschni_coefficient(bore, p, T, w):
    """Woschni (SAE 670931) ``h = 3.26 B^-0.2 (p/kPa)^0.8 T^-0.55 w^0.8`` [W/(m^2 K)], w [m/s] the gas velocity."""
    return 3.26 * bore**-0.2 * (p / 1e3) ** 0.8 * T**-0.55 * w**0.8


def woschni_velocity(mean_piston_speed, V_d, T_r, p_r, V_r, p, p_motored, combustion: float = 1.0):
    """Woschni gas velocity ``w = 2.28 v_mp + 3.24e-3 (V_d T_r / (p_r V_r)) (p - p_mot)`` [m/s]
    (compression/expansion constants), reference state at IVC, p_mot the motored (polytropic) pressure."""
    return 2.28 * mean_piston_speed + combustion * 3.24e-3 * V_d * T_r / (p_r * V_r) * jnp.maximum(p - p_motored, 0.0)


def wall_heat_flux(h, T, T_wall, C_r):
    """(2.23) ``q = h (T - T_w) + C_r sigma_SB (T^4 - T_w^4)`` [W/m^2] (convection + radiation)."""
    return h * (T - T_wall) + C_r * SIGMA_SB * (T**4 - T_wall**4)


# --- soot (2.28)-(2.29) --------------------------------------------------------------------------

E_SOOT_FORM = 12500.0 * CAL
E_SOOT_OX = 14000.0 * CAL


def soot_rates(m_fuel_vapour, m_soot, x_o2, p, T, A_f, A_o):
    """(2.28)-(2.29) Hiroyasu soot [kg/s]: ``dm_sf/dt = A_f m_fv (p/bar)^0.5 exp(-E_f/(R T))``,
    ``dm_so/dt = A_o m_s X_O2 (p/bar)^1.8 exp(-E_o/(R T))``, E_f = 12.5 kcal/mol, E_o = 14 kcal/mol.
    Returns (formation, oxidation). Pressure in bar (Hiroyasu & Kadota, SAE 760129)."""
    pb = p / 1e5
    form = A_f * m_fuel_vapour * pb**0.5 * jnp.exp(-E_SOOT_FORM / (R_U * T))
    ox = A_o * m_soot * x_o2 * pb**1.8 * jnp.exp(-E_SOOT_OX / (R_U * T))
    return form, ox
