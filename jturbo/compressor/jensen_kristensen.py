"""Jensen & Kristensen compressor model (Moraal & Kolmanovsky M23–M31; spec 02 §2.3).

Flow (M27; Model I by its inverse M29) — the same rational form as Canova's (2.40)–(2.41):

    Psi = (k1 + k2 Phi) / (k3 - Phi),      k_i = k_i1 + k_i2 M

with M the tip (inlet) Mach number (M26 = spec (2.37)), Phi the flow coefficient (M25 = (2.38)) and Psi the
head parameter (M23 = (2.39)). The pole Phi = k3 is handled as in :mod:`jturbo.compressor.rational_flow`:
the fit keeps k3 > 0 for every speed in [0, Ma_ext] (Moraal's only constraint) and, in addition, the pole
right of every mapped point; predictions are guarded and speed lines end at pressure ratio 1 or the pole.

Efficiency (M28):

    eta_c = a1 Phi² + a2 Phi + a3,      a_i = (a_i1 + a_i2 M) / (a_i3 - M)

stored and fitted in the equivalent normalised form (numerator and denominator divided by a_i3)

    a_i = (alpha_i + beta_i M) / (1 - gamma_i M),   alpha_i = a_i1/a_i3, beta_i = a_i2/a_i3, gamma_i = 1/a_i3

which also contains the limit a_i3 -> ±inf (gamma_i = 0: a_i linear in M) where M28 itself is not
identifiable (a_i1, a_i2, a_i3 -> inf together). The pole M = a_i3 = 1/gamma_i is kept away from the mapped
and extrapolated Mach range [0, Ma_ext] by a transform, ``gamma_min < gamma_i < gamma_max`` with
``gamma_max = (1 - 2 DEN_FLOOR)/Ma_ext`` (a_i3 >= 1.04 Ma_ext when positive) and
``gamma_min = -NEG_POLE_FACTOR/Ma_ext`` (a_i3 <= -Ma_ext/4 when negative). In prediction the denominator is
floored smoothly at ``DEN_FLOOR`` (identity on the whole range [0, Ma_ext]) and the efficiency passes
through the (0, 1) guard :func:`jturbo.guards.soft_unit`. Beyond the valid flow range of a
line the efficiency is evaluated at a flow that saturates smoothly just past the line's end
(:func:`jturbo.compressor.rational_flow.efficiency_flow`), so it stays bounded and C² there as well.
:func:`moraal_coefficients` converts to (a_i1, a_i2, a_i3).

Parameters: ``{"flow": {"k1", "k2", "k3"}: [k_i1, k_i2]``, ``"eff": {"a1", "a2", "a3"}: [alpha_i, beta_i,
gamma_i]}`` (dimensionless).

Fit (joint, as Moraal): the six k_ij by least squares of the relative error of the predicted variable
on all points, then the nine a_ij by least squares of the efficiency error on all points.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import _greybox as gb
from jturbo.compressor import rational_fit as rfit
from jturbo.compressor import rational_flow as rf
from jturbo.compressor import scales as sc
from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit
from jturbo.guards import soft_floor, soft_unit
from jturbo.maps import CompressorMap

EFF_KEYS = ("a1", "a2", "a3")
#: smooth floor of 1 - gamma_i M in prediction (identity for 1 - gamma_i M >= 2 DEN_FLOOR)
DEN_FLOOR = 0.02
#: negative poles a_i3 are kept below -Ma_ext / NEG_POLE_FACTOR
NEG_POLE_FACTOR = 4.0


def eff_coefficients(eff: dict, ma):
    """a1, a2, a3 at Mach number ``ma``: a_i = (alpha_i + beta_i M)/(1 - gamma_i M), Moraal M28 (guarded)."""
    out = []
    for k in EFF_KEYS:
        a = eff[k]
        den = soft_floor(1.0 - a[2] * ma, DEN_FLOOR, DEN_FLOOR)
        out.append((a[0] + a[1] * ma) / den)
    return out


def moraal_coefficients(eff: dict) -> dict:
    """(a_i1, a_i2, a_i3) of M28 from the stored (alpha_i, beta_i, gamma_i) (inf where gamma_i = 0)."""
    out = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in EFF_KEYS:
            al, be, ga = (float(v) for v in np.asarray(eff[k], float))
            out[k] = np.array([al / ga, be / ga, 1.0 / ga]) if ga != 0 else np.array([np.inf, np.inf, np.inf])
    return out


def efficiency(params: dict, scales, speed, mass_flow):
    """eta_c = a1 Phi² + a2 Phi + a3 (Moraal M28) [-], guarded into (0, 1)."""
    q = rf.efficiency_flow(params["flow"], scales, speed, mass_flow)
    phi, ma, _ = rf.guarded_phi(params["flow"], scales, speed, q)
    a1, a2, a3 = eff_coefficients(params["eff"], ma)
    return soft_unit((a1 * phi + a2) * phi + a3)


# ---- efficiency fit ------------------------------------------------------------------------------------
def eff_to_physical(z: dict, ctx: dict) -> dict:
    """gamma_i = gamma_min + (gamma_max - gamma_min) sigmoid(u_i); alpha_i, beta_i unconstrained."""
    lo, hi = ctx["gamma_min"], ctx["gamma_max"]
    return {k: jnp.stack([z[k][0], z[k][1], lo + (hi - lo) * jax.nn.sigmoid(z[k][2])]) for k in EFF_KEYS}


def eff_internal_from_physical(eff: dict, ctx: dict) -> dict:
    out = {}
    for k in EFF_KEYS:
        a = np.asarray(eff[k], float)
        q = (a[2] - ctx["gamma_min"]) / (ctx["gamma_max"] - ctx["gamma_min"])
        q = min(max(q, 1e-6), 1.0 - 1e-6)
        out[k] = jnp.asarray([a[0], a[1], np.log(q) - np.log1p(-q)])
    return out


def eff_residual(z, data):
    params = {"flow": data["flow"], "eff": eff_to_physical(z, data["ctx"])}
    pred = jax.vmap(efficiency, in_axes=(None, None, 0, 0))(params, data["scales"], data["speed"],
                                                           data["mass_flow"])
    return pred - data["efficiency"]


def eff_context(lines: gb.LineTable, mach_extrap: float) -> dict:
    ma_ext = gb.mach_extrap(lines.mach, mach_extrap)
    return {"gamma_min": float(-NEG_POLE_FACTOR / ma_ext), "gamma_max": float((1.0 - 2.0 * DEN_FLOOR) / ma_ext)}


def initial_eff(m: CompressorMap, scales) -> dict:
    """Linear least squares with gamma_i = 0: eta = sum_i (alpha_i + beta_i M) Phi^(2-i)."""
    g = gb.point_groups(m, scales)
    ok = np.asarray(m.efficiency) > 0
    phi, ma, eta = g["phi"][ok], g["mach"][ok], np.asarray(m.efficiency, float)[ok]
    cols = []
    for p in (2, 1, 0):
        cols += [phi**p, ma * phi**p]
    sol = np.linalg.lstsq(np.column_stack(cols), eta, rcond=None)[0]
    return {k: np.array([sol[2 * i], sol[2 * i + 1], 0.0]) for i, k in enumerate(EFF_KEYS)}


@dataclass(frozen=True)
class JensenKristensen(rfit.RationalFlowFamily, AbstractCompressorFamily):
    """Jensen & Kristensen (see module docstring). Options as :class:`jturbo.compressor.canova.Canova`."""

    name = "jensen_kristensen"
    directions = ("I", "II")
    predicts_efficiency = True
    description = ("Jensen & Kristensen (spec 2.3, Moraal M23-M31): Psi = (k1 + k2 Phi)/(k3 - Phi), k_i linear "
                   "in M; eta = a1 Phi^2 + a2 Phi + a3, a_i = (a_i1 + a_i2 M)/(a_i3 - M); joint fit")

    fit_margin: float = 0.015
    mach_extrap: float = 1.25
    max_steps: int = 300

    def init_params(self, m: CompressorMap, scales: sc.Scales) -> dict:
        flow, _ = self.initial_flow_params(m, scales)
        eff = initial_eff(m, scales) if m.efficiency is not None else {k: np.zeros(3) for k in EFF_KEYS}
        return {"flow": _np_tree(flow), "eff": _np_tree(eff)}

    def efficiency(self, params, scales, speed, mass_flow):
        return efficiency(params, scales, speed, mass_flow)

    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
        direction, max_steps, scales, nominal, flow_fit, lines = self.fit_flow_stage(m, direction, options)
        ctx = eff_context(lines, self.mach_extrap)
        params = {"flow": flow_fit.params, "eff": {k: np.zeros(3) for k in EFF_KEYS}}
        std = {"flow": flow_fit.std, "eff": {k: np.zeros(3) for k in EFF_KEYS}}
        results = {"flow": flow_fit.result}
        notes = []
        has_eff = m.efficiency is not None and np.any(np.asarray(m.efficiency) > 0)
        if has_eff:
            pts = gb.padded_points(m)
            z0 = eff_internal_from_physical(initial_eff(m, scales), ctx)
            data = {"ctx": {k: jnp.asarray(v) for k, v in ctx.items()},
                    "flow": jax.tree_util.tree_map(jnp.asarray, flow_fit.params), "scales": scales,
                    "speed": pts["speed"], "mass_flow": pts["mass_flow"], "efficiency": pts["efficiency"]}
            eff_fit = gb.solve(eff_residual, eff_to_physical, z0, data, pts["eff_weight"], max_steps=max_steps,
                               **options)
            params["eff"], std["eff"] = eff_fit.params, eff_fit.std
            results["efficiency"] = eff_fit.result
        else:
            notes.append(f"{self.name}: the map has no efficiency data; this fit predicts no efficiency")
        fit = CompressorFit(self, {"flow": _np_tree(params["flow"]), "eff": _np_tree(params["eff"])}, scales,
                            direction, results, nominal, map_name=m.meta.name,
                            param_std={"flow": _np_tree(std["flow"]), "eff": _np_tree(std["eff"])},
                            efficiency_fitted=bool(has_eff))
        if nominal:
            fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
        fit.notes.extend(notes)
        fit.notes.extend(rfit.pole_notes(fit.params["flow"], scales, lines,
                                         gb.mach_extrap(lines.mach, self.mach_extrap), self.name))
        if not fit.converged:
            stages = [k for k, r in results.items() if not bool(np.all(r.converged))]
            fit.notes.append(f"{self.name}: the fit did NOT converge (stage(s): {', '.join(stages)})")
        return fit


def _np_tree(tree):
    return jax.tree_util.tree_map(lambda a: np.asarray(a, float), tree)
