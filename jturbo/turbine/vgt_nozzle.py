"""Moraal's modified nozzle for a variable-geometry turbine (Moraal "Variable geometry turbine", spec 03 §3.4).

For Moraal's turbine 2 a speed-independent fit worked: the flow parameter is a function of pressure
ratio and vane position only, an adiabatic nozzle whose zero-flow pressure ratio is ``1 - g(xi)``:

    m  = m_ref * A(xi) * Psi(Pi_eff)                                              [map flow unit]
    Pi_eff = Pi / (1 - g(xi)),   Pi = p_out / p_in = 1 / beta
    g(xi) = g0 + g1 xi + g2 xi^2,   A(xi) = A0 + A1 xi + A2 xi^2     (degrees capped at V - 1)

so each curve meets the abscissa (zero flow) at Pi = 1 - g(xi), i.e. at expansion ratio
beta_0 = 1 / (1 - g(xi)), and chokes at Pi = (1 - g) Pi_crit. Psi is the isentropic orifice function of
spec (4.4) (exhaust k, C1 at the critical ratio, C1-regularised within ``delta`` of Pi_eff = 1; below
beta_0 it continues as reverse flow). xi is the raw vane position in [0, 1]. 1 - g is kept above 0.05
by a smooth floor (C2; inactive on any real map).

Option ``centrifugal`` (default True; not in the source) adds the speed dependence of the zero-flow ratio
by the centrifugal head of spec (2.52): Pi_eff = Pi beta_0(N) / (1 - g(xi)) with beta_0(N) =
(1 + omega^2 r_in^2 c / (2 cp T_ref))^(k/(k-1)) and one fitted geometry factor c in (-0.5, 0.99)
(:func:`jturbo.turbine.scales.zero_flow_ratio`); the curves then meet the abscissa at
beta = beta_0(N) / (1 - g(xi)). Why it is the default: a radial turbine's zero-flow expansion ratio rises
with speed (the rotor pumps against the flow), and Moraal's speed-independent form only fitted his
turbine 2 (on the turbotools map the default fits the flow more than twice as closely:
docs/notes/turbine_families.md); ``centrifugal=False`` is the source's model exactly. With c = 0 the
two coincide.

m_ref = ``scales.flow_ref`` (A dimensionless). Efficiency: the U/C quadratic of
:mod:`jturbo.turbine.efficiency`. Parameters ``{"flow": {"A": (Da + 1,), "g": (Dg + 1,)[, "c": ()]},
"eff": {"a": (B, 6)}}``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo import thermo
from jturbo.guards import soft_floor
from jturbo.fitting import Identity, Interval
from jturbo.maps import TurbineMap
from jturbo.turbine import scales as sc
from jturbo.turbine.base import AbstractTurbineFamily, FamilyError, initial_efficiency, padded_points

ONE_MINUS_G_FLOOR, FLOOR_WIDTH = 0.05, 0.02
C_LO, C_HI = -0.5, 0.99
MAX_DEGREE = 2


def poly(c, xi):
    """c0 + c1 xi + c2 xi^2 + ... (coefficients lowest power first)."""
    return jnp.polyval(c[::-1], xi)


@jax.jit
def _psi_batch(k, Pi, delta):
    return thermo.flow_function_regularized(Pi, k, delta)


@functools.partial(jax.jit, static_argnums=(0,))
def _pi_eff_batch(family, params, scales, speed, ratio, vane):
    def one(s, b, v):
        return family.centrifugal_ratio(params, scales, s) / (b * family.one_minus_g(params, v))

    return jax.vmap(one)(speed, ratio, vane)


@dataclass(frozen=True)
class VGTNozzle(AbstractTurbineFamily):
    """Moraal's VGT modified nozzle (module docstring).

    Options: ``degree`` of A(xi) and g(xi) (<= 2, capped at V - 1), ``centrifugal`` (speed-dependent
    zero-flow ratio, default True; False is Moraal's speed-independent form), ``delta`` (regularisation band).
    """

    name = "vgt_nozzle"
    description = ("Moraal's VGT nozzle (spec 3.4): isentropic nozzle with area A(vane) and zero-flow pressure "
                   "ratio 1 - g(vane), g quadratic in vane position, times the centrifugal beta_0(N) of (2.52) "
                   "(centrifugal=False: Moraal's speed-independent form)")

    degree: int = MAX_DEGREE
    centrifugal: bool = True
    delta: float = 0.01

    def __post_init__(self):
        super().__post_init__()
        if not 0 <= int(self.degree) <= MAX_DEGREE:
            raise FamilyError(f"vgt_nozzle: degree must be 0..{MAX_DEGREE}, got {self.degree!r}")
        if not 0.0 < float(self.delta) < 0.2:
            raise FamilyError(f"delta must be in (0, 0.2), got {self.delta!r}")

    def n_coef(self, n_vanes: int) -> int:
        return int(min(self.degree, n_vanes - 1)) + 1

    def one_minus_g(self, params, vane):
        return soft_floor(1.0 - poly(params["flow"]["g"], vane), ONE_MINUS_G_FLOOR, FLOOR_WIDTH)

    def centrifugal_ratio(self, params, scales, speed):
        if not self.centrifugal:
            return jnp.ones_like(jnp.asarray(speed, float))
        return sc.zero_flow_ratio(scales, speed, params["flow"]["c"])

    def mass_flow(self, params, scales, speed, expansion_ratio, vane):
        pi_eff = self.centrifugal_ratio(params, scales, speed) / (expansion_ratio * self.one_minus_g(params, vane))
        psi = thermo.flow_function_regularized(pi_eff, scales.k, self.delta)
        return scales.flow_ref * poly(params["flow"]["A"], vane) * psi

    def zero_flow_ratio(self, params, scales, speed, vane):
        return self.centrifugal_ratio(params, scales, speed) / self.one_minus_g(params, vane)

    def transforms(self, params):
        tr = {"A": Identity(), "g": Identity()}
        if self.centrifugal:
            tr["c"] = Interval(C_LO, C_HI)
        return {"flow": tr, "eff": None}

    def free_mask(self, params, m, scales):
        """Hold g (and c) where every point is choked at the initial values: the flow ignores them there."""
        pts = padded_points(m)
        pi_eff = np.asarray(_pi_eff_batch(self, params, scales, jnp.asarray(pts["speed"]), jnp.asarray(pts["ratio"]),
                                          jnp.asarray(pts["vane"])))
        if np.any((pi_eff > float(thermo.critical_pressure_ratio(scales.k))) & (pts["weight"] > 0)):
            return None, []
        held = "g" + (" and c" if self.centrifugal else "")
        free = {"A": True, "g": False}
        if self.centrifugal:
            free["c"] = False
        return free, [f"{self.name}: every mapped point is choked at the initial zero-flow ratio, where the flow does "
                      f"not depend on it (1 - g is not identified by the flow data); {held} held at the initial values"]

    def init_params(self, m: TurbineMap, scales: sc.TurbineScales) -> dict:
        """g = 0 (zero flow at beta = 1) and A(xi) by linear least squares of the relative flow error."""
        pts = padded_points(m)
        nc = self.n_coef(scales.n_vanes)
        psi = np.asarray(_psi_batch(scales.k, jnp.asarray(1.0 / pts["ratio"]), float(self.delta)))
        D = np.column_stack([pts["vane"] ** i for i in range(nc)]) * (scales.flow_ref * psi / pts["flow"])[:, None]
        w = pts["weight"]
        sol, *_ = np.linalg.lstsq(D * w[:, None], w, rcond=None)
        flow = {"A": sol, "g": np.zeros(nc)}
        if self.centrifugal:
            flow["c"] = np.asarray(0.3)
        return {"flow": flow, "eff": {"a": initial_efficiency(self, m, scales)}}
