"""Ideal open-valve cycle EVO -> IVC (spec 06 §6.1, thesis §2.1.1, Figure 2.2), pure JAX.

Per cylinder and cycle, with one working gas (gamma, R, cp = gamma R / (gamma - 1)) as the closed cycle:

1. EVO -> BDC: the expansion continues with the polytropic exponent n of the simulated trace before EVO,
   ``p_BDC = p_EVO (V_EVO/V_BDC)^n``, ``T_BDC = T_EVO (V_EVO/V_BDC)^(n-1)``, work
   ``W_eb = (p_EVO V_EVO - p_BDC V_BDC) / (n - 1)``.
2. Blow-down at BDC, adiabatic (isentropic for the gas that stays) to the exhaust-manifold pressure p_e:
   ``T_bd = T_BDC (p_e/p_BDC)^((gamma-1)/gamma)``.
3. Exhaust stroke BDC -> TDC at constant p_e, the gas at T_bd: work ``-p_e (V_BDC - V_c)``; the residual
   left in the clearance volume is ``m_r = p_e V_c / (R T_bd)``. The exhaust manifold receives all
   gas at T_bd (turbine-inlet temperature, no manifold heat loss).
4. Intake TDC -> IVC at constant intake-manifold pressure p_i, first law of the open cylinder for the
   mixing of the fresh charge (air + EGR [+ premixed fuel], temperature T_f) with the residual:
   ``m_IVC cv T_IVC - m_r cv T_bd = m_f cp T_f - p_i (V_IVC - V_c)`` with ``m_IVC = m_f + m_r`` and
   ``p_i V_IVC = m_IVC R T_IVC``, ``p_e V_c = m_r R T_bd``; hence

       m_f = [gamma p_i V_IVC - p_e V_c - (gamma - 1) p_i V_c] / (gamma R T_f),
       T_IVC = p_i V_IVC / (R (m_f + m_r)),      x_r = m_r / (m_f + m_r).

   Work of the intake ``+p_i (V_IVC - V_c)`` (the piston returns from BDC to IVC at p_i).

Volumetric efficiency ``eta_v = m_f / (rho_i V_d)``, rho_i = p_i / (R T_f). Assumptions: valves open and
close instantly, no backflow, no heat transfer during gas exchange.
"""

from __future__ import annotations

from typing import NamedTuple

from jturbo.combustion import geometry as geo
from jturbo.engine.cylinder import CylinderResult, EngineConfig


class OpenCycleResult(NamedTuple):
    work_J: object  # W_eb + pumping (exhaust and intake strokes)
    T_blowdown_K: object  # exhaust-manifold (turbine-inlet) temperature
    p_bdc_Pa: object
    residual_kg: object
    fresh_charge_kg: object
    T_ivc_K: object
    residual_fraction: object
    volumetric_efficiency: object


def open_cycle(engine: EngineConfig, cyl: CylinderResult, p_intake_Pa, T_fresh_K, p_exhaust_Pa) -> OpenCycleResult:
    """The ideal open-valve cycle of the module docstring for one cylinder."""
    g, gam, R = engine.geometry, engine.gamma, engine.R
    V_bdc = geo.volume(180.0, g)
    V_c = geo.clearance_volume(g)
    V_ivc = geo.volume(engine.theta_ivc_deg, g)
    n = cyl.n_expansion
    ratio = cyl.V_evo_m3 / V_bdc
    p_bdc = cyl.p_evo_Pa * ratio**n
    T_bdc = cyl.T_evo_K * ratio ** (n - 1.0)
    w_eb = (cyl.p_evo_Pa * cyl.V_evo_m3 - p_bdc * V_bdc) / (n - 1.0)
    T_bd = T_bdc * (p_exhaust_Pa / p_bdc) ** ((gam - 1.0) / gam)
    m_r = p_exhaust_Pa * V_c / (R * T_bd)
    m_f = (gam * p_intake_Pa * V_ivc - p_exhaust_Pa * V_c - (gam - 1.0) * p_intake_Pa * V_c) / (gam * R * T_fresh_K)
    m_ivc = m_f + m_r
    T_ivc = p_intake_Pa * V_ivc / (R * m_ivc)
    work = w_eb - p_exhaust_Pa * (V_bdc - V_c) + p_intake_Pa * (V_ivc - V_c)
    eta_v = m_f * R * T_fresh_K / (p_intake_Pa * g.displacement_m3)
    return OpenCycleResult(work, T_bd, p_bdc, m_r, m_f, T_ivc, m_r / m_ivc, eta_v)
