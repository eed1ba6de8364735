"""Surge- and choke-capable ellipse family (registry ``ellipse``; spec 02 §2.7, thesis §1.4.3–1.4.5).

After the published descriptions of Leufvén & Eriksson (Control Engineering Practice 2013, "A surge
and choke capable compressor flow model — validation and extrapolation capability") and Llamas &
Eriksson's parameterisation papers; written from the equations' description, no code copied. Variables
are the reduced ones of :mod:`jturbo.compressor.reduced`: ``n = Ma`` (normalised corrected speed),
``q = m_corr / W_ref`` (reduced corrected flow), ``h = Pi^((k-1)/k) - 1``, ``Psi = 2 h / ((k-1) n^2)``.

Base functions of speed (position and curvature of every speed line)::

    choke flow            q_ch(n)   = c0 + c1 n                  c0, c1 > 0  (affine, nonzero at n = 0)
                                      c0 + c1 n exp(c2 n)        (option choke="curved")
    zero-slope-line flow  q_zs(n)   = q_ch(n) sigmoid(B_zf(n))                    (0 < q_zs < q_ch)
    zero-slope-line head  Psi_zs(n) = exp(B_zh(n)),   Pi_zs = (1 + (k-1)/2 Psi_zs n^2)^(k/(k-1))
    super-ellipse exponent C(n)     = 1.5 + exp(B_c(n))                            (C > 1.5)
    zero-flow head        Psi_0(n)  = rho0 Psi_zs(n), 0 < rho0 < 1,  Pi_0 = (1 + (k-1)/2 Psi_0 n^2)^(k/(k-1))

``B(n)`` are polynomials (default 3, 4 and 4 coefficients) in ``nu = (n - n_mid) / n_half``, the speed
normalised to [-1, 1] over the mapped lines (``speed_scale = (n_mid, n_half)`` is stored with the
parameters and not fitted), continued *linearly* (value and slope) outside [-1, 1]: C¹ in speed and free
of polynomial blow-up when extrapolating to 10 % speed. Pi_zs and Pi_0 tend to 1 at standstill (the
centrifugal build-up scales like U_c^2: spec 02 §2.8 item 1), the choke flow does not.

Speed line at (n, q), Model II:

- stable branch ``q_zs <= q < q_ch``: a super-ellipse from the zero-slope point to the choke flow::

      Pi = Pi_zs (1 - x^C)^(1/C),   x = (q - q_zs) / (q_ch - q_zs)                     (E1)

  zero slope at the ZSL, vertical at choke; Pi falls through 1 before choke and reaches 0 at q_ch: the
  region Pi < 1 is the restriction regime (spec 02 §2.8 item 7). For q >= q_ch the model returns 0 (the
  flow is choked: no pressure ratio passes more flow; ``flow_limits`` ends the speed line at q_ch).
- unstable (surge) branch ``0 <= q < q_zs``: the cubic from the zero-flow build-up with zero slope at
  zero flow and at the ZSL (so the line is C¹ at the ZSL)::

      Pi = Pi_0 + (Pi_zs - Pi_0) (3 t^2 - 2 t^3),   t = q / q_zs                       (E2)

- reversed flow ``q < 0`` (option ``negative_flow``): ``"cubic"`` (default) continues (E2) — the same
  Moore–Greitzer-type cubic, Pi rising with the reverse flow; ``"orifice"`` uses the parabola
  ``Pi = Pi_0 + 3 (Pi_zs - Pi_0) t^2`` (a turbine/orifice-like characteristic, quadratic in the reverse
  flow and equal to (E2) to second order at zero flow).

With C > 1.5 the slope of (E1) is continuous at the ZSL (it vanishes like x^(C-1)); the line is C¹
everywhere it is evaluated except at the vertical tangent at choke.

Model I (flow from pressure ratio) is the inverse of the **stable branch** (E1) only::

      q = q_zs + (q_ch - q_zs) (1 - (Pi / Pi_zs)^C)^(1/C),   0 <= Pi <= Pi_zs

Above the zero-slope line (Pi > Pi_zs) no point of the speed line exists and Model I returns q_zs (the
inverse saturates; dq/dPi is infinite at the ZSL); on the surge branch the line is not invertible
together with the stable one. Model I is therefore valid right of the zero-slope line; fits say so.

Efficiency: the Euler-work model of :mod:`jturbo.compressor.euler_work` with the head of (E1)/(E2):
constant ``eta_floor`` in the restriction region and at zero flow.

Fit (:meth:`Ellipse.fit`), staged:

1. every measured speed line alone (relative Pi error; one batched solve over all lines) for its
   (q_zs, Pi_zs, q_ch, C);
2. the base functions by linear regression of those per-line values on nu;
3. all flow parameters jointly by **orthogonal distance** in the normalised coordinates
   ``(q / q_max, (Pi - 1) / (Pi_max - 1))`` (spec 08 §8.2): each point's foot point on its speed line,
   ``q_f = q_ch(n) sigmoid(z)`` (never past choke), is found by 12 Gauss–Newton steps inside the
   residual, whose rows are the two normalised offsets (an implicit orthogonal-distance residual solved
   by :func:`jturbo.fitting.least_squares`; the fit differentiates through the foot-point search). A
   one-sided penalty (zero when satisfied) keeps every measured flow below its line's choke flow. Two
   paths from stage 2 — all coefficients at once, and constant + linear terms first — are solved and the
   lower cost kept. Prior rows hold unused coefficients (a map with L lines fits at most L - 1
   coefficients per base function; c2 of the affine choke; rho0 = 0.8 when no measured positive-slope
   segment determines the surge branch) and add a weak ridge (1e-5) that keeps J^T J regular;
   standard errors use dof = n_points - free parameters;
4. the efficiency parameters by least squares of the error in efficiency points.

``objective="direction"`` replaces step 3's orthogonal distance by the relative error of the variable
the fit direction predicts. Maps of similar size share one compiled solver per step (point buckets of
:mod:`jturbo.compressor._fitutil`).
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
from jturbo.compressor.lines import choke_points, surge_points, zero_slope_points
from jturbo.compressor.reduced import (head_from_pressure_ratio, mass_flow_from_reduced, reduced_flow,
                                       reduced_speed)
from jturbo.compressor.scales import Scales, scales_for
from jturbo.maps import CompressorMap
from jturbo.padding import bucket_size

#: lower bound of the super-ellipse exponent: C > 1.5 keeps the slope Hoelder-1/2 continuous at the ZSL
C_MIN = 1.5
NEGATIVE_FLOW = ("cubic", "orifice")
OBJECTIVES = ("odr", "direction")
CHOKE_FORMS = ("affine", "curved")
#: one-sided penalty (zero when satisfied) keeping every measured flow below its line's choke flow / (1 + margin)
CHOKE_PENALTY = 10.0
CHOKE_MARGIN = 2e-3
#: default number of coefficients of each base function (a polynomial in n)
N_ZSL_FLOW, N_ZSL_HEAD, N_CURVATURE = 3, 4, 4
#: zero-flow head ratio Psi_0 / Psi_zs used when the map has no measured point left of a zero-slope point
DEFAULT_ZERO_FLOW_HEAD = 0.8
#: Gauss-Newton steps of the foot-point search of the orthogonal-distance residual
FOOT_STEPS = 12
#: point-count buckets (padding with zero weights): maps of similar size share one compiled fit
LINE_POINT_BUCKETS = (32, 128, 512)
LINE_COUNT_BUCKETS = (16, 64, 256)
_TINY = 1e-300


# ---- pure kernels -------------------------------------------------------------------------------
def _poly(c, n):
    out = jnp.zeros_like(n) + c[-1]
    for i in range(c.shape[0] - 2, -1, -1):
        out = out * n + c[i]
    return out


def _dpoly(c, n):
    if c.shape[0] == 1:
        return jnp.zeros_like(n)
    return _poly(c[1:] * jnp.arange(1, c.shape[0], dtype=c.dtype), n)


def base_function(c, scale, n):
    """Polynomial in nu = (n - n_mid) / n_half on the mapped speed range |nu| <= 1, continued linearly
    (value and slope) outside it: C¹ in speed, and no polynomial blow-up when extrapolating."""
    nu = (n - scale[0]) / scale[1]
    nu_c = jnp.clip(nu, -1.0, 1.0)
    return _poly(c, nu_c) + _dpoly(c, nu_c) * (nu - nu_c)


def _sigmoid(u):
    return 0.5 * (jnp.tanh(0.5 * u) + 1.0)


def _safe_pow(base, expo):
    """base^expo for base >= 0 (0 at base 0) with finite gradients at the boundary."""
    ok = base > _TINY
    return jnp.where(ok, jnp.where(ok, base, 1.0) ** expo, 0.0)


def _pi_of_head(k, h):
    return (1.0 + h) ** (k / (k - 1.0))


def shape_pressure_ratio(k, q, q_ch, q_zs, h_zs, cur, h0, negative_flow: str = "cubic"):
    """Pi on one speed line from its descriptors: (E1) right of q_zs, (E2) left of it, (E3) for q < 0."""
    pi_zs = _pi_of_head(k, h_zs)
    pi_0 = _pi_of_head(k, h0)
    x = jnp.clip((q - q_zs) / (q_ch - q_zs), 0.0, 1.0)
    stable = pi_zs * _safe_pow(1.0 - _safe_pow(x, cur), 1.0 / cur)
    t = jnp.minimum(q / q_zs, 1.0)
    surge = pi_0 + (pi_zs - pi_0) * (3.0 * t**2 - 2.0 * t**3)
    if negative_flow == "orifice":
        surge = jnp.where(t < 0.0, pi_0 + 3.0 * (pi_zs - pi_0) * t**2, surge)
    return jnp.where(q >= q_zs, stable, surge)


def choke_flow(fp: dict, n):
    """q_ch(n) = c0 + c1 n exp(c2 n) (affine for c2 = 0), c0, c1 > 0."""
    c = fp["choke"]
    return c[0] + c[1] * n * jnp.exp(fp["choke_curvature"] * n)


def line_shape(fp: dict, scales: Scales, n):
    """Speed-line descriptors at reduced speed n: (q_ch, q_zs, h_zs, C, h_0), see module docstring."""
    q_ch = choke_flow(fp, n)
    sc = fp["speed_scale"]
    q_zs = q_ch * _sigmoid(base_function(fp["zsl_flow"], sc, n))
    psi_zs = jnp.exp(base_function(fp["zsl_head"], sc, n))
    h_zs = 0.5 * (scales.k - 1.0) * psi_zs * n**2
    cur = C_MIN + jnp.exp(base_function(fp["curvature"], sc, n))
    return q_ch, q_zs, h_zs, cur, fp["zero_flow_head"] * h_zs


def pressure_ratio_reduced(fp: dict, scales: Scales, n, q, negative_flow: str = "cubic"):
    """Model II in reduced variables: Pi(n, q)."""
    q_ch, q_zs, h_zs, cur, h0 = line_shape(fp, scales, n)
    return shape_pressure_ratio(scales.k, q, q_ch, q_zs, h_zs, cur, h0, negative_flow)


def mass_flow_reduced(fp: dict, scales: Scales, n, pressure_ratio):
    """Model I on the stable branch: q(n, Pi); q_zs above the ZSL, q_ch at Pi <= 0."""
    q_ch, q_zs, h_zs, cur, _ = line_shape(fp, scales, n)
    pi_zs = _pi_of_head(scales.k, h_zs)
    y = jnp.clip(pressure_ratio / pi_zs, 0.0, 1.0)
    return q_zs + (q_ch - q_zs) * _safe_pow(1.0 - _safe_pow(y, cur), 1.0 / cur)


# ---- the family -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Ellipse(AbstractCompressorFamily):
    """Surge/choke-capable ellipse family (see the module docstring for the equations).

    Options:
        negative_flow: ``"cubic"`` (default) or ``"orifice"``: the branch for reversed flow (q < 0).
        objective: ``"odr"`` (default, orthogonal distance) or ``"direction"`` (relative error of the
            variable the fit direction predicts: Pi for Model II, flow for Model I).
        choke: ``"affine"`` (default, Leufven & Eriksson: q_ch = c0 + c1 n) or ``"curved"``
            (q_ch = c0 + c1 n exp(c2 n): still nonzero at standstill and affine near it, but able to
            follow a choke flow that saturates or steepens with speed inside the map).
        eta_floor: constant efficiency of the extended regions (default 0.2).
        n_zsl_flow, n_zsl_head, n_curvature: number of polynomial coefficients of the base functions
            (defaults 3, 4, 4); a map with few speed lines fits at most ``n_lines - 1`` of each.
    """

    negative_flow: str = "cubic"
    objective: str = "odr"
    choke: str = "affine"
    eta_floor: float = euler_work.DEFAULT_FLOOR
    n_zsl_flow: int = N_ZSL_FLOW
    n_zsl_head: int = N_ZSL_HEAD
    n_curvature: int = N_CURVATURE

    name: ClassVar[str] = "ellipse"
    relative_cost: ClassVar[float] = 3.0
    directions: ClassVar[tuple[str, ...]] = ("II", "I")
    predicts_efficiency: ClassVar[bool] = True
    description: ClassVar[str] = ("speed lines as super-ellipses between a zero-slope line and an affine choke "
                                  "line; cubic surge branch to the zero-flow pressure build-up; Pi < 1 before "
                                  "choke; Euler-work efficiency; orthogonal-distance fit (after Leufven & "
                                  "Eriksson)")

    def __post_init__(self):
        if self.negative_flow not in NEGATIVE_FLOW:
            raise FamilyError(f"ellipse: negative_flow must be one of {', '.join(NEGATIVE_FLOW)}, "
                              f"not {self.negative_flow!r}")
        if self.objective not in OBJECTIVES:
            raise FamilyError(f"ellipse: objective must be one of {', '.join(OBJECTIVES)}, not {self.objective!r}")
        if self.choke not in CHOKE_FORMS:
            raise FamilyError(f"ellipse: choke must be one of {', '.join(CHOKE_FORMS)}, not {self.choke!r}")
        if not 0.0 < float(self.eta_floor) < 1.0:
            raise FamilyError(f"ellipse: eta_floor must lie in (0, 1), not {self.eta_floor!r}")
        for f in ("n_zsl_flow", "n_zsl_head", "n_curvature"):
            if int(getattr(self, f)) < 1:
                raise FamilyError(f"ellipse: {f} must be at least 1, not {getattr(self, f)!r}")

    # ---- predictions (pure, scalars) ----------------------------------------------------------
    def pressure_ratio(self, params, scales, speed, mass_flow):
        n = reduced_speed(scales, speed)
        q = reduced_flow(scales, mass_flow)
        return pressure_ratio_reduced(params["flow"], scales, n, q, self.negative_flow)

    def mass_flow(self, params, scales, speed, pressure_ratio):
        n = reduced_speed(scales, speed)
        return mass_flow_from_reduced(scales, mass_flow_reduced(params["flow"], scales, n, pressure_ratio))

    def efficiency(self, params, scales, speed, mass_flow):
        n = reduced_speed(scales, speed)
        q = reduced_flow(scales, mass_flow)
        pi = pressure_ratio_reduced(params["flow"], scales, n, q, self.negative_flow)
        h = head_from_pressure_ratio(scales, jnp.maximum(pi, 0.0))
        return euler_work.euler_efficiency(params["eff"], scales, n, q, h, self.eta_floor)

    def flow_limits(self, params, scales, speed):
        """(0, choke flow q_ch(n) W_ref): the speed line reaches Pi = 0 at the choke flow."""
        n = reduced_speed(scales, speed)
        return jnp.zeros_like(speed), mass_flow_from_reduced(scales, choke_flow(params["flow"], n))

    def transforms(self, params):
        from jturbo.fitting import Identity, Interval, Positive

        flow = {"choke": Positive(), "choke_curvature": Identity(), "zsl_flow": Identity(), "zsl_head": Identity(),
                "curvature": Identity(), "zero_flow_head": Interval(0.0, 1.0), "speed_scale": Identity()}
        return {"flow": flow, "eff": euler_work.transforms()}

    # ---- initial values -------------------------------------------------------------------------
    def init_params(self, m: CompressorMap, scales: Scales) -> dict:
        """Base functions regressed on per-line fits (stage 1 of :meth:`fit`)."""
        per_line = fit_lines(m, scales)
        flow = regress_base_functions(per_line, scales, self._n_coef(m.n_lines), self.choke)
        return {"flow": flow, "eff": euler_work.init_params(m, scales)}

    def _n_coef(self, n_lines: int) -> dict:
        cap = max(1, int(n_lines) - 1)
        return {"zsl_flow": (int(self.n_zsl_flow), min(int(self.n_zsl_flow), cap)),
                "zsl_head": (int(self.n_zsl_head), min(int(self.n_zsl_head), cap)),
                "curvature": (int(self.n_curvature), min(int(self.n_curvature), cap))}

    # ---- fitting --------------------------------------------------------------------------------
    def fit_procedure(self, m: CompressorMap, direction: str = "II", *, max_steps: int = 400, **options) -> CompressorFit:
        """Staged orthogonal-distance fit (module docstring); ``objective="direction"``: fit_joint."""
        direction = self.check_direction(direction)
        fit = _fit_staged(self, m, direction, max_steps=max_steps, **options)
        if direction == "I":
            fit.notes.append("Model I inverts the stable branch only: valid right of the zero-slope line "
                             "(above it the inverse saturates at the zero-slope flow)")
        return fit


# ---- stage 1: each speed line alone -----------------------------------------------------------------
def _line_residual(u, d):
    """Relative Pi error of one line with descriptors u = (a, b, c, e) (unconstrained):
    q_ch = q_last (1 + e^b), q_zs = q_ch sigmoid(a), Pi_zs = 1 + (Pi_top - 1) e^c, C = C_MIN + e^e."""
    k = d["k"][0]
    q_ch = d["q_last"][0] * (1.0 + jnp.exp(u[1]))
    q_zs = q_ch * _sigmoid(u[0])
    pi_zs = 1.0 + d["pi_top_minus_1"][0] * jnp.exp(u[2])
    h_zs = pi_zs ** ((k - 1.0) / k) - 1.0
    cur = C_MIN + jnp.exp(u[3])
    pred = jax.vmap(lambda q: shape_pressure_ratio(k, q, q_ch, q_zs, h_zs, cur, DEFAULT_ZERO_FLOW_HEAD * h_zs))(d["q"])
    return pred / d["pi"] - 1.0


def _bucket(n, buckets):
    return bucket_size(n, buckets)


def fit_lines(m: CompressorMap, scales: Scales) -> dict:
    """Stage 1: every speed line fitted alone (relative Pi error), one batched solve.

    Returns per-line arrays ``n, q_zs, pi_zs, q_ch, C`` (reduced units) in ascending speed.
    """
    from jturbo.fitting import SolverOptions, fit_batch

    zs, ch = zero_slope_points(m), choke_points(m)
    k = scales.k
    n_line = np.asarray(reduced_speed(scales, zs.speed))
    q_top = np.asarray(reduced_flow(scales, zs.mass_flow))
    pi_top = np.asarray(zs.pressure_ratio, float)
    q_last = np.asarray(reduced_flow(scales, ch.mass_flow))
    pi_last = np.asarray(ch.pressure_ratio, float)
    dpi = np.maximum(pi_top - 1.0, 1e-3)
    # heuristic start (C = 3 through the zero-slope and the last point)
    cur0 = 3.0
    y = np.clip(pi_last / np.maximum(pi_top, 1.0 + 1e-3), 0.05, 0.98)
    x = (1.0 - y**cur0) ** (1.0 / cur0)
    q_zs0 = 0.9 * q_top
    q_ch0 = np.maximum(q_zs0 + np.maximum(q_last - q_zs0, 1e-3 * q_last) / x, 1.02 * q_last)
    u0 = np.column_stack([
        np.log(q_zs0 / q_ch0) - np.log1p(-q_zs0 / q_ch0),
        np.log(q_ch0 / q_last - 1.0),
        np.zeros_like(n_line),
        np.full_like(n_line, np.log(cur0 - C_MIN)),
    ])
    flow = np.asarray(reduced_flow(scales, np.asarray(m.mass_flow, float)))
    pr = np.asarray(m.pressure_ratio, float)
    order = np.argsort(m.line_speeds, kind="stable")
    sizes = [m.line_points(int(i)).shape[0] for i in order]
    p_size = _bucket(max(sizes), LINE_POINT_BUCKETS)
    b_size = _bucket(len(order), LINE_COUNT_BUCKETS)
    datasets, weights = [], []
    for j, i in enumerate(order):
        ix = m.line_points(int(i))
        npt = ix.shape[0]
        pad = p_size - npt
        qq = np.concatenate([flow[ix], np.repeat(flow[ix][-1:], pad)])
        pp = np.concatenate([pr[ix], np.repeat(pr[ix][-1:], pad)])
        datasets.append({"q": qq, "pi": pp, "q_last": np.full(p_size, q_last[j]),
                         "pi_top_minus_1": np.full(p_size, dpi[j]), "k": np.full(p_size, k)})
        weights.append(np.concatenate([np.ones(npt), np.zeros(pad)]))
    n_real = len(datasets)
    for _ in range(b_size - n_real):  # pad the batch with copies of the last line (results dropped)
        datasets.append(datasets[-1])
        weights.append(weights[-1])
    u0 = np.concatenate([u0, np.repeat(u0[-1:], b_size - n_real, axis=0)])
    data_b = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *datasets)
    res = fit_batch(_line_residual, u0, data_b, weights=np.stack(weights),
                    options=SolverOptions(max_steps=100, covariance=False))
    u = np.asarray(res.params)[:n_real]
    ok = np.all(np.isfinite(u), axis=1)
    u = np.where(ok[:, None], u, u0[:n_real])
    q_ch = q_last * (1.0 + np.exp(u[:, 1]))
    q_zs = q_ch / (1.0 + np.exp(-u[:, 0]))
    pi_zs = 1.0 + dpi * np.exp(u[:, 2])
    cur = C_MIN + np.exp(u[:, 3])
    return {"n": n_line, "q_zs": q_zs, "pi_zs": pi_zs, "q_ch": q_ch, "C": cur}


def _polyfit(n, y, n_coef, n_free):
    deg = max(0, min(n_free - 1, np.unique(n).shape[0] - 1))
    c = np.zeros(n_coef)
    if deg == 0:
        c[0] = float(np.mean(y))
    else:
        c[:deg + 1] = np.polynomial.polynomial.polyfit(n, y, deg)
    return c


def regress_base_functions(per_line: dict, scales: Scales, n_coef: dict, choke: str = "affine") -> dict:
    """Stage 2: base-function coefficients by linear regression of the per-line descriptors on n.

    ``n_coef[name] = (total, used)``: coefficients beyond ``used`` start at zero (and are held there).
    """
    n = np.asarray(per_line["n"], float)
    q_ch = np.asarray(per_line["q_ch"], float)
    c2 = 0.0
    if np.unique(n).shape[0] >= 2:
        c1, c0 = np.polyfit(n, q_ch, 1)
    else:
        c1, c0 = 0.5 * float(q_ch[0]) / float(n[0]), 0.5 * float(q_ch[0])
    if not (c1 > 0.0 and c0 > 0.0):
        # keep the choke line increasing with a nonzero standstill value
        c0 = 0.5 * float(np.min(q_ch))
        if choke == "curved" and np.unique(n).shape[0] >= 2:
            # log((q_ch - c0) / n) linear in n
            c2, logc1 = np.polyfit(n, np.log((q_ch - c0) / n), 1)
            c1 = float(np.exp(logc1))
        else:
            c1 = float(np.max((q_ch - c0) / n))
    q_ch_fit = c0 + c1 * n * np.exp(c2 * n)
    # the choke line must pass every line's choke flow, else its points would lie beyond choke
    c0 = c0 + max(0.0, float(np.max(1.01 * q_ch - q_ch_fit)))
    q_ch_fit = c0 + c1 * n * np.exp(c2 * n)
    frac = np.clip(per_line["q_zs"] / q_ch_fit, 1e-3, 0.95)
    k = scales.k
    h_zs = np.maximum(np.asarray(per_line["pi_zs"], float), 1.0 + 1e-6) ** ((k - 1.0) / k) - 1.0
    psi = 2.0 * h_zs / ((k - 1.0) * n**2)
    cur = np.maximum(np.asarray(per_line["C"], float) - C_MIN, 1e-2)
    n_lo, n_hi = float(np.min(n)), float(np.max(n))
    scale = np.array([0.5 * (n_lo + n_hi), max(0.5 * (n_hi - n_lo), 0.05 * max(n_hi, 1e-6))])
    nu = (n - scale[0]) / scale[1]
    return {
        "choke": np.array([c0, c1]),
        "choke_curvature": np.asarray(float(c2)),
        "zsl_flow": np.asarray(_polyfit(nu, np.log(frac) - np.log1p(-frac), *n_coef["zsl_flow"])),
        "zsl_head": np.asarray(_polyfit(nu, np.log(psi), *n_coef["zsl_head"])),
        "curvature": np.asarray(_polyfit(nu, np.log(cur), *n_coef["curvature"])),
        "zero_flow_head": np.asarray(DEFAULT_ZERO_FLOW_HEAD),
        "speed_scale": np.asarray(scale),
    }


# ---- stage 3: orthogonal distance -------------------------------------------------------------------
def foot_point_residual(fp: dict, scales: Scales, n, q, pi, s_q, s_p):
    """Normalised (flow, Pi) offsets of a point from its foot point on the speed line at n.

    The foot point q_f = q_ch(n) sigmoid(z) minimises ((q_f - q)/s_q)^2 + ((Pi(n, q_f) - pi)/s_p)^2; z is
    found by FOOT_STEPS Gauss-Newton steps from the measured flow (differentiable: the fit sees the
    derivative through the iterations). Returns the two components (their norm is the distance).
    """
    q_ch, q_zs, h_zs, cur, h0 = line_shape(fp, scales, n)

    def curve(z):
        w = q_ch * _sigmoid(z)
        return w, shape_pressure_ratio(scales.k, w, q_ch, q_zs, h_zs, cur, h0)

    r = jnp.clip(q / q_ch, 1e-4, 1.0 - 1e-4)
    z0 = jnp.log(r) - jnp.log1p(-r)

    def step(_, z):
        (w, p), (dw, dp) = jax.jvp(curve, (z,), (jnp.ones_like(z),))
        ra, rb = (w - q) / s_q, (p - pi) / s_p
        ja, jb = dw / s_q, dp / s_p
        dz = -(ja * ra + jb * rb) / (ja * ja + jb * jb + 1e-300)
        return z + jnp.clip(dz, -2.0, 2.0)

    z = jax.lax.fori_loop(0, FOOT_STEPS, step, z0)
    w, p = curve(z)
    return (w - q) / s_q, (p - pi) / s_p


_pi_points = jax.jit(jax.vmap(pressure_ratio_reduced, in_axes=(None, None, 0, 0)))


def _odr_residual(flow_params, data):
    """[flow offsets, Pi offsets, choke penalty, prior rows] (weights mask padding, select the priors)."""
    sc = data["scales"]
    ra, rb = jax.vmap(foot_point_residual, in_axes=(None, None, 0, 0, 0, None, None))(
        flow_params, sc, data["n"], data["q"], data["pi"], data["s_q"], data["s_p"])
    # measured points are real operating points: the choke flow of their speed line must exceed their flow
    q_ch = jax.vmap(choke_flow, in_axes=(None, 0))(flow_params, data["n"])
    beyond = jnp.maximum(data["q"] * (1.0 + CHOKE_MARGIN) - q_ch, 0.0) / data["s_q"]
    flat, _ = ravel_pytree(flow_params)
    return jnp.concatenate([ra, rb, CHOKE_PENALTY * beyond, flat - data["prior"]])




def prior_weights(flow0: dict, n_coef: dict, choke: str, zero_flow_free: bool,
                  max_order: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(centre, weight) of the prior rows of the flow fit, flat in ``ravel_pytree(flow)`` order.

    Every parameter gets a weak ridge prior (weight ``WEAK_PRIOR_WEIGHT``) towards its stage-2 value:
    in identified directions its pull is ~1e-10 relative, but it keeps J^T J regular where the data
    say nothing (a zero-slope line left of every measured point, a saturated sigmoid), so the fit
    neither drifts nor reports a spurious rank deficiency. Held parameters get ``HOLD_WEIGHT``:
    polynomial coefficients beyond the order the number of speed lines supports (or beyond
    ``max_order``, used by the low-order first pass), c2 of the affine choke, and the zero-flow head
    ratio when no measured surge-side segment determines it. The rows are dynamic data, so every map
    and option shares one compiled fit.
    """
    weights = {k: np.full(np.shape(v), WEAK_PRIOR_WEIGHT) for k, v in flow0.items()}
    for name, (total, used) in n_coef.items():
        if max_order is not None:
            used = min(used, max_order + 1)
        weights[name] = np.where(np.arange(total) < used, WEAK_PRIOR_WEIGHT, HOLD_WEIGHT)
    weights["choke_curvature"] = np.asarray(HOLD_WEIGHT if choke == "affine" else WEAK_PRIOR_WEIGHT)
    weights["zero_flow_head"] = np.asarray(WEAK_PRIOR_WEIGHT if zero_flow_free else HOLD_WEIGHT)
    return prior_rows(flow0, weights)


def _inside_domain(flow: dict) -> dict:
    """Fitted values nudged strictly inside their transforms' domains (a start for the next stage)."""
    out = {k: np.asarray(v, float) for k, v in flow.items()}
    out["choke"] = np.maximum(out["choke"], 1e-12)
    out["zero_flow_head"] = np.clip(out["zero_flow_head"], 1e-9, 1.0 - 1e-9)
    return out


def _direction_residual_ii(flow_params, data):
    """[Pi_model / Pi - 1, prior rows] (objective="direction", Model II)."""
    pred = jax.vmap(pressure_ratio_reduced, in_axes=(None, None, 0, 0))(flow_params, data["scales"], data["n"],
                                                                         data["q"])
    flat, _ = ravel_pytree(flow_params)
    return jnp.concatenate([pred / data["pi"] - 1.0, flat - data["prior"]])


def _direction_residual_i(flow_params, data):
    """[q_model / q - 1, prior rows] (objective="direction", Model I)."""
    pred = jax.vmap(mass_flow_reduced, in_axes=(None, None, 0, 0))(flow_params, data["scales"], data["n"],
                                                                    data["pi"])
    flat, _ = ravel_pytree(flow_params)
    return jnp.concatenate([pred / data["q"] - 1.0, flat - data["prior"]])


def _fit_staged(family: "Ellipse", m: CompressorMap, direction: str, *, max_steps: int = 400,
                **lsq_options) -> CompressorFit:
    from jturbo.fitting import SolverOptions, least_squares

    scales, nominal = scales_for(m)
    n_coef = family._n_coef(m.n_lines)
    per_line = fit_lines(m, scales)
    flow0 = regress_base_functions(per_line, scales, n_coef, family.choke)
    tr = family.transforms(None)

    size = bucket(m.n_points)
    npt = m.n_points
    n = np.asarray(reduced_speed(scales, np.asarray(m.speed, float)))
    q = np.asarray(reduced_flow(scales, np.asarray(m.mass_flow, float)))
    pi = np.asarray(m.pressure_ratio, float)
    zero_flow_free = bool(np.any(zero_slope_points(m).mass_flow > surge_points(m).mass_flow))
    data = {"scales": scales, "n": np.asarray(pad_points(n, size)), "q": np.asarray(pad_points(q, size)),
            "pi": np.asarray(pad_points(pi, size)), "s_q": np.asarray(float(np.max(q))),
            "s_p": np.asarray(max(float(np.max(pi)) - 1.0, 1e-3))}
    w_pt = point_mask(npt, size)
    if family.objective == "odr":
        residual, w_data = _odr_residual, np.concatenate([w_pt, w_pt, w_pt])
    else:
        residual = _direction_residual_ii if direction == "II" else _direction_residual_i
        w_data = w_pt
    free = {k: (k != "speed_scale") for k in flow0}

    def solve(start, max_order):
        centre, w_prior = prior_weights(start, n_coef, family.choke, zero_flow_free, max_order)
        data["prior"] = centre
        return least_squares(residual, start, data, weights=np.concatenate([w_data, w_prior]),
                             transform=tr["flow"], free=free,
                             options=SolverOptions.from_keywords(max_steps=max_steps, **lsq_options))

    # two paths from the stage-2 start, the better one kept (both reuse one compiled solver):
    # all orders at once, and the continuation constant + linear base functions first, then all
    direct = solve(flow0, None)
    staged = solve(_inside_domain(solve(flow0, 1).params), None)
    res = min((direct, staged), key=lambda r: (not np.isfinite(r.cost), r.cost))
    _, w_final = prior_weights(flow0, n_coef, family.choke, zero_flow_free, None)
    # orthogonal distance: 2 rows per point minus one eliminated foot point = n data; priors are not data
    res = with_data_dof(res, npt, int(np.sum(w_final >= HOLD_WEIGHT)))
    notes = []
    if not zero_flow_free:
        notes.append(f"zero-flow head ratio Psi_0/Psi_zs held at {DEFAULT_ZERO_FLOW_HEAD}: no measured "
                     "positive-slope (surge-side) segment determines it")
    held = [f"{k}[{i}]" for k, (t, u) in n_coef.items() for i in range(u, t)]
    if held:
        notes.append(f"{m.n_lines} speed lines: base-function coefficients held at 0: " + ", ".join(held))
    flow = jax.tree_util.tree_map(np.asarray, res.params)
    params = {"flow": flow, "eff": euler_work.init_params(m, scales)}
    results = {"flow": res}
    eff_fitted = map_has_efficiency(m)
    if eff_fitted:
        pi_model = _pi_points(flow, scales, data["n"], data["q"])
        h_model = np.asarray(head_from_pressure_ratio(scales, np.maximum(np.asarray(pi_model), 0.0)))[:npt]
        res_e = euler_work.fit_efficiency(m, scales, h_model, family.eta_floor, max_steps=max_steps,
                                          **lsq_options)
        params["eff"] = jax.tree_util.tree_map(np.asarray, res_e.params)
        results["efficiency"] = res_e
    fit = CompressorFit(family, params, scales, direction, results, nominal, notes, map_name=m.meta.name,
                        efficiency_fitted=eff_fitted)
    if nominal:
        fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
    if family.objective == "odr":
        r = np.asarray(res.residuals)[: 2 * size]
        odr_rms = float(np.sqrt(np.sum(r**2) / npt))
        fit.notes.append(f"orthogonal distance RMS {odr_rms:.4g} in (q/q_max, (Pi-1)/(Pi_max-1)) coordinates")
    return fit
