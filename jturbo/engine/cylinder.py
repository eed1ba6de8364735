"""Cylinder models of the turbocharged operating point behind one interface (issue 21, spec 06 §6.1), pure JAX.

Interface. A cylinder model is a hashable object (a NamedTuple of floats, closed over by the compiled
solve, so it is static) with

    model(engine: EngineConfig, ivc: IVCState, controls: Controls, speed_rpm) -> CylinderResult

from the state at inlet-valve closing (IVC) to exhaust-valve opening (EVO): indicated work of the closed
part, wall heat, fuel mass and energy, p/T/V at EVO and the polytropic exponent just before EVO (for the
open-valve continuation, :mod:`jturbo.engine.open_cycle`), peak pressure, mean-gas and burned-zone peak
temperature. ``fuel_in_charge`` (class attribute) says whether the fuel comes with the charge (premixed
SI: the cylinder mass stays m_IVC) or is injected (diesel: m(theta) = m_IVC + m_f x_b(theta)).

Closed-cycle kernel (:func:`closed_cycle`): single-zone first law with constant ratio of specific heats
gamma on a fixed crank-angle grid IVC...EVO (``EngineConfig.step_deg``),

    d(p V^gamma) = (gamma - 1) V^(gamma - 1) (dQ_c - dQ_w)                   (first law, ideal gas, cv const)
    p(theta)     = [p_IVC V_IVC^gamma + (gamma - 1) int V^(gamma-1) (dQ_c - dQ_w)] / V^gamma

integrated by the trapezoidal rule (exact for adiabatic compression), dQ_c = m_f LHV eta_comb dx_b
(Wiebe burned fraction of :mod:`jturbo.combustion.wiebe`), and the wall heat (Woschni 1967)

    dQ_w/dtheta = h A (T - T_w) / (6 N)        [J/deg],  T = p V / (m R)
    h = 3.26 B^-0.2 (p/kPa)^0.8 T^-0.55 w^0.8  [W/(m^2 K)],
    w = C1 v_p + C2 V_d T_IVC / (p_IVC V_IVC) (p - p_mot)     C1 = 2.28, C2 = 3.24e-3 m/(s K)

(p_mot the motored pressure p_IVC (V_IVC/V)^gamma; the combustion term is smoothly clipped at 0) — solved
by a fixed number of Picard sweeps (the wall heat of the last sweep's pressure), so every output is a
smooth function of every input (jax.grad / implicit differentiation of the steady state work).

Burned-zone temperature (two-zone, Lavoie / Krieger-Borman split of the single-zone pressure): the unburned
zone is compressed isentropically, ``T_u = T_IVC (p/p_IVC)^((gamma-1)/gamma)``; both zones share p and R,
so ``m R T = m R ((1 - x_b) T_u + x_b T_b)`` gives ``T_b = (T - (1 - x_b) T_u) / x_b``; its peak over the
points with x_b >= ``XB_MIN`` is the T_max of the thermal-load factor (spec 07 (3.6)). Assumptions: one
gamma and R for both zones and the whole cycle (no dissociation), wall heat taken from the mean gas.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jturbo.combustion import geometry as geo
from jturbo.traces import EngineGeometry

#: Woschni constants (compression/expansion C1 [-], combustion C2 [m/(s K)]) and the h prefactor
WOSCHNI_C1 = 2.28
WOSCHNI_C2 = 3.24e-3
WOSCHNI_H = 3.26
#: smallest burned fraction at which the burned-zone temperature enters T_max
XB_MIN = 0.05
#: Picard sweeps of the wall heat (the change after 3 sweeps is < 1e-6 relative on the test engines)
N_PICARD = 4


class EngineConfig(NamedTuple):
    """Static description of the engine: geometry, cylinders, valve events, working gas, fuel, walls.

    ``theta_ivc_deg``/``theta_evo_deg`` [deg from firing TDC]; ``gamma``, ``R`` [J/(kg K)] of the working
    gas (cylinder and open cycle); ``T_wall_K``; fuel lower heating value [J/kg], stoichiometric
    air/fuel ratio [-] and combustion efficiency [-]; ``step_deg`` the crank-angle grid of the closed
    cycle (static). ``n_cylinders`` and the geometry must be plain numbers.
    """

    geometry: EngineGeometry
    n_cylinders: int
    theta_ivc_deg: float = -150.0
    theta_evo_deg: float = 125.0
    gamma: float = 1.35
    R: float = 287.0
    T_wall_K: float = 450.0
    lhv_J_kg: float = 42.8e6
    afr_stoich: float = 14.5
    eta_comb: float = 0.98
    step_deg: float = 1.0

    @property
    def cp(self):
        return self.gamma * self.R / (self.gamma - 1.0)

    @property
    def displacement_m3(self):
        """V_d of one cylinder [m^3]."""
        return self.geometry.displacement_m3

    def crank_grid(self) -> np.ndarray:
        """The fixed closed-cycle grid IVC...EVO [deg] (numpy: static shape)."""
        n = int(np.ceil((self.theta_evo_deg - self.theta_ivc_deg) / self.step_deg)) + 1
        return np.linspace(self.theta_ivc_deg, self.theta_evo_deg, n)


class IVCState(NamedTuple):
    """Charge at IVC: pressure [Pa], temperature [K], residual mass fraction and EGR mass fraction of the
    charge [-] (the last two for Wiebe correlations that use the dilution)."""

    p_Pa: float
    T_K: float
    residual_fraction: float
    egr_rate: float


class Controls(NamedTuple):
    """Controls of one operating point (all floats, differentiable).

    ``fuel_mg``: injected fuel per cylinder and cycle [mg] (diesel; ignored by premixed SI models);
    ``timing_deg``: start of injection [deg ATDC] (diesel) or spark advance [deg BTDC] (SI);
    ``egr_rate``: EGR mass fraction of the charge [-]; ``vgt``: VGT vane position xi [0...1] (used only by
    a VGT turbine fit); ``wastegate``: wastegate opening [0...1] of its full area; ``lambda_``: air excess
    ratio of a premixed SI charge [-].
    """

    fuel_mg: float = 0.0
    timing_deg: float = -5.0
    egr_rate: float = 0.0
    vgt: float = 1.0
    wastegate: float = 0.0
    lambda_: float = 1.0


class CylinderResult(NamedTuple):
    """Closed part of the cycle IVC -> EVO (per cylinder and cycle)."""

    work_J: object  # indicated work int p dV over IVC...EVO
    wall_heat_J: object  # heat to the walls over IVC...EVO
    fuel_kg: object
    fuel_energy_J: object  # m_f LHV
    p_evo_Pa: object
    T_evo_K: object
    V_evo_m3: object
    n_expansion: object  # polytropic exponent over the last ``EXPANSION_FIT_DEG`` before EVO
    p_max_Pa: object
    T_max_K: object  # mean-gas peak temperature
    T_burned_max_K: object  # burned-zone peak temperature (two-zone split)


#: crank-angle span before EVO over which the polytropic exponent of the expansion is taken [deg]
EXPANSION_FIT_DEG = 20.0


def _smooth_pos(x, eps):
    """0.5 (x + sqrt(x^2 + eps^2)): a C-infinity max(x, 0)."""
    return 0.5 * (x + jnp.sqrt(x * x + eps * eps))


def _cum_trapz(f, theta):
    inc = 0.5 * (f[1:] + f[:-1]) * jnp.diff(theta)
    return jnp.concatenate([jnp.zeros((1,), inc.dtype), jnp.cumsum(inc)])


def woschni_coefficient(p, T, w, bore_m):
    """Woschni h [W/(m^2 K)] = 3.26 B^-0.2 (p/kPa)^0.8 T^-0.55 w^0.8."""
    return WOSCHNI_H * bore_m**-0.2 * (p * 1e-3) ** 0.8 * T**-0.55 * w**0.8


def closed_cycle(engine: EngineConfig, ivc: IVCState, speed_rpm, fuel_kg, xb, fuel_in_charge: bool,
                 wall_heat_scale=1.0) -> CylinderResult:
    """The closed cycle IVC -> EVO for a burned-fraction trace ``xb`` on :meth:`EngineConfig.crank_grid`
    (module docstring): single-zone first law, Woschni wall heat by Picard sweeps, two-zone T_b."""
    g, gam, R = engine.geometry, engine.gamma, engine.R
    th = jnp.asarray(engine.crank_grid())
    V = geo.volume(th, g)
    A = geo.wall_area(th, g)
    V0, p0, T0 = V[0], ivc.p_Pa, ivc.T_K
    m0 = p0 * V0 / (R * T0)
    m = m0 + (0.0 if fuel_in_charge else 1.0) * fuel_kg * xb
    q_fuel = fuel_kg * engine.lhv_J_kg
    Qc = engine.eta_comb * q_fuel * xb
    Vg1 = V ** (gam - 1.0)
    C = p0 * V0**gam
    Ic = _cum_trapz(Vg1, Qc)  # int V^(gamma-1) dQ_c (Stieltjes, trapezoidal)
    p_mot = C / V**gam
    vp = geo.mean_piston_speed(g, speed_rpm)
    wfac = WOSCHNI_C2 * g.displacement_m3 * T0 / (p0 * V0)

    def wall_rate(p):
        T = p * V / (m * R)
        w = WOSCHNI_C1 * vp + wfac * _smooth_pos(p - p_mot, 1e3)
        return wall_heat_scale * woschni_coefficient(p, T, w, g.bore_m) * A * (T - engine.T_wall_K) / (6.0 * speed_rpm)

    p = (C + (gam - 1.0) * Ic) / V**gam
    for _ in range(N_PICARD):
        Iw = _cum_trapz(Vg1 * wall_rate(p), th)
        p = (C + (gam - 1.0) * (Ic - Iw)) / V**gam
    dQw = wall_rate(p)
    T = p * V / (m * R)
    work = _cum_trapz(p, V)[-1]
    wall = _cum_trapz(dQw, th)[-1]
    # polytropic exponent of the last EXPANSION_FIT_DEG before EVO (from the simulated trace, spec §6.1)
    k = max(1, int(round(EXPANSION_FIT_DEG / engine.step_deg)))
    n_exp = jnp.log(p[-1 - k] / p[-1]) / jnp.log(V[-1] / V[-1 - k])
    T_u = T0 * (p / p0) ** ((gam - 1.0) / gam)
    xs = jnp.maximum(xb, XB_MIN)
    T_b = (T - (1.0 - xs) * T_u) / xs
    T_b_max = jnp.max(jnp.where(xb >= XB_MIN, T_b, 0.0))
    return CylinderResult(work, wall, fuel_kg, q_fuel, p[-1], T[-1], V[-1], n_exp, jnp.max(p), jnp.max(T), T_b_max)


def engine_config(geometry: EngineGeometry, operating, *, path=None, **overrides) -> EngineConfig:
    """An :class:`EngineConfig` from an engine file's geometry and :class:`jturbo.traces.OperatingPoint`
    (:func:`jturbo.io.traces.read_engine`): cylinders, IVC/EVO and fuel LHV from the file, the rest from
    ``overrides`` or the defaults. A missing ``n_cylinders`` raises (the engine flow needs it); missing
    IVC/EVO/LHV take the :class:`EngineConfig` defaults unless given in ``overrides``."""
    from jturbo.errors import JturboError

    where = f"{path}: " if path else ""
    n = overrides.pop("n_cylinders", None) or getattr(operating, "n_cylinders", None)
    if n is None:
        raise JturboError(f"{where}the engine file gives no n_cylinders (a row 'n_cylinders,-,6'): the "
                          "operating point needs the number of cylinders")
    n = int(n)
    if n < 1:
        raise JturboError(f"{where}n_cylinders must be at least 1, got {n}")
    kw = {}
    if getattr(operating, "ivc_deg", None) is not None:
        kw["theta_ivc_deg"] = float(operating.ivc_deg)
    if getattr(operating, "evo_deg", None) is not None:
        kw["theta_evo_deg"] = float(operating.evo_deg)
    if getattr(operating, "fuel_lhv_J_kg", None) is not None:
        kw["lhv_J_kg"] = float(operating.fuel_lhv_J_kg)
    if getattr(operating, "wall_temperature_K", None) is not None:
        kw["T_wall_K"] = float(operating.wall_temperature_K)
    kw.update(overrides)
    e = EngineConfig(geometry, n, **kw)
    if not -180.0 < e.theta_ivc_deg < 0.0 < e.theta_evo_deg < 180.0:
        raise JturboError(f"{where}IVC must lie in (-180, 0) and EVO in (0, 180) deg from firing TDC, got "
                          f"IVC {e.theta_ivc_deg}, EVO {e.theta_evo_deg}")
    return e
