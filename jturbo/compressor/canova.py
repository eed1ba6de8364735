"""Canova grey box for compressors (thesis §2.4.2, spec 02 §2.2, equations (2.37)–(2.44)).

Flow (spec (2.40)–(2.41)), in the groups Ma, Phi, Psi of spec (2.37)–(2.39):

    Psi = (k1 + k2 Phi) / (k3 - Phi),      k_i = k_i1 + k_i2 Ma

Model II evaluates it directly; Model I uses the closed-form inverse ``Phi = (k3 Psi - k1)/(k2 + Psi)``.
The singularity Phi = k3 is never crossed: fits keep k3 > (1 + fit_margin) max Phi on every mapped line
and k3 > 0 on the extrapolation range Ma in [0, mach_extrap x top mapped Ma]; predictions are guarded
(smooth saturation of the flow just left of the pole, a floor on the pressure ratio; see
:mod:`jturbo.compressor.rational_flow`), and :meth:`Canova.flow_limits` ends each speed line at zero head
(pressure ratio 1) or at the pole guard, whichever comes first. Fit notes say where the pole limits the range.

Efficiency via the corrected power (spec (2.42)–(2.44)):

    P_corr = b1 m³ + b2 m² + b3 m + P_corr,0                                   (2.43)
    b(Ma)  = c0 + c1 Ma + c2 Ma² + c3 Ma³   for b in (b1, b2, b3, P_corr,0)      (cubic in Ma)
    eta_c  = m T_ref cp (Pi^((k-1)/k) - 1) / P_corr                              (2.44)

with m the corrected flow [map unit, kg/s], P_corr [W for kg/s], Pi the Model II pressure ratio at
(speed, m). Beyond the valid range of a line (pressure ratio < 1) the efficiency is evaluated at a flow
that saturates smoothly just past the line's end (:func:`jturbo.compressor.rational_flow.efficiency_flow`). The joint fit holds c0 = 0 (vanishing at Ma = 0 exactly); the staged fit estimates c0 from the
source's extra points at Ma = 0 (c0 ~ 0). The efficiency is evaluated as ``W P/(P² + (1e-6 W)²)`` (W/P to a
relative 1e-12 wherever eta < 1, finite where the power extrapolates through zero) and passed through the
(0, 1) guard :func:`jturbo.guards.soft_unit`.

Parameters: ``{"flow": {"k1": [k11, k12], "k2": [..], "k3": [..]},
"eff": {"b1": [c0..c3], "b2": [..], "b3": [..], "P0": [..]}}``; units of b_i: W/(kg/s)^p with
p = 3, 2, 1, 0 for b1, b2, b3, P0 (map units for maps in other flow units).

Families: ``canova`` (joint: the six k_ij on all points, then the twelve c_ij on all points) and
``canova_staged`` (:class:`CanovaStaged`, the source's staged procedure).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import numpy as np

from jturbo.arrays import array_namespace
from jturbo.compressor import _greybox as gb
from jturbo.compressor import rational_fit as rfit
from jturbo.compressor import rational_flow as rf
from jturbo.compressor import scales as sc
from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit
from jturbo.guards import soft_unit
from jturbo.maps import CompressorMap

POWER_KEYS = ("b1", "b2", "b3", "P0")
#: power of the corrected flow each coefficient multiplies in (2.43)
POWER_EXPONENTS = {"b1": 3, "b2": 2, "b3": 1, "P0": 0}


# ---- pure model --------------------------------------------------------------------------------------
def cubic_in_mach(c, ma):
    """c0 + c1 Ma + c2 Ma² + c3 Ma³."""
    return c[0] + ma * (c[1] + ma * (c[2] + ma * c[3]))


def corrected_power(eff: dict, ma, mass_flow):
    """P_corr = b1 m³ + b2 m² + b3 m + P_corr,0 with cubic-in-Ma coefficients, spec (2.43) [W]."""
    b1, b2, b3, p0 = (cubic_in_mach(eff[k], ma) for k in POWER_KEYS)
    return ((b1 * mass_flow + b2) * mass_flow + b3) * mass_flow + p0


def isentropic_power(scales, mass_flow, pressure_ratio):
    """m T_ref cp (Pi^((k-1)/k) - 1), the numerator of spec (2.44) [W]."""
    x = (scales.k - 1.0) / scales.k
    return mass_flow * scales.T_ref_K * scales.cp * (pressure_ratio**x - 1.0)


def efficiency_from_power(w_is, power):
    """eta = W_is/P_corr (spec (2.44)), regularised where P_corr -> 0 and guarded into (0, 1)."""
    ratio = w_is * power / (power**2 + (1e-6 * w_is) ** 2 + 1e-300)
    return soft_unit(ratio)


def efficiency(params: dict, scales, speed, mass_flow):
    """Isentropic efficiency [-] at corrected speed and flow (spec (2.43)–(2.44))."""
    s = rf.safe_speed(speed)
    q = rf.efficiency_flow(params["flow"], scales, speed, mass_flow)
    pr = rf.pressure_ratio(params["flow"], scales, speed, q)
    ma = sc.mach(scales, s)
    return efficiency_from_power(isentropic_power(scales, q, pr), corrected_power(params["eff"], ma, q))


# ---- efficiency fit in internal (normalised) coordinates ---------------------------------------------
def eff_to_physical(z: dict, ctx: dict) -> dict:
    """c_ij = zhat_ij P_ref / (m_ref^p Ma_ref^j) for j = 1..3; c_i0 from ``ctx["c0"]`` (fixed)."""
    out = {}
    for k in POWER_KEYS:
        p = POWER_EXPONENTS[k]
        xp = array_namespace(z[k], ctx)
        j = np.arange(1, 4)
        c = z[k] * ctx["P_ref"] / (ctx["m_ref"] ** p * ctx["ma_ref"] ** j)
        out[k] = xp.concatenate([xp.atleast_1d(ctx["c0"][k]), c])
    return out


def eff_residual(z, data):
    """Efficiency error (fraction) at every (padded) point, with the fitted flow model's pressure ratio."""
    params = {"flow": data["flow"], "eff": eff_to_physical(z, data["ctx"])}
    pred = jax.vmap(efficiency, in_axes=(None, None, 0, 0))(params, data["scales"], data["speed"],
                                                           data["mass_flow"])
    return pred - data["efficiency"]


def measured_power(m: CompressorMap, scales) -> np.ndarray:
    """Corrected power of each mapped point from its measured Pi and eta, spec (2.44) solved for P_corr."""
    k = float(scales.k)
    q, pr = np.asarray(m.mass_flow, float), np.asarray(m.pressure_ratio, float)
    w = q * float(scales.T_ref_K) * float(scales.cp) * (pr ** ((k - 1.0) / k) - 1.0)
    eta = np.asarray(m.efficiency, float)
    return np.divide(w, eta, out=np.full_like(w, np.nan), where=eta > 0)


def power_points(m: CompressorMap, scales) -> np.ndarray:
    """Mask of the points whose measured corrected power (2.44) is usable: efficiency > 0 and Pi > 1."""
    return (np.asarray(m.efficiency) > 0) & (np.asarray(m.pressure_ratio) > 1.0)


def eff_refs(m: CompressorMap, scales, lines: gb.LineTable) -> dict:
    ok = power_points(m, scales)
    return {"P_ref": float(np.median(measured_power(m, scales)[ok])),
            "m_ref": float(np.max(m.mass_flow)), "ma_ref": float(np.max(lines.mach))}


def initial_eff_internal(m: CompressorMap, scales, refs: dict) -> dict:
    """Linear least squares of the measured corrected power (relative error) on the 12 basis terms."""
    ok = power_points(m, scales)
    P = measured_power(m, scales)[ok] / refs["P_ref"]
    q = np.asarray(m.mass_flow, float)[ok] / refs["m_ref"]
    ma = gb.np_groups(scales, m.speed)["mach"][ok] / refs["ma_ref"]
    cols = [ma**j * q**POWER_EXPONENTS[k] for k in POWER_KEYS for j in (1, 2, 3)]
    A = np.column_stack(cols) / P[:, None]
    sol, *_ = np.linalg.lstsq(A, np.ones_like(P), rcond=None)
    sol = sol.reshape(4, 3)
    return {k: np.asarray(sol[i]) for i, k in enumerate(POWER_KEYS)}


def eff_internal_from_physical(eff: dict, refs: dict) -> dict:
    out = {}
    for k in POWER_KEYS:
        p = POWER_EXPONENTS[k]
        j = np.arange(1, 4)
        out[k] = np.asarray(np.asarray(eff[k], float)[1:] * refs["m_ref"] ** p * refs["ma_ref"] ** j
                            / refs["P_ref"])
    return out


def fit_efficiency(m: CompressorMap, scales, flow: dict, lines: gb.LineTable, *, max_steps: int,
                   c0: dict | None = None, z0: dict | None = None, **lsq) -> gb.Solved:
    """Least squares of the efficiency error on all points (c_i0 held at ``c0``, default 0)."""
    refs = eff_refs(m, scales, lines)
    ctx = dict(refs, c0={k: np.asarray(0.0 if c0 is None else c0[k], float) for k in POWER_KEYS})
    z0 = initial_eff_internal(m, scales, refs) if z0 is None else z0
    pts = gb.padded_points(m)
    data = {"ctx": ctx, "flow": jax.tree_util.tree_map(np.asarray, flow), "scales": scales,
            "speed": pts["speed"], "mass_flow": pts["mass_flow"], "efficiency": pts["efficiency"]}
    return gb.solve(eff_residual, eff_to_physical, z0, data, pts["eff_weight"], max_steps=max_steps, **lsq)


# ---- the families ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Canova(rfit.RationalFlowFamily, AbstractCompressorFamily):
    """Canova grey box, joint fit (see module docstring).

    Options:
        fit_margin: the fit keeps k3 >= (1 + fit_margin) x the largest Phi of every mapped line.
        mach_extrap: constraints (k3 > 0) hold for Ma in [0, mach_extrap x the top mapped Ma].
        max_steps: Levenberg–Marquardt iteration cap per stage.
    """

    name = "canova"
    directions = ("I", "II")
    predicts_efficiency = True
    relative_cost = 1.8
    description = ("Canova grey box (spec 2.2): Psi = (k1 + k2 Phi)/(k3 - Phi), k_i linear in Ma; "
                   "efficiency from the corrected power cubic in flow, coefficients cubic in Ma; joint fit")

    fit_margin: float = 0.015
    mach_extrap: float = 1.25
    max_steps: int = 300

    def init_params(self, m: CompressorMap, scales: sc.Scales) -> dict:
        flow, lines = self.initial_flow_params(m, scales)
        eff = zero_power()
        if m.efficiency is not None:
            refs = eff_refs(m, scales, lines)
            ctx = dict(refs, c0={k: np.asarray(0.0) for k in POWER_KEYS})
            eff = eff_to_physical(initial_eff_internal(m, scales, refs), ctx)
        return {"flow": _np_tree(flow), "eff": _np_tree(eff)}

    def efficiency(self, params, scales, speed, mass_flow):
        return efficiency(params, scales, speed, mass_flow)

    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
        direction, max_steps, scales, nominal, flow_fit, lines = self.fit_flow_stage(m, direction, options)
        params = {"flow": flow_fit.params, "eff": zero_power()}
        std = {"flow": flow_fit.std, "eff": _np_tree(zero_power())}
        results = {"flow": flow_fit.result}
        notes = []
        if m.efficiency is not None and np.any(np.asarray(m.efficiency) > 0):
            eff_fit = fit_efficiency(m, scales, flow_fit.params, lines, max_steps=max_steps, **options)
            params["eff"], std["eff"] = eff_fit.params, eff_fit.std
            results["efficiency"] = eff_fit.result
        else:
            notes.append(f"{self.name}: the map has no efficiency data; this fit predicts no efficiency")
        return _finish(self, m, scales, nominal, direction, params, std, results, lines, notes)


# ---- helpers ---------------------------------------------------------------------------------------------
def zero_power() -> dict:
    return {k: np.zeros(4) for k in POWER_KEYS}


def _np_tree(tree):
    return jax.tree_util.tree_map(lambda a: np.asarray(a, float), tree)


def _finish(family, m, scales, nominal, direction, params, std, results, lines, notes) -> CompressorFit:
    params = {"flow": _np_tree(params["flow"]), "eff": _np_tree(params["eff"])}
    fit = CompressorFit(family, params, scales, direction, results, nominal, map_name=m.meta.name,
                        param_std={"flow": _np_tree(std["flow"]), "eff": _np_tree(std["eff"])},
                        efficiency_fitted=any(k.startswith("eff") for k in results))
    if nominal:
        fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
    ma_ext = gb.mach_extrap(lines.mach, family.mach_extrap)
    fit.notes.extend(notes)
    fit.notes.extend(rfit.pole_notes(params["flow"], scales, lines, ma_ext, family.name))
    if not fit.converged:
        stages = [k for k, r in results.items() if not bool(np.all(r.converged))]
        fit.notes.append(f"{family.name}: the fit did NOT converge (stage(s): {', '.join(stages)})")
    return fit
