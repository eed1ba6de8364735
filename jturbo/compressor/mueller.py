"""Mueller's quadratic head model (Moraal & Kolmanovsky M32–M33; spec 02 §2.4), Model II only.

Mueller models the head parameter as quadratic in the flow coefficient, ``Psi = A + B Phi + C Phi²``
(M32), and — instead of fitting A, B, C independently in U_c — ties the quadratic to the curve joining
the tops of the speed lines, ``W_c,top``, which is quadratic in the tip speed U_c (M33; the printed
equation is not legible in our copy, spec 02 §2.4). Our documented parametrisation honours that
description:

    Psi = A + B Phi + C Phi²,   B = -2 C Phi_top        (the vertex — top — of each line is at Phi_top)
    W_top(Ma)   = w1 Ma + w2 Ma²            (corrected flow at the top of the line, quadratic in U_c ∝ Ma,
                                             through the origin: no flow at zero speed)
    Phi_top     = Phi(W_top)                (spec (2.38) at the line's speed)
    A(Ma)       = exp(h0 + h1 Ma + h2 Ma²)  (zero-flow head > 0), with the build-up A U_c² rising in speed
    C(Ma)       = -exp(c0 + c1 Ma + c2 Ma²) (< 0: every line is concave and falls right of its top)

(Moraal's "maximum mass flow" W_c,top is read as in the same paper's ZSLM section, where "the curve
connecting the maximum mass flows on each speedline" is the zero-slope line: the top of the line.)
The zero-flow pressure build-up ``A U_c² ∝ Ma² exp(h(Ma))`` rises with speed iff
``p(Ma) = 2 + h1 Ma + 2 h2 Ma² > 0``; the fit keeps p > 0 on the whole range [0, Ma_ext] (Ma_ext =
``mach_extrap`` x top mapped Ma), so extrapolated speed lines do not cross at zero flow (spec 02 §2.8
item 4), by a transform: with t = Ma/Ma_ext, p is written in Bernstein form
``2 (1-t)² + 2 b1 t (1-t) + b2 t²`` with b1 = softplus(u1), b2 = softplus(u2) > 0 (a sufficient condition),
i.e. ``h1 = 2 (b1 - 2)/Ma_ext``, ``h2 = (b2 - 2 - h1 Ma_ext)/(2 Ma_ext²)``.
With ``Phi U_c = G m`` (``G = R T_ref/(pi r_c² p_ref)``) the pressure ratio is evaluated as

    Pi = (1 + [A U_c² + C G² (m² - 2 W_top m)] / (2 cp T_ref))^(k/(k-1))

which has no division by the speed: at zero speed ``Pi = (1 + C(0) G² m²/(2 cp T_ref))^(k/(k-1))``, a
restriction-like pressure loss that vanishes at zero flow (spec 02 §2.8 items 1, 7). The bracket is floored
smoothly at ``PR_FLOOR`` as in :mod:`jturbo.compressor.rational_flow` (bounded and C² for every flow).
A speed line is valid (:meth:`Mueller.flow_limits`) from zero flow to its zero-head flow (Pi = 1)
``W_top + sqrt(W_top² + A U_c²/(-C G²))``.

Non-invertibility (Model I): solving the parabola for the flow needs the sign of a square root — left or
right of the top of the line — which a dynamic simulation cannot determine robustly (Moraal: "more than
likely unacceptable"); :meth:`Mueller.mass_flow` raises :class:`~jturbo.compressor.base.FamilyError`.

Efficiency (our choice, not Mueller's: the sources give none): a peak island per speed line,

    eta = eta_pk(Ma) - d(Ma) (Phi - Phi_pk(Ma))²,   eta_pk = sigmoid(e0 + e1 Ma + e2 Ma²),
    d = exp(d0 + d1 Ma + d2 Ma²),   Phi_pk = q0 + q1 Ma

guarded into (0, 1) by :func:`jturbo.guards.soft_unit`; it falls smoothly away from the peak
on every line (spec 02 §2.8 item 5).

Parameters: ``{"flow": {"w": [w1, w2] (flow unit), "h": [h0, h1, h2], "c": [c0, c1, c2]},
"eff": {"e": [e0, e1, e2], "d": [d0, d1, d2], "q": [q0, q1]}}``.
Fit: joint least squares of the relative pressure-ratio error on all points, then of the efficiency error.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import _greybox as gb
from jturbo.compressor import rational_flow as rf
from jturbo.compressor import scales as sc
from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit, FamilyError, normalise_direction
from jturbo.guards import soft_floor, soft_unit
from jturbo.maps import CompressorMap

NOT_INVERTIBLE = (
    "family 'mueller' has no Model I (flow from pressure ratio): each speed line is a parabola in the flow, "
    "so the flow at a given pressure ratio has two solutions, left and right of the top of the line; choosing "
    "the sign of the square root is not robust in a dynamic simulation (Moraal & Kolmanovsky on Mueller's "
    "model). Use Model II, or a family with a closed-form inverse (canova, jensen_kristensen)"
)


def flow_parameter_scale(scales):
    """G = R T_ref / (pi r_c² p_ref), so that Phi U_c = G m (spec (2.38) times U_c = pi N r_c / 30)."""
    return scales.R * scales.T_ref_K / (jnp.pi * scales.radius_m**2 * scales.p_ref_Pa)


def line_coefficients(flow: dict, ma):
    """(W_top [flow unit], A, C) of the speed line at Mach number ``ma``."""
    w_top = flow["w"][0] * ma + flow["w"][1] * ma**2
    a = jnp.exp(flow["h"][0] + ma * (flow["h"][1] + ma * flow["h"][2]))
    c = -jnp.exp(flow["c"][0] + ma * (flow["c"][1] + ma * flow["c"][2]))
    return w_top, a, c


def pressure_ratio(flow: dict, scales, speed, mass_flow):
    """Model II pressure ratio (see module docstring) at corrected speed and flow [map units]."""
    ma = sc.mach(scales, speed)
    u = sc.tip_speed(scales, speed)
    w_top, a, c = line_coefficients(flow, ma)
    g = flow_parameter_scale(scales)
    x = (scales.k - 1.0) / scales.k
    work = a * u**2 + c * g**2 * (mass_flow - 2.0 * w_top) * mass_flow
    base = soft_floor(1.0 + work / (2.0 * scales.cp * scales.T_ref_K), rf.PR_FLOOR**x, rf.BASE_WINDOW)
    return base ** (1.0 / x)


def flow_limits(flow: dict, scales, speed):
    """(0, zero-head flow) of the speed line [map units]."""
    ma = sc.mach(scales, speed)
    u = sc.tip_speed(scales, speed)
    w_top, a, c = line_coefficients(flow, ma)
    g = flow_parameter_scale(scales)
    hi = w_top + jnp.sqrt(w_top**2 + a * u**2 / (-c * g**2))
    hi = jnp.maximum(hi, 0.0)
    return jnp.zeros_like(hi), hi


def efficiency(params: dict, scales, speed, mass_flow):
    """eta = eta_pk - d (Phi - Phi_pk)² (our documented choice), guarded into (0, 1)."""
    s = rf.safe_speed(speed)
    ma = sc.mach(scales, s)
    phi = sc.flow_coefficient(scales, s, mass_flow)
    e = params["eff"]
    peak = jax.nn.sigmoid(e["e"][0] + ma * (e["e"][1] + ma * e["e"][2]))
    d = jnp.exp(e["d"][0] + ma * (e["d"][1] + ma * e["d"][2]))
    phi_pk = e["q"][0] + e["q"][1] * ma
    return soft_unit(peak - d * (phi - phi_pk) ** 2)


# ---- fitting ---------------------------------------------------------------------------------------------
def _identity(z, ctx):
    return z


def flow_to_physical(z, ctx):
    """h1, h2 from the Bernstein coefficients b1 = softplus(u1), b2 = softplus(u2) (module docstring)."""
    L = ctx["ma_ext"]
    b1, b2 = jnp.logaddexp(z["h"][1], 0.0), jnp.logaddexp(z["h"][2], 0.0)
    h1 = 2.0 * (b1 - 2.0) / L
    h2 = (b2 - 2.0 - h1 * L) / (2.0 * L**2)
    return {"w": z["w"], "h": jnp.stack([z["h"][0], h1, h2]), "c": z["c"]}


def _bernstein(h, L):
    """(b1, b2) of p(Ma) = 2 + h1 Ma + 2 h2 Ma² on t = Ma/L."""
    return 2.0 + h[1] * L / 2.0, 2.0 + h[1] * L + 2.0 * h[2] * L**2


def flow_internal(flow, ctx):
    h = np.asarray(flow["h"], float)
    b1, b2 = _bernstein(h, ctx["ma_ext"])
    inv = [t + np.log(-np.expm1(-t)) for t in (max(b1, 1e-3), max(b2, 1e-3))]
    return {"w": jnp.asarray(flow["w"], float), "h": jnp.asarray([h[0], inv[0], inv[1]]),
            "c": jnp.asarray(flow["c"], float)}


def flow_residual(z, data):
    flow = flow_to_physical(z, data["ctx"])
    pred = jax.vmap(pressure_ratio, in_axes=(None, None, 0, 0))(flow, data["scales"], data["speed"],
                                                               data["mass_flow"])
    return pred / data["pressure_ratio"] - 1.0


def eff_residual(z, data):
    params = {"flow": data["flow"], "eff": z}
    pred = jax.vmap(efficiency, in_axes=(None, None, 0, 0))(params, data["scales"], data["speed"],
                                                           data["mass_flow"])
    return pred - data["efficiency"]


def _poly(x, y, deg, intercept=True):
    """Least-squares polynomial coefficients (ascending) of degree <= deg (fewer points: lower degree)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    powers = list(range(0 if intercept else 1, deg + 1))
    n_use = min(len(powers), x.size)
    cols = np.column_stack([x**p for p in powers[:n_use]])
    c = np.linalg.lstsq(cols, y, rcond=None)[0]
    out = np.zeros(len(powers))
    out[:n_use] = c
    return out


def _vertex_of_line(phi, val, fallback_curv):
    """(vertex position, vertex value, curvature < 0) of a concave quadratic fit of val(phi) on one line."""
    if phi.size >= 3:
        c2, c1, c0 = np.polyfit(phi, val, 2)
        span = phi.max() - phi.min()
        if c2 < 0:
            v = -c1 / (2 * c2)
            if phi.min() - 2 * span <= v <= phi.max() + 2 * span:
                return v, c0 - c1**2 / (4 * c2), c2
    i = int(np.argmax(val))
    return phi[i], val[i], fallback_curv


_pressure_ratio_batch = jax.jit(jax.vmap(pressure_ratio, in_axes=(None, None, 0, 0)))


def initial_flow(m: CompressorMap, scales, lines: gb.LineTable, ma_ext: float) -> dict:
    """Initial flow parameters: per line, the vertex at the line's highest head (Phi_top, Psi_top) and the
    least-squares curvature C <= 0 of ``Psi - Psi_top = C (Phi - Phi_top)²`` (closed form); then
    W_top, log A (A = Psi_top + C Phi_top², floored at 5 % of Psi_top) and log(-C) regressed on Ma.
    If the result puts a mapped point below Pi = 0.5 (where the floor would flatten the residual), the
    curvature is reduced tenfold until none is."""
    g = gb.point_groups(m, scales)
    tops, heads, curvs = [], [], []
    for j, idx in enumerate(lines.index):
        phi, psi = g["phi"][idx], g["psi"][idx]
        k = int(np.argmax(psi))
        d = (phi - phi[k]) ** 2
        r = psi - psi[k]
        span = max(phi.max() - phi.min(), 1e-3 * max(phi.max(), 1e-12))
        c = float(np.sum(d * r) / np.sum(d)) if np.sum(d) > 0 else 0.0
        c = min(c, -1e-3 * max(psi[k], 1e-3) / span**2)
        tops.append(float(gb.np_mass_flow_from_phi(scales, lines.speed[j], phi[k])))
        heads.append(max(psi[k] + c * phi[k] ** 2, 0.05 * max(psi[k], 1e-3)))
        curvs.append(c)
    ma = lines.mach
    h = _poly(ma, np.log(heads), 2)
    b1, b2 = _bernstein(h, ma_ext)
    if b1 <= 0.05 or b2 <= 0.05:  # outside the admissible region: start from a constant zero-flow head
        h = np.array([float(np.mean(np.log(heads))), 0.0, 0.0])
    flow = {"w": _poly(ma, tops, 2, intercept=False), "h": h, "c": _poly(ma, np.log(-np.asarray(curvs)), 2)}
    pts = gb.padded_points(m)
    for _ in range(8):
        pr = np.asarray(_pressure_ratio_batch(jax.tree_util.tree_map(jnp.asarray, flow), scales, pts["speed"],
                                              pts["mass_flow"]))[: m.n_points]
        if np.all(pr > 0.5):
            break
        flow["c"] = flow["c"] - np.array([np.log(10.0), 0.0, 0.0])
    return flow


def initial_eff(m: CompressorMap, scales, lines: gb.LineTable) -> dict:
    g = gb.point_groups(m, scales)
    eta_all = np.asarray(m.efficiency, float)
    peaks, where, curvs, mas = [], [], [], []
    for j, idx in enumerate(lines.index):
        idx = idx[eta_all[idx] > 0]
        if idx.size < 2:
            continue
        phi, eta = g["phi"][idx], eta_all[idx]
        span = max(phi.max() - phi.min(), 1e-3 * phi.max())
        v, top, c2 = _vertex_of_line(phi, eta, -0.2 / (0.5 * span) ** 2)
        peaks.append(min(max(top, 0.05), 0.95))
        where.append(v)
        curvs.append(-c2)
        mas.append(lines.mach[j])
    mas = np.asarray(mas)
    peaks = np.asarray(peaks)
    return {"e": _poly(mas, np.log(peaks) - np.log1p(-peaks), 2), "d": _poly(mas, np.log(curvs), 2),
            "q": _poly(mas, where, 1)}


@dataclass(frozen=True)
class Mueller(AbstractCompressorFamily):
    """Mueller's quadratic head model tied to the line-top flow (see module docstring); Model II only.

    Options: ``mach_extrap`` (the zero-flow build-up rises with speed for Ma in [0, mach_extrap x top
    mapped Ma]) and ``max_steps``.
    """

    name = "mueller"
    directions = ("II",)
    predicts_efficiency = True
    description = ("Mueller (spec 2.4, Moraal M32-M33): Psi quadratic in Phi through the line top, top flow "
                   "quadratic in U_c; Model II only (not invertible); efficiency: peak-island quadratic (our choice)")

    mach_extrap: float = 1.25
    max_steps: int = 300

    def context(self, lines: gb.LineTable) -> dict:
        return {"ma_ext": float(gb.mach_extrap(lines.mach, self.mach_extrap))}

    def init_params(self, m: CompressorMap, scales: sc.Scales) -> dict:
        lines = gb.line_table(m, scales)
        eff = initial_eff(m, scales, lines) if m.efficiency is not None else _default_eff()
        return {"flow": initial_flow(m, scales, lines, self.context(lines)["ma_ext"]), "eff": eff}

    def pressure_ratio(self, params, scales, speed, mass_flow):
        return pressure_ratio(params["flow"], scales, speed, mass_flow)

    def mass_flow(self, params, scales, speed, pressure_ratio):
        raise FamilyError(NOT_INVERTIBLE)

    def efficiency(self, params, scales, speed, mass_flow):
        return efficiency(params, scales, speed, mass_flow)

    def flow_limits(self, params, scales, speed):
        return flow_limits(params["flow"], scales, speed)

    def check_direction(self, direction: str) -> str:
        if normalise_direction(direction) == "I":
            raise FamilyError(NOT_INVERTIBLE)
        return super().check_direction(direction)

    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
        direction = self.check_direction(direction)
        max_steps = int(options.pop("max_steps", self.max_steps))
        scales, nominal = sc.scales_for(m)
        p0 = self.init_params(m, scales)
        ctx = self.context(gb.line_table(m, scales))
        pts = gb.padded_points(m)
        data = {"ctx": ctx, "scales": scales, "speed": pts["speed"], "mass_flow": pts["mass_flow"],
                "pressure_ratio": pts["pressure_ratio"]}
        z0 = flow_internal(p0["flow"], ctx)
        flow_fit = gb.solve(flow_residual, flow_to_physical, z0, data, pts["weight"], max_steps=max_steps,
                            **options)
        params = {"flow": flow_fit.params, "eff": p0["eff"]}
        std = {"flow": flow_fit.std, "eff": jax.tree_util.tree_map(np.zeros_like, p0["eff"])}
        results = {"flow": flow_fit.result}
        has_eff = m.efficiency is not None and np.any(np.asarray(m.efficiency) > 0)
        notes = []
        if has_eff:
            data_e = {"ctx": {}, "flow": jax.tree_util.tree_map(jnp.asarray, flow_fit.params), "scales": scales,
                      "speed": pts["speed"], "mass_flow": pts["mass_flow"], "efficiency": pts["efficiency"]}
            eff_fit = gb.solve(eff_residual, _identity, jax.tree_util.tree_map(jnp.asarray, p0["eff"]), data_e,
                               pts["eff_weight"], max_steps=max_steps, **options)
            params["eff"], std["eff"] = eff_fit.params, eff_fit.std
            results["efficiency"] = eff_fit.result
        else:
            notes.append("mueller: the map has no efficiency data; this fit predicts no efficiency")
        tree = lambda t: jax.tree_util.tree_map(lambda a: np.asarray(a, float), t)  # noqa: E731
        fit = CompressorFit(self, {"flow": tree(params["flow"]), "eff": tree(params["eff"])}, scales, direction,
                            results, nominal, map_name=m.meta.name,
                            param_std={"flow": tree(std["flow"]), "eff": tree(std["eff"])},
                            efficiency_fitted=bool(has_eff))
        if nominal:
            fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
        fit.notes.extend(notes)
        fit.notes.append("mueller: Model II only (the parabola's inverse needs the sign of a square root)")
        if not fit.converged:
            stages = [k for k, r in results.items() if not bool(np.all(r.converged))]
            fit.notes.append(f"mueller: the fit did NOT converge (stage(s): {', '.join(stages)})")
        return fit


def _default_eff() -> dict:
    return {"e": np.zeros(3), "d": np.zeros(3), "q": np.zeros(2)}
