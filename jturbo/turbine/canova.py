"""Canova grey box for turbines (thesis §2.5, spec 03 §3.1–3.2, equations (2.45)–(2.52)), joint fit.

Efficiency: the quadratic in U/C with speed-linear coefficients per vane position (2.46)–(2.47), see
:mod:`jturbo.turbine.efficiency` (``vane_model="interp"``: linear interpolation between the measured
vane positions, the source's method; ``"poly"``: coefficients as polynomials in the vane position,
fitted jointly — the smooth alternative).

Flow: a non-isentropic orifice (2.48)–(2.52):

    m = m_ref * area(xi) * Cd(beta; xi) * f(beta_eff; n(xi))                      [map flow unit]
    f(beta; n)   = polytropic orifice function (2.49), C1 at the critical ratio    (thermo)
    n            = 1 / (1 - eta_t (k - 1) / k)                                      (2.50)
    beta_eff     = beta - beta_0(N) + 1                                             (2.51)
    beta_0(N)    = (1 + omega^2 r_in^2 g / (2 cp T_ref))^(k/(k-1)),  g = 1 - (r_out/r_in)^2     (2.52)
    Cd(beta; xi) = 1 + d1(xi) x + d2(xi) x^2,   x = beta / beta_ref - 1              (quadratic in beta)

The joint family's Cd is the quadratic up to the parabola's vertex and constant beyond it (option
``monotone_cd``, default True; C1 because the slope is 0 at the vertex): the source's plain quadratic,
fitted to data whose choked flow falls slightly with speed (which the model can only represent through
Cd(beta)), turns over inside or just beyond the map and makes the extrapolated flow *fall* with
expansion ratio, against spec 03 §3.6. The staged family keeps the source's plain quadratic.

``m_ref`` = ``scales.flow_ref`` (the largest mapped flow), so ``area`` is dimensionless: the effective
area Omega/sqrt(R) of (2.48) in units of m_ref per unit f. Cd and Omega appear only as a product, so
the scale of Cd is fixed by ``Cd(beta_ref) = 1`` at beta_ref = ``scales.ratio_ref`` (the largest mapped
expansion ratio); the source fixes it instead with an extra point Cd(20) = 1 (the staged family
:mod:`jturbo.turbine.canova_staged` reports both). When the flow is a corrected mass flow with a stated
reference, Omega [m^2] = area * m_ref * sqrt(R T_ref) / p_ref (:meth:`CanovaTurbine.inlet_area_m2`).
The rotor geometry factor g (one number for the turbine; the exducer radius is not on the map) is
fitted with g in (-0.5, 0.99) (g < 0 would mean r_out > r_in); where every mapped point is choked for
every admissible g, the flow does not depend on it and it is held at its initial value, with a note.

f is evaluated in its C1-regularised form within ``delta`` of beta_eff = 1 (finite slope at zero flow,
:func:`jturbo.thermo.polytropic_flow_function`); it is 0 at beta = beta_0 and negative (reverse flow)
below it. Exponent n (option ``exponent``): ``"mean"`` (default, the source's "constant for each rack
position"): n of each vane position from its mean measured efficiency (isentropic n = k when the map has
no efficiency); ``"local"``: n at every point from the fitted efficiency model (floored at 5 %).

Parameters ``{"flow": {"area": (B,), "cd": (B, 2) [d1, d2], "n": (B,) (held fixed), "g": ()},
"eff": {"a": (B, 6)}}``, B the vane-basis size. The joint fit starts from the staged procedure's result.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jturbo import thermo
from jturbo.guards import soft_floor
from jturbo.fitting import Identity, Interval, Positive
from jturbo.maps import TurbineMap
from jturbo.turbine import canova_stages as cs
from jturbo.turbine import scales as sc
from jturbo.turbine import vane as vb
from jturbo.turbine.base import AbstractTurbineFamily, FamilyError, TurbineFit, initial_efficiency

#: admissible range of the geometry factor g = 1 - (r_out / r_in)^2 of (2.52)
G_LO, G_HI = -0.5, 0.99
#: efficiency floor of the local polytropic exponent (n -> 1 would make (2.49) 0/0)
ETA_FLOOR, ETA_FLOOR_WIDTH = 0.05, 0.02
EXPONENTS = ("mean", "local")


def discharge_coefficient(d, scales: sc.TurbineScales, expansion_ratio, monotone: bool = False):
    """Cd = 1 + d1 x + d2 x^2 with x = beta / beta_ref - 1 (quadratic in expansion ratio, Cd(beta_ref) = 1).

    ``monotone``: x is clamped at the parabola's vertex x_v = -d1 / (2 d2) (from above for a concave,
    from below for a convex parabola), so Cd is non-decreasing in beta and constant beyond the vertex;
    C1, because the parabola's slope is 0 at its vertex.
    """
    x = expansion_ratio / scales.ratio_ref - 1.0
    if monotone:
        d2 = jnp.where(d[1] == 0.0, 1e-300, d[1])
        xv = -d[0] / (2.0 * d2)
        x = jnp.where(d[1] < 0.0, jnp.minimum(x, xv), jnp.maximum(x, xv))
    return 1.0 + x * (d[0] + x * d[1])


def orifice_flow(area, d, n, g, scales: sc.TurbineScales, speed, expansion_ratio, delta, monotone: bool = False):
    """Spec (2.48)–(2.52) at one point for given vane-position coefficients [map flow unit]."""
    beta_0 = sc.zero_flow_ratio(scales, speed, g)
    beta_eff = thermo.effective_expansion_ratio(expansion_ratio, beta_0)
    f = thermo.polytropic_flow_function(beta_eff, n, delta)
    return scales.flow_ref * area * discharge_coefficient(d, scales, expansion_ratio, monotone) * f


def mean_exponents(m: TurbineMap, scales: sc.TurbineScales, eff_weights: np.ndarray) -> tuple[np.ndarray, list]:
    """n of each measured vane position from its mean (weighted) measured efficiency, spec (2.50)."""
    k = float(scales.k)
    v = sc.map_vanes(m)
    out, notes = [], []
    for xi in np.asarray(scales.vanes):
        sel = v == xi
        w = eff_weights[sel]
        if m.efficiency is None or not np.any(w > 0):
            out.append(k)
            notes.append(f"vane {xi:g}: no efficiency data, isentropic exponent n = k = {k:.4f} used")
            continue
        eta = float(np.sum(np.asarray(m.efficiency)[sel] * w) / np.sum(w))
        out.append(float(thermo.polytropic_exponent(eta, k)))
    return np.asarray(out), notes


def vane_rows_to_basis(values: np.ndarray, mode: str, degree: int, vanes: np.ndarray) -> np.ndarray:
    """Coefficient table (B, ...) whose basis reproduces per-vane ``values`` (V, ...) at the measured vanes.

    Identity for ``"interp"``; least squares of the polynomial for ``"poly"`` (exact when B = V).
    """
    if mode == "interp":
        return np.asarray(values, float)
    W = vb.basis_rows(mode, degree, vanes, vanes)
    flat = np.asarray(values, float).reshape(len(vanes), -1)
    sol, *_ = np.linalg.lstsq(W, flat, rcond=None)
    return sol.reshape((W.shape[1],) + np.shape(values)[1:])


@dataclass(frozen=True)
class CanovaTurbine(AbstractTurbineFamily):
    """Canova turbine grey box, joint fit (see module docstring).

    Options (besides those of :class:`~jturbo.turbine.base.AbstractTurbineFamily`):
        exponent: ``"mean"`` or ``"local"`` polytropic exponent.
        delta: regularisation band of the flow function at beta_eff -> 1 (thermo, default 0.01).
        monotone_cd: Cd non-decreasing in beta (clamped at the parabola's vertex, C1); False: the plain
            quadratic, which can make the flow fall with expansion ratio beyond its vertex.
    """

    name = "canova_turbine"
    description = ("Canova turbine grey box (spec 3.1-3.2): efficiency quadratic in U/C with speed-linear "
                   "coefficients per vane position; non-isentropic orifice flow with beta_0(N), Cd quadratic "
                   "in expansion ratio and an inlet area per vane position; joint fit")

    exponent: str = "mean"
    delta: float = 0.01
    monotone_cd: bool = True

    def __post_init__(self):
        super().__post_init__()
        if self.exponent not in EXPONENTS:
            raise FamilyError(f"exponent must be one of {EXPONENTS}, got {self.exponent!r}")
        if not 0.0 < float(self.delta) < 0.2:
            raise FamilyError(f"delta must be in (0, 0.2), got {self.delta!r}")

    # ---- pure model -------------------------------------------------------------------------------
    def exponent_at(self, params, scales, speed, expansion_ratio, vane, w):
        if self.exponent == "mean":
            return w @ params["flow"]["n"]
        eta = soft_floor(self.efficiency(params, scales, speed, expansion_ratio, vane), ETA_FLOOR, ETA_FLOOR_WIDTH)
        return thermo.polytropic_exponent(eta, scales.k)

    def mass_flow(self, params, scales, speed, expansion_ratio, vane):
        fl = params["flow"]
        w = self.basis(scales, vane)
        n = self.exponent_at(params, scales, speed, expansion_ratio, vane, w)
        return orifice_flow(w @ fl["area"], w @ fl["cd"], n, fl["g"], scales, speed, expansion_ratio, self.delta,
                            self.monotone_cd)

    def zero_flow_ratio(self, params, scales, speed, vane):
        return sc.zero_flow_ratio(scales, speed, params["flow"]["g"])

    def transforms(self, params):
        area = Positive() if self.vane_model == "interp" else Identity()
        return {"flow": {"area": area, "cd": Identity(), "n": Identity(), "g": Interval(G_LO, G_HI)}, "eff": None}

    def free_mask(self, params, m, scales):
        notes = []
        if not g_identifiable(m, scales, params["flow"], self):
            notes.append(f"{self.name}: every mapped point is choked at the initial rotor geometry factor g = "
                         f"{float(params['flow']['g']):.4g}, where the flow does not depend on g (the zero-flow "
                         f"ratio beta_0(N) is not identified by the flow data); g held there")
            return {"area": True, "cd": True, "n": False, "g": False}, notes
        return {"area": True, "cd": True, "n": False, "g": True}, notes

    # ---- set-up -------------------------------------------------------------------------------------
    def init_params(self, m: TurbineMap, scales: sc.TurbineScales) -> dict:
        """Efficiency by linear least squares; flow from the source's staged procedure (canova_stages)."""
        eff = {"a": initial_efficiency(self, m, scales)}
        n, _ = mean_exponents(m, scales, self.eff_weights(m))
        st = cs.staged_flow_search(m, scales, n)
        per_vane = cs.to_joint_convention(st, scales)
        vanes = np.asarray(scales.vanes)
        flow = {key: vane_rows_to_basis(per_vane[key], self.vane_model, self.vane_degree, vanes)
                for key in ("area", "cd", "n")}
        if self.vane_model == "interp":
            flow["area"] = np.maximum(flow["area"], 1e-6)
        flow["g"] = np.asarray(st["g"], float)
        return {"flow": flow, "eff": eff}

    def inlet_area_m2(self, fit: TurbineFit, m: TurbineMap) -> np.ndarray | None:
        """Omega [m^2] (B,) at Cd(beta_ref) = 1, or ``None`` when the map's flow unit is not corrected kg/s."""
        factor = sc.area_m2_per_unit(m, fit.scales)
        if factor is None:
            return None
        return np.asarray(fit.params["flow"]["area"]) * fit.scales.flow_ref * factor


def g_identifiable(m: TurbineMap, scales: sc.TurbineScales, flow: dict, family) -> bool:
    """False when every point is choked at the initial g (the flow then does not depend on g there)."""
    v = sc.map_vanes(m)
    W = vb.basis_rows(family.vane_model, family.vane_degree, scales.vanes, v)
    n = W @ np.asarray(flow["n"], float)
    beta_crit = 1.0 / np.asarray(thermo.critical_pressure_ratio(n))
    beta_0 = np.asarray(sc.zero_flow_ratio(scales, np.asarray(m.speed, float), float(flow["g"])))
    beta_eff = np.asarray(m.expansion_ratio, float) - beta_0 + 1.0
    return bool(np.any(beta_eff < beta_crit))
