"""Multi-zone diesel closed cycle IVC -> EVO as one jit-compiled pure function (spec 06 §6.2-6.3).

Zones (spec (2.1)-(2.2)): zone 0 is the bulk charge (air + EGR + residual); each of the P = n_pulses x
n_axial x n_radial spray parcels has an unburned sub-zone (entrained bulk gas + fuel vapour, zones 1..P)
and a burned sub-zone (products, zones P+1..2P). All zones share the pressure p. State per zone: species
moles n_i (13 species, :mod:`jturbo.engine.species`) and absolute enthalpy H_i; T_i solves
``sum_k n_ik h_k(T_i) = H_i`` (Newton). Every parcel zone starts with a seed of 1e-9 of the charge (bulk
gas), so all zones always exist and masks only scale flows: one compiled program serves every pattern.

Energy and volume (open systems at common p):
    dH_i/dt = E_i - Q_i + V_i dp/dt                   (2.1) in enthalpy form; E_i enthalpy in-/outflow
    cp_i dT_i/dt = E_i - Q_i + V_i dp/dt - sum_k h_k(T_i) dn_ik/dt
    p V = R_u sum_i N_i T_i                            (2.2), differentiated:
    dp/dt (V - R_u sum_i N_i V_i / Cp_i) = R_u sum_i (dN_i/dt T_i + N_i (E_i - Q_i - sum_k h_k dn_ik/dt)/Cp_i) - p dV/dt
Flows per parcel: injection (smooth ramp between start and end, (2.3)-(2.4)); entrainment of bulk gas from
momentum conservation (2.5)-(2.8) with the Hiroyasu-Arai velocity (the total softly capped at the bulk mass per
1.5 deg, ``rate (1 + (a/b)^4)^(-1/4)``, so that the bulk zone decays but never empties); evaporation after break-up (2.9)-(2.10)
(film temperature from the mean gas temperature), the vapour entering the unburned sub-zone with the liquid's enthalpy (h_vap(T_fuel) - h_fg); combustion after
ignition ((2.15)-(2.16), integral per pulse on the bulk state) at the characteristic-time rate (2.17)-(2.22):
fuel burns stoichiometrically with the unburned sub-zone's gas (C12H26 + 18.5 O2 -> 12 CO2 + 13 H2O, the
carrier gas moving with its O2), products into the burned sub-zone. The laminar time (2.19) is evaluated at
the flame temperature estimate ``T_u + LHV / ((1 + s/Y_O2) cp_b)`` (stoichiometric mixture of the unburned
gas, cp_b = 1400 J/(kg K)). Wall heat (2.23): Woschni (default) or Hohenberg convection with the mean gas
temperature, shared by zone volume, each zone at its own T; radiation C_r sigma (T^4 - T_w^4) from burned
zones. Turbulence: 0-D k-epsilon (2.11)-(2.14) on the mean density.
NO (2.24)-(2.27) and soot (2.28)-(2.29) are passive tracers per parcel (their mass does not feed back on the
thermodynamics, a few hundred ppm): NO from the equilibrium O, H, N2, NO of each burned sub-zone
(:mod:`jturbo.engine.equilibrium`, warm started from the previous step), updated after each step.
Assumptions (not in the seed, documented): burned sub-zones hold complete-combustion products (dissociation
enters only the NO rate); no mixing between burned sub-zones and the bulk; droplets at T_drop.
Optional mixing of the unburned sub-zones (``CalibrationConstants.C_mix``, default 0 = off): without it a
parcel that entrained too little air keeps its fuel vapour unburned to EVO while lean parcels keep their O2
(measured: ~20 % of the fuel at lambda 1.45, docs/notes/engine_cycle.md); with it each unburned sub-zone
exchanges its content with the mass-weighted mean of all unburned sub-zones at the turbulent rate
``r_mix = C_mix eps/k`` (harmonically capped at one exchange per 1.5 deg like the other fast rates):
``dn_i/dt = r_mix (w_i sum_j n_j - n_i)``, ``E_i = r_mix (w_i sum_j H_j - H_i)``, w_i = m_i / sum_j m_j
(species, mass and enthalpy conserved; the zone masses unchanged).

Integration: classical RK4 at a fixed crank-angle step (``CycleConfig.step_deg``, 0.5 deg), ``lax.scan``; every
event (injection ramp, break-up, ignition) is a smooth function of the angle so gradients exist for every
control. Chosen over diffrax after measuring both on the reference case (``benchmarks/cycle.py --integrators``,
docs/notes/2026-12-22-cycle-integrator.md): against a 0.05 deg RK4 reference, 0.5 deg RK4 is within 2e-4 in
IMEP, NO, soot, T_EVO and p_max, as accurate as diffrax Tsit5 (fixed 0.5 deg or PID-adaptive at rtol 1e-6); an
adaptive solver's accept/reject decisions make the outputs only piecewise smooth in the controls (at rtol
1e-6 its central differences differ from its jacfwd by up to 43 %, against acceptance 4's 1e-3), the step count varies across a vmapped batch (every member pays for the slowest), and the fixed
grid is what the CA10/50/90 crossings, the NO tracer update and the comparison with measured traces use.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.combustion import geometry as geo
from jturbo.combustion.single_zone import hohenberg_coefficient
from jturbo.engine import equilibrium as eqm
from jturbo.engine import nox
from jturbo.engine import species as sp
from jturbo.engine import submodels as sm
from jturbo.engine.inputs import CalibrationConstants, CycleConfig, EngineSpec, InjectionPattern, OperatingPoint

R_U = sp.R_UNIVERSAL
FUEL_LHV = 44.1e6  # J/kg, n-dodecane lower heating value (from the NASA-7 formation enthalpies, 298 K)
CP_BURNED = 1400.0
SEED = 1e-9
RAMP_SHARPNESS = 2.0  # 1/deg, injection ramp edges
IGNITION_WIDTH = 0.02  # width of the smooth step in the ignition integral
M_NO2 = 46.0055e-3
NO_T_FLOOR = 1200.0
BULK_FLOOR = 0.05
TAU_MIN_DEG = 1.5


class CycleResult(NamedTuple):
    """Outputs of :func:`simulate_cycle` (SI unless the name says otherwise)."""

    theta_deg: jnp.ndarray  # (n,) crank angle grid
    p_Pa: jnp.ndarray  # (n,)
    V_m3: jnp.ndarray
    T_mean_K: jnp.ndarray  # (n,) mass-average p V / (R_u N)
    T_zones_K: jnp.ndarray  # (n, Z): bulk, unburned parcels, burned parcels
    hrr_J_deg: jnp.ndarray  # (n,) chemical heat-release rate LHV dm_fuel,burned/dtheta
    fuel_burned_kg: jnp.ndarray  # (n,)
    no_ppm_history: jnp.ndarray  # (n,)
    soot_kg_history: jnp.ndarray  # (n,)
    imep_gross_bar: jnp.ndarray  # closed-cycle indicated work / V_d (IVC -> EVO)
    work_J: jnp.ndarray
    wall_heat_J: jnp.ndarray
    p_max_bar: jnp.ndarray
    p_max_deg: jnp.ndarray
    ca10_deg: jnp.ndarray
    ca50_deg: jnp.ndarray
    ca90_deg: jnp.ndarray
    no_ppm: jnp.ndarray
    no_g_kWh: jnp.ndarray  # as NO2-equivalent per indicated (closed-cycle) work
    soot_g_kWh: jnp.ndarray  # per indicated (closed-cycle) work
    soot_mg: jnp.ndarray
    T_evo_K: jnp.ndarray
    p_evo_Pa: jnp.ndarray
    fuel_injected_kg: jnp.ndarray
    energy_residual_J: jnp.ndarray
    energy_residual_pct: jnp.ndarray  # of the injected fuel energy (fired) or of the charge's U (motored)
    charge_moles: jnp.ndarray  # (13,) species moles at EVO, all zones (for the open-valve cycle)


def charge_composition(op: OperatingPoint):
    """Mole fractions of the IVC charge (13 species): (1 - EGR - x_r) air + (EGR + x_r) products by mass."""
    lam = op.egr_lambda
    # products of 1 mol C12H26 with lam * 18.5 mol O2 of air
    n_air = lam * sp.FUEL_O2_STOICH / sp.X_AIR[sp.I_O2]
    prod = jnp.asarray(sp.X_AIR) * n_air + jnp.asarray(sp.FUEL_COMBUSTION_STOICH).at[sp.I_FUEL].set(0.0)
    y_prod = prod * sp.MOLAR_MASS / jnp.sum(prod * sp.MOLAR_MASS)
    y_air = jnp.asarray(sp.X_AIR) * sp.MOLAR_MASS / jnp.sum(sp.X_AIR * sp.MOLAR_MASS)
    f = op.egr_rate + op.residual_fraction
    y = (1.0 - f) * y_air + f * y_prod
    x = y / sp.MOLAR_MASS
    return x / jnp.sum(x)


def _ramp(theta, t0, t1):
    """Smoothed fraction of a uniform-rate event between t0 and t1 [deg] (softplus edges)."""
    s = RAMP_SHARPNESS
    return (jax.nn.softplus(s * (theta - t0)) - jax.nn.softplus(s * (theta - t1))) / (s * (t1 - t0))


def _harmonic_min(a, b):
    """Smooth min of two non-negative rates, a b / (a + b) (0 when either is 0)."""
    s = a + b
    pos = s > 0
    return jnp.where(pos, a * b / jnp.where(pos, s, 1.0), 0.0)


class _Setup(NamedTuple):
    m_parcel: jnp.ndarray  # (P,) kg
    t_start: jnp.ndarray  # (P,) deg
    t_end: jnp.ndarray
    f_radial: jnp.ndarray  # (P,)
    pulse_of: jnp.ndarray  # (P,) one-hot (P, n_pulses)
    soi: jnp.ndarray  # (n_pulses,) actual SOI
    active: jnp.ndarray
    h_liquid: jnp.ndarray  # J/kg
    x_charge: jnp.ndarray
    n_charge: jnp.ndarray  # total moles at IVC
    mean_piston_speed: jnp.ndarray
    V_ivc: jnp.ndarray


def _setup(engine: EngineSpec, calib: CalibrationConstants, op: OperatingPoint, inj: InjectionPattern,
           cfg: CycleConfig) -> _Setup:
    g, ij = engine.geometry, engine.injector
    Na, Nr, Np = cfg.n_axial, cfg.n_radial, cfg.n_pulses
    soi = sm.start_of_injection_deg(inj.soi_deg, op.speed_rpm, calib.C1)
    # injection duration at a nominal cylinder pressure (the IVC pressure times CR^1.35: compression end)
    p_nom = op.p_ivc_Pa * g.compression_ratio**1.35
    dur_s = sm.injection_duration_s(inj.volume_m3, ij.n_holes, ij.hole_diameter_m, ij.discharge_coefficient,
                                    ij.rail_pressure_Pa, p_nom, ij.fuel_density, calib.C2)
    dur_deg = jnp.maximum(dur_s * 6.0 * op.speed_rpm, 0.5)
    m_pulse = inj.volume_m3 * ij.fuel_density * inj.active  # kg per cylinder and pulse
    ia, ir = np.meshgrid(np.arange(Na), np.arange(Nr), indexing="ij")
    ia, ir = ia.ravel(), ir.ravel()  # per parcel within a pulse
    t0 = soi[:, None] + dur_deg[:, None] * ia[None, :] / Na
    t1 = soi[:, None] + dur_deg[:, None] * (ia[None, :] + 1) / Na
    mpar = jnp.broadcast_to((m_pulse / (Na * Nr))[:, None], (Np, Na * Nr))
    fr = sm.radial_velocity_factor(jnp.asarray(ir, dtype=float), Nr)
    pulse_of = jnp.repeat(jnp.eye(Np), Na * Nr, axis=0)
    h_liq = sp.species_h(ij.T_fuel_K, cfg.frozen_T)[sp.I_FUEL] / sp.MOLAR_MASS[sp.I_FUEL] - sm.FUEL_H_FG
    x = charge_composition(op)
    V_ivc = geo.volume(op.theta_ivc_deg, g)
    n_ch = op.p_ivc_Pa * V_ivc / (R_U * op.T_ivc_K)
    return _Setup(mpar.ravel(), t0.ravel(), t1.ravel(), jnp.tile(fr, Np), pulse_of, soi, inj.active, h_liq, x, n_ch,
                  geo.mean_piston_speed(g, op.speed_rpm), V_ivc)


class _State(NamedTuple):
    n: jnp.ndarray  # (Z, S)
    H: jnp.ndarray  # (Z,)
    p: jnp.ndarray
    m_liq: jnp.ndarray  # (P,)
    ign: jnp.ndarray  # (n_pulses,)
    k: jnp.ndarray
    eps: jnp.ndarray
    soot: jnp.ndarray  # (P,)
    W: jnp.ndarray
    Qw: jnp.ndarray
    E_in: jnp.ndarray
    m_burn: jnp.ndarray


def _rhs(theta, s: _State, engine, calib, op, cfg, st: _Setup, T_guess):
    """d(state)/dtheta (per degree) and the zone temperatures."""
    g, ij = engine.geometry, engine.injector
    P = cfg.n_parcels
    dt_dth = 1.0 / (6.0 * op.speed_rpm)
    T = sp.temperature_from_enthalpy(s.H, s.n, T_guess, frozen_T=cfg.frozen_T)
    h = sp.species_h(T, cfg.frozen_T)  # (Z, S)
    cp = sp.species_cp(T, cfg.frozen_T)
    N = jnp.sum(s.n, axis=1)
    p = s.p
    Vz = N * R_U * T / p
    V = geo.volume(theta, g)
    dV = geo.dvolume_dtheta(theta, g) / dt_dth  # m^3/s
    N_tot = jnp.sum(N)
    T_mean = p * V / (R_U * N_tot)
    m_tot = jnp.sum(s.n * sp.MOLAR_MASS)
    rho = m_tot / V
    drho = -rho * dV / V

    dn = jnp.zeros_like(s.n)
    E = jnp.zeros_like(s.H)
    iu = 1 + jnp.arange(P)
    ib = 1 + P + jnp.arange(P)

    # --- injection and spray (2.3)-(2.10)
    rate_frac = (jax.nn.sigmoid(RAMP_SHARPNESS * (theta - st.t_start)) - jax.nn.sigmoid(RAMP_SHARPNESS * (theta - st.t_end))) \
        / (st.t_end - st.t_start)  # 1/deg
    F = _ramp(theta, st.t_start, st.t_end)
    m_inj = st.m_parcel * F
    dm_inj = st.m_parcel * rate_frac / dt_dth  # kg/s
    rho_a = rho
    dp_inj = jnp.maximum(ij.rail_pressure_Pa - p, 1e5)
    d0, Cd, rho_f = ij.hole_diameter_m, ij.discharge_coefficient, ij.fuel_density
    t_mid = 0.5 * (st.t_start + st.t_end)

    def parcel_time(th):
        return jax.nn.softplus(RAMP_SHARPNESS * (th - st.t_start)) / RAMP_SHARPNESS * dt_dth  # s

    def entrained(th):
        t = parcel_time(th)
        u0 = 0.39 * jnp.sqrt(2.0 * dp_inj / rho_f)
        u = sm.spray_velocity(t, rho_f, d0, rho_a, dp_inj) * st.f_radial
        return sm.entrained_mass(st.m_parcel * _ramp(th, st.t_start, st.t_end), u0, u, calib.C_a)

    _, dm_ent_dth = jax.jvp(entrained, (theta,), (jnp.ones_like(theta),))
    m_bulk = jnp.sum(s.n[0] * sp.MOLAR_MASS)
    # entrainment fades once the sprays have taken most of the charge (keeps the bulk zone >~ 2 % of the mass,
    # so its temperature stays well defined): sigmoid((m_b/m - 0.05) / 0.01)
    xb = m_bulk / m_tot
    bulk_limiter = jax.nn.sigmoid((xb - BULK_FLOOR) / (0.2 * BULK_FLOOR))
    dm_ent = jnp.maximum(dm_ent_dth, 0.0) / dt_dth * bulk_limiter  # kg/s
    # the sigmoid alone does not vanish at m_b = 0 (sigmoid(-5) = 0.7 %): late in the expansion the sprays'
    # demand drained the bulk through zero (measured: negative bulk mass from ~111 deg, its temperature
    # jumping to 5600 K, a bump in T_EVO every 0.06 mg of injected volume, docs/notes/2026-12-22-cycle-integrator.md).
    # Smooth cap of the total a at b = m_b / tau_min: every parcel scaled by (1 + (a/b)^4)^(-1/4), a soft min
    # that is 1 - 1e-5 at a = b/20 (the cap leaves the spray phase alone) and -> b/a once the sprays ask for
    # more than the bulk holds: the bulk then decays like exp(-dtheta / 1.5 deg) and stays positive.
    tau_min = TAU_MIN_DEG * dt_dth
    ratio = jnp.minimum(jnp.sum(dm_ent) / (m_bulk / tau_min), 1e50)
    dm_ent = dm_ent / jnp.sqrt(jnp.sqrt(1.0 + ratio**4))
    M_bulk = m_bulk / N[0]
    dn_ent = (dm_ent / M_bulk)[:, None] * (s.n[0] / N[0])[None, :]  # (P, S) mol/s
    dn = dn.at[iu].add(dn_ent).at[0].add(-jnp.sum(dn_ent, axis=0))
    h_ent = jnp.sum(dn_ent * h[0][None, :], axis=1)
    E = E.at[iu].add(h_ent).at[0].add(-jnp.sum(h_ent))

    t_b = sm.breakup_time(rho_f, d0, Cd, rho_a, dp_inj)
    t_since = parcel_time(theta)
    gate_b = jax.nn.sigmoid((t_since - t_b) / (0.1 * t_b))
    u_inj = sm.injection_velocity(ij.rail_pressure_Pa, p, rho_f, Cd)
    mu_a = sm.air_viscosity(T_mean)
    d32 = sm.sauter_mean_diameter(u_inj, d0, rho_f, rho_a, mu_a)
    delta = 1e-2 * st.m_parcel + 1e-12
    ml = jnp.maximum(s.m_liq, 0.0)
    # (2.10) with N_d = 6 m_inj/(pi rho_f d32^3) drops of d = d32 (m_l/m_inj)^(1/3)
    # cbrt(m_l + delta) - cbrt(delta), written without cancellation (a^3 - b^3 = (a - b)(a^2 + ab + b^2)) so that
    # it stays proportional to m_l for m_l << delta (a rounded 0 would bypass the cap below in the derivative)
    c1, c0 = jnp.cbrt(ml + delta), jnp.cbrt(delta)
    size = ml / (c1**2 + c1 * c0 + c0**2) / jnp.cbrt(m_inj + delta)
    n_drops = 6.0 * m_inj / (jnp.pi * rho_f * d32**3)
    u_rel = sm.spray_velocity(t_since, rho_f, d0, rho_a, dp_inj) * st.f_radial
    Tu = T[iu]
    # driven by the mean cylinder gas temperature (the spray's surroundings), not the parcel's own unburned
    # sub-zone: that self-feedback (a small zone cooled by its own evaporation) is a stiff mode RK4 cannot take
    dm_evap = gate_b * sm.evaporation_rate(d32 * size, n_drops, p, T_mean, calib.T_drop_K, u_rel, rho_a)
    # (2.10) ends like m_l^(1/3): stiff at m_l -> 0. Harmonic cap at m_l / tau_min (tau_min = 1.5 deg): a
    # parcel's liquid (and, below, its burnable fuel) cannot vanish faster than in ~1.5 deg, which keeps RK4
    # at steps <= 0.5 deg and its tangents stable (measured: docs/notes/engine_cycle.md).
    dm_evap = _harmonic_min(dm_evap, ml / tau_min)
    dn = dn.at[iu, sp.I_FUEL].add(dm_evap / sp.MOLAR_MASS[sp.I_FUEL])
    E = E.at[iu].add(dm_evap * st.h_liquid)
    dm_liq = dm_inj - dm_evap

    # --- turbulence (2.11)-(2.12), ignition (2.15)-(2.16)
    dk, deps = sm.k_epsilon_rhs(s.k, s.eps, rho, drho)
    T_bulk = T[0]
    tau_id = sm.ignition_delay_s(p, T_bulk, calib.A_id)
    started = jax.nn.sigmoid(RAMP_SHARPNESS * (theta - st.soi)) * st.active
    dign = started / tau_id  # 1/s
    ignited = jax.nn.sigmoid((s.ign - 1.0) / IGNITION_WIDTH)  # (n_pulses,)
    g_p = st.pulse_of @ ignited  # (P,)

    # --- combustion (2.17)-(2.22)
    nu = s.n[iu]
    n_f, n_o2 = nu[:, sp.I_FUEL], nu[:, sp.I_O2]
    Vu = Vz[iu]
    mass_u = jnp.sum(nu * sp.MOLAR_MASS, axis=1)
    mass_b = jnp.sum(s.n[ib] * sp.MOLAR_MASS, axis=1)
    m_gas_u = mass_u - n_f * sp.MOLAR_MASS[sp.I_FUEL]
    y_o2 = jnp.maximum(n_o2 * sp.MOLAR_MASS[sp.I_O2] / m_gas_u, 0.0)
    s_o2 = sp.FUEL_O2_STOICH * sp.MOLAR_MASS[sp.I_O2] / sp.MOLAR_MASS[sp.I_FUEL]
    T_flame = Tu + FUEL_LHV * y_o2 / ((y_o2 + s_o2) * CP_BURNED)  # = LHV / ((1 + s/Y_O2) cp_b), finite at Y_O2 = 0
    tau_l = sm.laminar_time(n_f / Vu, n_o2 / Vu, T_flame)
    tau_t = sm.turbulent_time(s.k, s.eps, calib.C4)
    x_b = mass_b / (mass_b + mass_u)
    tau_b = sm.characteristic_time(tau_l, tau_t, x_b)
    n_f_avail = 0.5 * (n_f + n_o2 / sp.FUEL_O2_STOICH - jnp.sqrt((n_f - n_o2 / sp.FUEL_O2_STOICH) ** 2
                                                                  + (1e-3 * n_f + 1e-30) ** 2))
    n_f_pos = jnp.maximum(n_f_avail, 0.0)
    # tau_lam ~ [fuel]^0.75 makes (2.17) stiff as the fuel runs out: same one-step cap as the evaporation
    r_f = g_p * _harmonic_min(sm.burn_rate(n_f_pos, 0.0, tau_b), n_f_pos / tau_min) if cfg.combustion else jnp.zeros(P)
    carrier = (sp.FUEL_O2_STOICH * r_f / (n_o2 + 1e-30))[:, None] * nu.at[:, sp.I_FUEL].set(0.0)
    transfer = carrier.at[:, sp.I_FUEL].set(r_f)  # (P, S) mol/s from u to b
    h_tr = jnp.sum(transfer * h[iu], axis=1)
    dn = dn.at[iu].add(-transfer).at[ib].add(transfer + r_f[:, None] * jnp.asarray(sp.FUEL_COMBUSTION_STOICH)[None, :])
    E = E.at[iu].add(-h_tr).at[ib].add(h_tr)
    dm_burn = jnp.sum(r_f) * sp.MOLAR_MASS[sp.I_FUEL]

    # --- mixing between the unburned sub-zones (module docstring): each sends its content at the rate r_mix
    # into a pool that is shared back in proportion to the zone masses (masses, species and enthalpy conserved)
    r_mix = _harmonic_min(calib.C_mix * s.eps / s.k, 1.0 / tau_min + 0.0 * s.k)
    w_u = mass_u / jnp.sum(mass_u)
    H_u = jnp.sum(nu * h[iu], axis=1)
    dn = dn.at[iu].add(r_mix * (w_u[:, None] * jnp.sum(nu, axis=0)[None, :] - nu))
    E = E.at[iu].add(r_mix * (w_u * jnp.sum(H_u) - H_u))

    # --- wall heat (2.23)
    A = geo.wall_area(theta, g)
    if cfg.heat_transfer == "hohenberg":
        hc = hohenberg_coefficient(p, V, T_mean, st.mean_piston_speed)
    else:
        p_mot = op.p_ivc_Pa * (st.V_ivc / V) ** 1.35
        w = sm.woschni_velocity(st.mean_piston_speed, geo.displacement(g), op.T_ivc_K, op.p_ivc_Pa, st.V_ivc, p, p_mot)
        hc = sm.woschni_coefficient(g.bore_m, p, T_mean, w)
    hc = calib.heat_transfer_scale * hc
    Tw = engine.T_wall_K
    is_burned = jnp.zeros(1 + 2 * P).at[ib].set(1.0)
    q = hc * (T - Tw) + is_burned * calib.C_r * sm.SIGMA_SB * (T**4 - Tw**4)
    Q = A * Vz / V * q  # W per zone

    # --- pressure from the volume closure (2.2)
    Cp = jnp.sum(s.n * cp, axis=1)
    a = E - Q - jnp.sum(h * dn, axis=1)
    dN = jnp.sum(dn, axis=1)
    dp = (R_U * jnp.sum(dN * T + N * a / Cp) - p * dV) / (V - R_U * jnp.sum(N * Vz / Cp))
    dH = E - Q + Vz * dp

    # --- soot (2.28)-(2.29), in the burned sub-zone temperature, X_O2 of the unburned sub-zone
    x_o2 = n_o2 / jnp.sum(nu, axis=1)
    form, ox = sm.soot_rates(n_f * sp.MOLAR_MASS[sp.I_FUEL], s.soot, x_o2, p, T[ib], calib.A_f, calib.A_o)

    d = _State(dn, dH, dp, dm_liq, dign, dk, deps, form - ox, p * dV, jnp.sum(Q),
               jnp.sum(dm_inj) * st.h_liquid, dm_burn)
    return jax.tree_util.tree_map(lambda x: x * dt_dth, d), T


def _initial_state(engine, calib, op, cfg, st: _Setup) -> _State:
    P = cfg.n_parcels
    Z = 1 + 2 * P
    n0 = st.n_charge * st.x_charge
    frac = jnp.concatenate([jnp.ones(1), jnp.full(2 * P, SEED)])
    n = frac[:, None] * n0[None, :]
    n = n.at[0].set(n0 * (1.0 - 2 * P * SEED))
    H = jnp.sum(n * sp.species_h(jnp.full(Z, op.T_ivc_K), cfg.frozen_T), axis=1)
    k0, e0 = sm.k_epsilon_ivc(st.mean_piston_speed, calib.beta_k, calib.l_I_m)
    z = jnp.zeros(())
    return _State(n, H, jnp.asarray(op.p_ivc_Pa, float), jnp.zeros(P), jnp.zeros(cfg.n_pulses), k0, e0,
                  jnp.zeros(P), z, z, z, z)


def _u_total(s: _State, T, V, cfg):
    return jnp.sum(s.H) - s.p * V


def _no_step(theta, s: _State, T, no, y, calib, cfg, dt_s):
    """Explicit Euler step of the passive NO tracer per burned sub-zone (2.24)."""
    P = cfg.n_parcels
    ib = 1 + P + jnp.arange(P)
    nb = s.n[ib][:, :12]
    Tb = jnp.maximum(T[ib], NO_T_FLOOR)  # below ~1500 K thermal NO is nil; the floor keeps exp() finite
    b = eqm.element_moles(nb)
    n_eq, y_new = jax.vmap(lambda T_, b_, y_: eqm.equilibrium_moles(T_, s.p, b_, y_, iterations=4))(Tb, b, y)
    Vb = jnp.sum(s.n[ib], axis=1) * R_U * T[ib] / s.p
    C_eq = n_eq / Vb[:, None]
    rate = nox.no_formation_rate(Tb, C_eq, no / Vb, calib.k1_scale)  # mol/(m^3 s)
    return no + dt_s * rate * Vb, y_new


@partial(jax.jit, static_argnames=("cfg",))
def simulate_cycle(engine: EngineSpec, calib: CalibrationConstants, op: OperatingPoint, injection: InjectionPattern,
                   cfg: CycleConfig = CycleConfig()) -> CycleResult:
    """Closed cycle IVC -> EVO (module docstring); pure, jit-compiled, vmappable, differentiable."""
    st = _setup(engine, calib, op, injection, cfg)
    P = cfg.n_parcels
    g = engine.geometry
    n_steps = int(np.round(275.0 / cfg.step_deg))  # static count; the grid spans IVC..EVO
    h = (op.theta_evo_deg - op.theta_ivc_deg) / n_steps
    s0 = _initial_state(engine, calib, op, cfg, st)
    T0 = jnp.full(1 + 2 * P, op.T_ivc_K)
    ib = 1 + P + jnp.arange(P)
    b0 = eqm.element_moles(s0.n[ib][:, :12])
    y0 = jax.vmap(lambda b_: eqm.initial_guess(jnp.asarray(2000.0), s0.p, eqm._floored(b_)))(b0)
    y0 = jax.vmap(lambda b_, y_: eqm.element_potentials(NO_T_FLOOR, s0.p, b_, y_))(b0, y0)
    rhs = partial(_rhs, engine=engine, calib=calib, op=op, cfg=cfg, st=st)

    def add(a, b, c):
        return jax.tree_util.tree_map(lambda x, y: x + c * y, a, b)

    def step(carry, i):
        s, Tg, no, y = carry
        th = op.theta_ivc_deg + i * h
        k1, T1 = rhs(th, s, T_guess=Tg)
        k2, _ = rhs(th + h / 2, add(s, k1, h / 2), T_guess=T1)
        k3, _ = rhs(th + h / 2, add(s, k2, h / 2), T_guess=T1)
        k4, _ = rhs(th + h, add(s, k3, h), T_guess=T1)
        s1 = jax.tree_util.tree_map(lambda x, a, b, c, d: x + h / 6 * (a + 2 * b + 2 * c + d), s, k1, k2, k3, k4)
        T_new = sp.temperature_from_enthalpy(s1.H, s1.n, T1, frozen_T=cfg.frozen_T)
        no1, y1 = _no_step(th + h, s1, T_new, no, y, calib, cfg, h / (6.0 * op.speed_rpm))
        out = (s1.p, T_new, s1.m_burn, jnp.sum(no1), jnp.sum(s1.soot), jnp.sum(s1.n))
        return (s1, T_new, no1, y1), out

    (sN, TN, noN, _), hist = jax.lax.scan(step, (s0, T0, jnp.zeros(P), y0), jnp.arange(n_steps))
    p_h, T_h, mb_h, no_h, soot_h, N_h = hist
    theta = op.theta_ivc_deg + h * jnp.arange(n_steps + 1)
    p = jnp.concatenate([s0.p[None], p_h])
    Tz = jnp.concatenate([T0[None], T_h])
    mb = jnp.concatenate([jnp.zeros(1), mb_h])
    N_all = jnp.concatenate([jnp.sum(s0.n)[None], N_h])
    no_all = jnp.concatenate([jnp.zeros(1), no_h])
    soot_all = jnp.concatenate([jnp.zeros(1), soot_h])
    V = geo.volume(theta, g)
    T_mean = p * V / (R_U * N_all)
    Vd = geo.displacement(g)
    m_f = jnp.sum(st.m_parcel)
    work = sN.W
    imep = work / Vd / 1e5
    U0 = _u_total(s0, T0, V[0], cfg)
    U1 = _u_total(sN, TN, V[-1], cfg) + jnp.sum(sN.m_liq) * st.h_liquid
    resid = U1 - U0 + work + sN.Qw - sN.E_in
    u_sens = jnp.sum(s0.n * (sp.species_h(op.T_ivc_K, cfg.frozen_T) - sp.species_h(298.15, cfg.frozen_T))) - s0.p * V[0] \
        + jnp.sum(s0.n) * R_U * 298.15
    scale = jnp.where(m_f > 0, m_f * FUEL_LHV, jnp.abs(u_sens))
    i_max = jnp.argmax(p)
    x_b = mb / jnp.maximum(mb[-1], 1e-30)

    def crossing(level):
        j = jnp.clip(jnp.sum(x_b < level) - 1, 0, n_steps - 1)
        w = (level - x_b[j]) / jnp.maximum(x_b[j + 1] - x_b[j], 1e-30)
        return theta[j] + w * h

    W_kWh = work / 3.6e6
    no_mol = noN.sum()
    soot_kg = sN.soot.sum()
    hrr = jnp.gradient(mb, h) * FUEL_LHV
    return CycleResult(theta, p, V, T_mean, Tz, hrr, mb, no_all / N_all * 1e6, soot_all, imep, work, sN.Qw,
                       p[i_max] / 1e5, theta[i_max], crossing(0.1), crossing(0.5), crossing(0.9),
                       no_mol / N_all[-1] * 1e6, no_mol * M_NO2 * 1e3 / W_kWh, soot_kg * 1e3 / W_kWh, soot_kg * 1e6,
                       T_mean[-1], p[-1], m_f, resid, 100.0 * resid / scale, jnp.sum(sN.n, axis=0))
