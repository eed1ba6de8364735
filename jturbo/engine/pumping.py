"""Net IMEP from the closed-cycle work with an ideal gas-exchange loop (spec 06 §6.1, Figure 2.2), pure JAX.

Ideal open-valve cycle, per cylinder and cycle (V_BDC = V(180 deg) = V(-180 deg), V_d the displacement):

* EVO -> BDC: the polytropic expansion continues, ``p V^n = p_EVO V_EVO^n``:
  ``W_1 = p_EVO V_EVO / (n - 1) (1 - (V_EVO / V_BDC)^(n - 1))``, n from the simulated trace (the slope of
  ln p over ln V across the last 20 deg before EVO);
* blow-down at BDC to the exhaust pressure, exhaust stroke at constant p_exh: ``W_2 = -p_exh V_d``;
* intake stroke at constant p_int: ``W_3 = p_int V_d``;
* BDC -> IVC with the intake valve open at p_int: ``W_4 = p_int (V_IVC - V_BDC)``.

``IMEP_net = (W_closed + W_1 + W_2 + W_3 + W_4) / V_d``. Assumptions: instantaneous blow-down, no valve
throttling, no overlap; it is the ideal loop of the thesis, not a gas-exchange simulation (issue 21).
"""

from __future__ import annotations

import jax.numpy as jnp

from jturbo.combustion import geometry as geo


def expansion_exponent(theta_deg, p_Pa, V_m3, theta_evo_deg, span_deg: float = 20.0):
    """Polytropic exponent n = -d ln p / d ln V over the last ``span_deg`` before EVO (two-point secant)."""
    th0 = theta_evo_deg - span_deg
    p0, p1 = jnp.interp(th0, theta_deg, p_Pa), jnp.interp(theta_evo_deg, theta_deg, p_Pa)
    V0, V1 = jnp.interp(th0, theta_deg, V_m3), jnp.interp(theta_evo_deg, theta_deg, V_m3)
    return -jnp.log(p1 / p0) / jnp.log(V1 / V0)


def net_imep_ideal(work_closed_J, p_evo_Pa, n_exp, geometry, theta_ivc_deg, theta_evo_deg, p_intake_Pa, p_exhaust_Pa):
    """Net IMEP [Pa] of the closed-cycle work plus the ideal gas-exchange loop (module docstring)."""
    Vd = geo.displacement(geometry)
    V_bdc = geo.volume(180.0, geometry)
    V_evo = geo.volume(theta_evo_deg, geometry)
    V_ivc = geo.volume(theta_ivc_deg, geometry)
    w1 = p_evo_Pa * V_evo / (n_exp - 1.0) * (1.0 - (V_evo / V_bdc) ** (n_exp - 1.0))
    w = work_closed_J + w1 - (p_exhaust_Pa - p_intake_Pa) * Vd + p_intake_Pa * (V_ivc - V_bdc)
    return w / Vd
