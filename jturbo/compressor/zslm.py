"""Zero Slope Line Method (registry ``zslm``; Moraal & Kolmanovsky M34–M37, spec 02 §2.5).

Model I: the flow as a function of pressure ratio and speed. Moraal's printed equations are illegible in
our copy; this is the form we chose to honour every point of the description (spec 02 §2.5), in the
reduced variables of :mod:`jturbo.compressor.reduced` (n = Ma, q = m_corr / W_ref,
h = Pi^((k-1)/k) - 1):

Zero slope line (M34) — the tops of the speed lines, quadratics in speed without constant term::

    q_top(n) = a1 n + a2 n^2,        h_top(n) = b1 n + b2 n^2,         a_i, b_i > 0        (Z1)

(the quadratic of M34 is applied to the isentropic head h = r^((k-1)/k) - 1 rather than to r itself, and
has no constant term, so that r_top = 1 at standstill and rises monotonically with speed: spec 02 §2.8
items 1 and 4; positive coefficients keep q_top and h_top increasing). With the normalised head drop
below the top ``s = (h_top - h) / h_top`` (s = 0 on the ZSL, s = 1 at Pi = 1):

Right of the ZSL (Pi < Pi_top, s >= 0, towards choke), an exponential (M35)::

    q = q_top + D(n) (1 - exp(-alpha(n) s))                                               (Z2)

Left of the ZSL (Pi > Pi_top, s < 0, towards surge), the linear extension (M36)::

    q = q_top + D(n) alpha(n) s                                                            (Z3)

with the choke-side width ``D(n) = exp(d0 + d1 n)`` (q_top + D is the flow the exponential approaches as
the pressure ratio falls: the ZSLM choke flow) and the rate (M37) ``alpha(n) = exp(g0 + g1 n)`` (option
``alpha="speed"``, the default; why: docs/notes/compressor_families.md) or ``alpha(n) = exp(g0)``
(``alpha="constant"``; g1 is then held at 0). (Z2) and (Z3) have
the same value and slope dq/ds = D alpha at s = 0: the line is C¹ at the ZSL, bounded, and strictly
monotone — so a ZSLM speed line has no positive-slope segment: measured points left of the true top of a
line are fitted by the linear extension only approximately (Moraal: the method needs monotone lines).
A guard ``h_top + 1e-12`` in s keeps (Z2)/(Z3) finite at standstill.

Model II (pressure ratio from flow) is the exact inverse, defined for every flow::

    s = (q - q_top) / (D alpha)                      q <= q_top
    s = -ln(1 - (q - q_top) / D) / alpha             q_top < q <= q_1,  q_1 = q_top + D (1 - e^-alpha)
    Pi = (1 + h_top (1 - s))^(k/(k-1))

and, beyond the flow q_1 where the line reaches Pi = 1, the bounded C¹ continuation
``Pi = exp(-c (q - q_1))`` (c = -dPi/dq at q_1): ZSLM describes compression only; this restriction-like
tail is our addition, so that Model II is finite and monotone everywhere. ``flow_limits`` returns
(0, q_1 W_ref): the speed line ends at Pi = 1.

Efficiency: the Euler-work model of :mod:`jturbo.compressor.euler_work` (Moraal gives ZSLM no efficiency
model), with the head of the Model II inverse at the flow.

Fit: the relative error of the direction's predicted variable (Model I: flow, the native direction;
Model II: pressure ratio) by Levenberg–Marquardt, then the efficiency. Unused parameters (g1 with
``alpha="constant"``) are held by a prior row; a weak ridge prior keeps J^T J regular where a positive
coefficient runs to its bound. Maps are padded to a common size, so all maps share one compiled fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jturbo.compressor import euler_work
from jturbo.compressor._fitutil import (HOLD_WEIGHT, WEAK_PRIOR_WEIGHT, bucket, pad_points, point_mask, prior_rows,
                                       with_data_dof)
from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit, FamilyError, map_has_efficiency
from jturbo.compressor.lines import choke_points, zero_slope_points
from jturbo.compressor.reduced import (head_from_pressure_ratio, mass_flow_from_reduced, reduced_flow,
                                       reduced_speed)
from jturbo.compressor.scales import Scales, scales_for
from jturbo.maps import CompressorMap

ALPHA_FORMS = ("constant", "speed")
_H_GUARD = 1e-12


def line_shape(fp: dict, n):
    """(q_top, h_top, D, alpha) at reduced speed n, equations (Z1)–(Z3)."""
    a, b = fp["zsl_flow"], fp["zsl_head"]
    q_top = a[0] * n + a[1] * n**2
    h_top = b[0] * n + b[1] * n**2
    d = fp["choke_width"]
    g = fp["rate"]
    return q_top, h_top, jnp.exp(d[0] + d[1] * n), jnp.exp(g[0] + g[1] * n)


def mass_flow_reduced(fp: dict, scales: Scales, n, pressure_ratio):
    """Model I, (Z2)/(Z3): q(n, Pi)."""
    q_top, h_top, width, alpha = line_shape(fp, n)
    h = head_from_pressure_ratio(scales, pressure_ratio)
    s = (h_top - h) / (h_top + _H_GUARD)
    s_pos = jnp.maximum(s, 0.0)
    right = q_top + width * (-jnp.expm1(-alpha * s_pos))
    left = q_top + width * alpha * s
    return jnp.where(s >= 0.0, right, left)


def unit_flow(fp: dict, n):
    """q_1(n): the flow at which the speed line reaches Pi = 1 (s = 1)."""
    q_top, _, width, alpha = line_shape(fp, n)
    return q_top + width * (-jnp.expm1(-alpha))


def pressure_ratio_reduced(fp: dict, scales: Scales, n, q):
    """Model II, the inverse of (Z2)/(Z3) plus the Pi < 1 continuation beyond q_1."""
    q_top, h_top, width, alpha = line_shape(fp, n)
    e = 1.0 / ((scales.k - 1.0) / scales.k)  # k / (k - 1)
    q_1 = q_top + width * (-jnp.expm1(-alpha))
    arg = jnp.clip(1.0 - (q - q_top) / width, jnp.exp(-alpha), 1.0)  # in [e^-alpha, 1] on q_top..q_1
    s_right = -jnp.log(arg) / alpha
    s_left = (q - q_top) / (width * alpha)
    s = jnp.where(q <= q_top, s_left, s_right)
    pi = (1.0 + h_top * (1.0 - s)) ** e
    # beyond q_1: Pi = exp(-c (q - q_1)), c = -dPi/dq at q_1 = e h_top / (alpha D e^-alpha)
    c = e * h_top / (alpha * width * jnp.exp(-alpha))
    tail = jnp.exp(-c * jnp.maximum(q - q_1, 0.0))
    return jnp.where(q <= q_1, pi, tail)


@dataclass(frozen=True)
class ZSLM(AbstractCompressorFamily):
    """Zero Slope Line Method (module docstring).

    Options:
        alpha: ``"speed"`` (default) or ``"constant"``: the exponential rate alpha(n) of (Z2).
        eta_floor: constant efficiency of the extended regions (default 0.2).
    """

    alpha: str = "speed"
    eta_floor: float = euler_work.DEFAULT_FLOOR

    name: ClassVar[str] = "zslm"
    default_direction: ClassVar[str] = "I"
    relative_cost: ClassVar[float] = 1.5
    directions: ClassVar[tuple[str, ...]] = ("I", "II")
    predicts_efficiency: ClassVar[bool] = True
    description: ClassVar[str] = ("Zero Slope Line Method (Moraal M34-M37): exponential speed lines right of a "
                                  "quadratic zero-slope line, linear extension left of it; Model I, exact "
                                  "Model II inverse; Euler-work efficiency")

    def __post_init__(self):
        if self.alpha not in ALPHA_FORMS:
            raise FamilyError(f"zslm: alpha must be one of {', '.join(ALPHA_FORMS)}, not {self.alpha!r}")
        if not 0.0 < float(self.eta_floor) < 1.0:
            raise FamilyError(f"zslm: eta_floor must lie in (0, 1), not {self.eta_floor!r}")

    def mass_flow(self, params, scales, speed, pressure_ratio):
        n = reduced_speed(scales, speed)
        return mass_flow_from_reduced(scales, mass_flow_reduced(params["flow"], scales, n, pressure_ratio))

    def pressure_ratio(self, params, scales, speed, mass_flow):
        n = reduced_speed(scales, speed)
        return pressure_ratio_reduced(params["flow"], scales, n, reduced_flow(scales, mass_flow))

    def efficiency(self, params, scales, speed, mass_flow):
        n = reduced_speed(scales, speed)
        q = reduced_flow(scales, mass_flow)
        h = head_from_pressure_ratio(scales, pressure_ratio_reduced(params["flow"], scales, n, q))
        return euler_work.euler_efficiency(params["eff"], scales, n, q, h, self.eta_floor)

    def flow_limits(self, params, scales, speed):
        """(0, q_1 W_ref): from zero flow to the flow where the speed line reaches Pi = 1."""
        n = reduced_speed(scales, speed)
        return jnp.zeros_like(speed), mass_flow_from_reduced(scales, unit_flow(params["flow"], n))

    def transforms(self, params):
        from jturbo.fitting import Identity, Positive

        flow = {"zsl_flow": Positive(), "zsl_head": Positive(), "choke_width": Identity(), "rate": Identity()}
        return {"flow": flow, "eff": euler_work.transforms()}

    def init_params(self, m: CompressorMap, scales: Scales) -> dict:
        """ZSL quadratics through the lines' tops, widths and rates from their last points (linear LS)."""
        zs, ch = zero_slope_points(m), choke_points(m)
        n = np.asarray(reduced_speed(scales, zs.speed))
        q_top = np.asarray(reduced_flow(scales, zs.mass_flow))
        h_top = np.maximum(np.asarray(head_from_pressure_ratio(scales, zs.pressure_ratio)), 1e-6)
        q_last = np.asarray(reduced_flow(scales, ch.mass_flow))
        h_last = np.asarray(head_from_pressure_ratio(scales, ch.pressure_ratio))

        def nonneg_quadratic(y):
            """Least squares y ~ c1 n + c2 n^2 with c1, c2 > 0 (one-term fit when the pair is not positive)."""
            a = np.column_stack([n, n**2])
            coef, *_ = np.linalg.lstsq(a, y, rcond=None)
            if np.all(coef > 0):
                return coef
            scale = max(float(np.max(np.abs(y))), 1e-12)
            fits = [max(float(np.sum(y * col) / np.sum(col * col)), 1e-3 * scale / float(np.max(col)))
                    for col in (n, n**2)]
            errs = [float(np.sum((y - c * col) ** 2)) for c, col in zip(fits, (n, n**2))]
            best = int(np.argmin(errs))
            out = np.array([fits[0], 1e-3 * fits[0]]) if best == 0 else np.array([1e-3 * fits[1], fits[1]])
            return out

        a = nonneg_quadratic(q_top)
        b = nonneg_quadratic(h_top)
        width = np.maximum(1.3 * (q_last - q_top), 0.05 * q_last)
        if np.unique(n).shape[0] >= 2:
            d1, d0 = np.polyfit(n, np.log(width), 1)
        else:
            d1, d0 = 0.0, float(np.log(width[0]))
        s_last = np.clip((h_top - h_last) / h_top, 0.05, None)
        alpha0 = float(np.median(np.log(1.0 / (1.0 - 1.0 / 1.3)) / s_last))
        flow = {"zsl_flow": jnp.asarray(a), "zsl_head": jnp.asarray(b), "choke_width": jnp.array([d0, d1]),
                "rate": jnp.array([np.log(alpha0), 0.0])}
        return {"flow": flow, "eff": euler_work.init_params(m, scales)}

    def fit_procedure(self, m: CompressorMap, direction: str = "I", *, max_steps: int = 400, **lsq_options) -> CompressorFit:
        """Least squares of the relative error of the direction's output, then the efficiency."""
        from jturbo.fitting import SolverOptions, least_squares

        direction = self.check_direction(direction)
        scales, nominal = scales_for(m)
        p0 = self.init_params(m, scales)
        tr = self.transforms(None)
        size = bucket(m.n_points)
        npt = m.n_points
        pad = pad_points
        data = {"scales": scales,
                "n": jnp.asarray(pad(reduced_speed(scales, np.asarray(m.speed, float)), size)),
                "q": jnp.asarray(pad(reduced_flow(scales, np.asarray(m.mass_flow, float)), size)),
                "pi": jnp.asarray(pad(np.asarray(m.pressure_ratio, float), size))}
        prior_w = {k: np.full(np.shape(v), WEAK_PRIOR_WEIGHT) for k, v in p0["flow"].items()}
        if self.alpha == "constant":
            prior_w["rate"] = np.array([WEAK_PRIOR_WEIGHT, HOLD_WEIGHT])
        centre, w_prior = prior_rows(p0["flow"], prior_w)
        data["prior"] = jnp.asarray(centre)
        residual = _residual_i if direction == "I" else _residual_ii
        res = least_squares(residual, p0["flow"], data, weights=np.concatenate([point_mask(npt, size), w_prior]),
                            transform=tr["flow"], options=SolverOptions.from_keywords(max_steps=max_steps, **lsq_options))
        res = with_data_dof(res, npt, 1 if self.alpha == "constant" else 0)
        flow = jax.tree_util.tree_map(jnp.asarray, res.params)
        params = {"flow": flow, "eff": p0["eff"]}
        results = {"flow": res}
        eff_fitted = map_has_efficiency(m)
        if eff_fitted:
            pi_model = _pi_points(flow, scales, data["n"], data["q"])
            h_model = np.asarray(head_from_pressure_ratio(scales, pi_model))[:npt]
            res_e = euler_work.fit_efficiency(m, scales, h_model, self.eta_floor, max_steps=max_steps,
                                              **lsq_options)
            params["eff"] = jax.tree_util.tree_map(jnp.asarray, res_e.params)
            results["efficiency"] = res_e
        fit = CompressorFit(self, params, scales, direction, results, nominal, map_name=m.meta.name,
                            efficiency_fitted=eff_fitted)
        if nominal:
            fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
        fit.notes.append("ZSLM speed lines are monotone: measured positive-slope (surge-side) segments are "
                         "represented by the linear extension only")
        if direction == "II":
            fit.notes.append("Model II is the exact inverse of the Model I ZSLM; beyond Pi = 1 a bounded "
                             "exponential tail (not part of ZSLM)")
        return fit


_pi_points = jax.jit(jax.vmap(pressure_ratio_reduced, in_axes=(None, None, 0, 0)))


def _residual_i(flow_params, data):
    """[q_model(n, Pi) / q - 1, prior rows] (Model I)."""
    pred = jax.vmap(mass_flow_reduced, in_axes=(None, None, 0, 0))(flow_params, data["scales"], data["n"],
                                                                    data["pi"])
    flat, _ = ravel_pytree(flow_params)
    return jnp.concatenate([pred / data["q"] - 1.0, flat - data["prior"]])


def _residual_ii(flow_params, data):
    """[Pi_model(n, q) / Pi - 1, prior rows] (Model II)."""
    pred = jax.vmap(pressure_ratio_reduced, in_axes=(None, None, 0, 0))(flow_params, data["scales"], data["n"],
                                                                         data["q"])
    flat, _ = ravel_pytree(flow_params)
    return jnp.concatenate([pred / data["pi"] - 1.0, flat - data["prior"]])
