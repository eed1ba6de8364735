"""The staged fit of the Canova grey box, as the source describes it (thesis §2.4.2; spec 02 §2.2).

The family :class:`CanovaStaged` (registered as ``canova_staged``) and its procedure. Stages:

1. per speed line: optional cubic smoothing Pi(m) (Figure 2.15), then k1, k2, k3 of the line by least
   squares of (2.40) (:func:`fit_line_k`; the line's pole kept right of its largest Phi);
2. ``k_i = k_i1 + k_i2 Ma`` (2.41) by ordinary least squares across lines; k3's line constrained
   (:func:`constrained_line`) so that the pole stays right of every mapped line and k3 > 0 on [0, Ma_ext];
3. per speed line: corrected power (2.44) from the data, P_corr,0 by linear extrapolation (Figure 2.18),
   b1, b2, b3 by least squares of (2.43);
4. each coefficient cubic in Ma by least squares with extra points (0, 0) (Figure 2.19).

Standard errors are those of the ordinary least-squares regressions of stages 2 and 4
(``s² (X^T X)^-1`` with ``s²`` the residual variance; ``nan`` without degrees of freedom).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import _greybox as gb
from jturbo.compressor import canova as cv
from jturbo.compressor import rational_flow as rf
from jturbo.compressor import scales as sc
from jturbo.compressor.base import CompressorFit, FamilyError
from jturbo.compressor.canova import Canova
from jturbo.maps import CompressorMap

MIN_FLOW_POINTS = 3
#: per-line point counts the per-line fits are padded to
LINE_BUCKETS = (32, 64, 128)


# ---- stage 1: k1, k2, k3 of one speed line ---------------------------------------------------------------
def line_to_physical(z: dict, ctx: dict) -> dict:
    k3 = ctx["y"] + ctx["gap_scale"] * jnp.logaddexp(z["g"], 0.0)
    zero = jnp.zeros(())
    return {"k1": jnp.stack([z["k1"], zero]), "k2": jnp.stack([z["k2"], zero]), "k3": jnp.stack([k3, zero])}


def line_residual_model2(z, data):
    flow = line_to_physical(z, data["ctx"])
    pred = jax.vmap(rf.pressure_ratio, in_axes=(None, None, 0, 0))(flow, data["scales"], data["speed"],
                                                                  data["mass_flow"])
    return pred / data["pressure_ratio"] - 1.0


def line_residual_model1(z, data):
    flow = line_to_physical(z, data["ctx"])
    pred = jax.vmap(rf.mass_flow, in_axes=(None, None, 0, 0))(flow, data["scales"], data["speed"],
                                                             data["pressure_ratio"])
    return pred / data["mass_flow"] - 1.0


LINE_RESIDUALS = {"II": line_residual_model2, "I": line_residual_model1}


def smooth_line(q: np.ndarray, pr: np.ndarray, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """3rd-order polynomial Pi(m) of one line (degree n-1 for fewer than 4 points) sampled on its range."""
    deg = min(3, q.size - 1)
    scale = float(np.max(q))
    coef = np.polyfit(q / scale, pr, deg)
    qs = np.linspace(q.min(), q.max(), n_samples)
    return qs, np.polyval(coef, qs / scale)


def fit_line_k(scales, speed: float, q: np.ndarray, pr: np.ndarray, phi_max: float, direction: str,
               fit_margin: float, max_steps: int, size: int, **lsq):
    """(k1, k2, k3), FitResult of one speed line (points padded to ``size`` with zero weight)."""
    n = q.size
    s = np.full(size, speed)
    qp = np.concatenate([q, np.full(size - n, q[0])])
    prp = np.concatenate([pr, np.full(size - n, pr[0])])
    w = np.concatenate([np.ones(n), np.zeros(size - n)])
    g = gb.np_groups(scales, np.full_like(q, speed), q, pr)
    phi, psi = g["phi"], g["psi"]
    k = rf.algebraic_init(phi, psi, np.zeros_like(phi))
    y = (1.0 + fit_margin) * phi_max
    gap_scale = 0.1 * phi_max
    gap = max((k[2, 0] - y) / gap_scale, 0.05)
    z0 = {"k1": jnp.asarray(k[0, 0]), "k2": jnp.asarray(k[1, 0]), "g": jnp.asarray(gap + np.log(-np.expm1(-gap)))}
    data = {"ctx": {"y": jnp.asarray(y), "gap_scale": jnp.asarray(gap_scale)}, "scales": scales,
            "speed": jnp.asarray(s), "mass_flow": jnp.asarray(qp), "pressure_ratio": jnp.asarray(prp)}
    solved = gb.solve(LINE_RESIDUALS[direction], line_to_physical, z0, data, jnp.asarray(w),
                      max_steps=max_steps, **lsq)
    p = solved.params
    return np.array([p["k1"][0], p["k2"][0], p["k3"][0]]), solved.result


# ---- stage 2 and 4: regressions ---------------------------------------------------------------------------
def ols(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ordinary least squares: coefficients and their standard errors (nan without degrees of freedom)."""
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    dof = X.shape[0] - X.shape[1]
    std = np.full(X.shape[1], np.nan)
    if dof > 0 and np.linalg.matrix_rank(X) == X.shape[1]:
        s2 = float(np.sum((X @ coef - y) ** 2)) / dof
        std = np.sqrt(np.clip(np.diag(np.linalg.inv(X.T @ X)) * s2, 0.0, None))
    return coef, std


def constrained_line(x: np.ndarray, y: np.ndarray, ax: np.ndarray, ay: np.ndarray) -> tuple[np.ndarray, bool]:
    """argmin sum (y - a - b x)^2 subject to a + b ax_i >= ay_i; returns ([a, b], constraint active).

    Exact for two parameters: the optimum is the unconstrained one if feasible, else lies on one active
    constraint (equality-constrained least squares) or on two (their intersection); every candidate is
    checked for feasibility and the cheapest feasible one is returned.
    """
    x, y, ax, ay = (np.asarray(v, float) for v in (x, y, ax, ay))
    X = np.column_stack([np.ones_like(x), x])
    tol = 1e-12 * max(1.0, float(np.max(np.abs(ay))))

    def feasible(c):
        return np.all(c[0] + c[1] * ax >= ay - tol)

    def cost(c):
        return float(np.sum((X @ c - y) ** 2))

    c_free = np.linalg.lstsq(X, y, rcond=None)[0]
    if feasible(c_free):
        return c_free, False
    cands = []
    for i in range(ax.size):  # a = ay_i - b ax_i  ->  y - ay_i = b (x - ax_i)
        d = x - ax[i]
        den = float(d @ d)
        if den > 0:
            b = float(d @ (y - ay[i])) / den
            cands.append(np.array([ay[i] - b * ax[i], b]))
    for i, j in itertools.combinations(range(ax.size), 2):
        if ax[i] != ax[j]:
            b = (ay[j] - ay[i]) / (ax[j] - ax[i])
            cands.append(np.array([ay[i] - b * ax[i], b]))
    ok = [c for c in cands if feasible(c)]
    if not ok:
        raise FamilyError("canova_staged: no straight line k3(Ma) satisfies the pole constraints")
    return min(ok, key=cost), True


# ---- the staged fit ---------------------------------------------------------------------------------------
def fit_staged(family, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
    direction = family.check_direction(direction)
    max_steps = int(options.pop("max_steps", family.max_steps))
    scales, nominal = sc.scales_for(m)
    lines = gb.line_table(m, scales)
    notes: list[str] = []
    results: dict = {}

    # stage 1: per-line k's
    used, ks = [], []
    q_all, pr_all = np.asarray(m.mass_flow, float), np.asarray(m.pressure_ratio, float)
    n_max = family.n_samples if family.smooth == "cubic" else int(max(lines_sizes(lines)))
    size = gb.bucket(n_max, LINE_BUCKETS)  # one compiled per-line solve for both variants and most maps
    skipped = []
    for j, idx in enumerate(lines.index):
        if idx.size < MIN_FLOW_POINTS:
            skipped.append(f"{lines.speed[j]:.6g}")
            continue
        q, pr = q_all[idx], pr_all[idx]
        if family.smooth == "cubic":
            q, pr = smooth_line(q, pr, family.n_samples)
        k, res = fit_line_k(scales, float(lines.speed[j]), q, pr, float(lines.phi_max[j]), direction,
                            family.fit_margin, max_steps, size, **options)
        used.append(j)
        ks.append(k)
        results[f"flow_line_{j + 1}"] = res
    if skipped:
        notes.append(f"{family.name}: speed line(s) {', '.join(skipped)} have fewer than {MIN_FLOW_POINTS} "
                     "points and were left out of the per-line flow fits")
    if len(used) < 2:
        raise FamilyError(f"{family.name}: the staged fit needs at least 2 speed lines with "
                          f">= {MIN_FLOW_POINTS} points (the map has {len(used)})")
    ks = np.array(ks)
    ma_used = lines.mach[used]

    # stage 2: linear in Ma
    X = np.column_stack([np.ones_like(ma_used), ma_used])
    flow, flow_std = {}, {}
    for i, key in enumerate(("k1", "k2")):
        flow[key], flow_std[key] = ols(X, ks[:, i])
    ma_ext = gb.mach_extrap(lines.mach, family.mach_extrap)
    anchors = rf.pole_anchors(lines.mach, lines.phi_max, ma_ext, family.fit_margin)
    n_anch = lines.n_lines + 2
    ax, ay = np.asarray(anchors["x"])[:n_anch], np.asarray(anchors["y"])[:n_anch]
    k3, active = constrained_line(ma_used, ks[:, 2], ax, ay)
    flow["k3"] = k3
    flow_std["k3"] = ols(X, ks[:, 2])[1]
    if active:
        notes.append(f"{family.name}: the linear regression of k3 on Ma was constrained to keep the pole "
                     "right of every mapped line (standard errors of k3 are those of the free regression)")

    # stages 3-4: efficiency
    params = {"flow": flow, "eff": cv.zero_power()}
    std = {"flow": flow_std, "eff": cv.zero_power()}
    eff_fitted = False
    if m.efficiency is not None and np.any(np.asarray(m.efficiency) > 0):
        eff, eff_std, eff_notes = staged_efficiency(family, m, scales, lines)
        params["eff"], std["eff"] = eff, eff_std
        notes.extend(eff_notes)
        eff_fitted = True
    else:
        notes.append(f"{family.name}: the map has no efficiency data; this fit predicts no efficiency")
    fit = cv._finish(family, m, scales, nominal, direction, params, std, results, lines, notes)
    fit.efficiency_fitted = eff_fitted
    return fit


def lines_sizes(lines: gb.LineTable) -> list[int]:
    return [idx.size for idx in lines.index]


def line_power_coefficients(q: np.ndarray, P: np.ndarray, p0_mode: str, q_ref: float = 1.0) -> np.ndarray:
    """(b1, b2, b3, P_corr,0) of one speed line from its points (q, P) sorted by flow, spec (2.43).

    ``p0_mode="linear"``: P_corr,0 is the straight line through the two lowest-flow points extrapolated to
    zero flow (the extra data point of Figure 2.18), then b1..b3 by least squares of ``P - P_corr,0`` on
    (m³, m², m); ``"fit"``: all four by least squares. ``q_ref`` only scales the flow for conditioning.
    """
    x = np.asarray(q, float) / q_ref
    P = np.asarray(P, float)
    if p0_mode == "linear":
        p0 = P[0] - x[0] * (P[1] - P[0]) / (x[1] - x[0])
        b = np.linalg.lstsq(np.column_stack([x**3, x**2, x]), P - p0, rcond=None)[0]
        coef = np.array([b[0], b[1], b[2], p0])
    else:
        coef = np.linalg.lstsq(np.column_stack([x**3, x**2, x, np.ones_like(x)]), P, rcond=None)[0]
    return coef / np.array([q_ref**3, q_ref**2, q_ref, 1.0])


def cubic_with_extra_points(ma: np.ndarray, values: np.ndarray, n_extra: int, ma_ref: float = 1.0):
    """(c0..c3, std) of ``value ~ c0 + c1 Ma + c2 Ma² + c3 Ma³`` by ordinary least squares on the lines'
    (Ma, value) plus ``n_extra`` extra points (0, 0) (Figure 2.19). ``ma_ref`` only scales for conditioning."""
    x = np.concatenate([np.asarray(ma, float), np.zeros(n_extra)]) / ma_ref
    y = np.concatenate([np.asarray(values, float), np.zeros(n_extra)])
    X = np.column_stack([x**j for j in range(4)])
    yscale = float(np.max(np.abs(y))) or 1.0
    c, s = ols(X, y / yscale)
    back = np.array([1.0, ma_ref, ma_ref**2, ma_ref**3])
    return c * yscale / back, s * yscale / back


def staged_efficiency(family, m: CompressorMap, scales, lines: gb.LineTable):
    """Stages 3–4: per-line power cubics, then each coefficient cubic in Ma with extra zero points."""
    P_all = cv.measured_power(m, scales)
    eff_all = np.asarray(m.efficiency, float)
    q_all = np.asarray(m.mass_flow, float)
    q_ref = float(np.max(q_all))
    ma_ref = float(np.max(lines.mach))
    need = 4 if family.p0 == "fit" else 3
    per_line, ma_lines, skipped = [], [], []
    for j, idx in enumerate(lines.index):
        idx = idx[(eff_all[idx] > 0) & (np.asarray(m.pressure_ratio)[idx] > 1.0)]
        if idx.size < need:
            skipped.append(f"{lines.speed[j]:.6g}")
            continue
        per_line.append(line_power_coefficients(q_all[idx], P_all[idx], family.p0, q_ref))
        ma_lines.append(lines.mach[j])
    notes = []
    if skipped:
        notes.append(f"{family.name}: speed line(s) {', '.join(skipped)} have fewer than {need} efficiency "
                     "points and were left out of the per-line power fits")
    if len(per_line) < 1:
        raise FamilyError(f"{family.name}: no speed line has the {need} efficiency points the staged power "
                          "fit needs")
    per_line = np.array(per_line)
    n_extra = len(per_line) if family.n_extra is None else int(family.n_extra)
    eff, eff_std = {}, {}
    for i, key in enumerate(cv.POWER_KEYS):
        eff[key], eff_std[key] = cubic_with_extra_points(np.asarray(ma_lines), per_line[:, i], n_extra, ma_ref)
    notes.append(f"{family.name}: power coefficients fitted cubic in Ma with {n_extra} extra point(s) "
                 "(Ma, value) = (0, 0); intercepts c0 = " +
                 ", ".join(f"{k} {eff[k][0]:.3g}" for k in cv.POWER_KEYS))
    return eff, eff_std, notes


# ---- the family ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CanovaStaged(Canova):
    """Canova grey box fitted with the source's staged procedure (thesis §2.4.2, spec 02 §2.2).

    Flow: (1) each measured speed line is fitted with a 3rd-order polynomial Pi(m) (Figure 2.15;
    ``smooth="none"`` skips this and uses the points themselves), sampled at ``n_samples`` flows over the
    line's measured range; (2) k1, k2, k3 of each line by least squares of (2.40) on those samples (relative
    error of the predicted variable; k3 kept above the line's largest Phi by ``fit_margin``); (3) each k_i
    regressed linearly on Ma (2.41) by ordinary least squares — k3's regression constrained to keep the
    pole right of every mapped line and k3 > 0 on [0, Ma_ext] (exact 2-parameter QP by active sets).

    Efficiency: (1) measured corrected power of each point from (2.44); (2) P_corr,0 of each line by
    linear extrapolation to zero flow of the line's two lowest-flow points (Figure 2.18; ``p0="fit"``
    instead makes P_corr,0 a fourth free coefficient of the line's cubic); (3) b1, b2, b3 of each line by
    least squares of the cubic (2.43) through (0, P_corr,0); (4) each of b1, b2, b3, P_corr,0 as a cubic in
    Ma, fitted by ordinary least squares to the line values plus ``n_extra`` extra "measuring points"
    (Ma, value) = (0, 0) that force the curve towards zero at Ma = 0 (Figure 2.19; default: as many extra
    points as speed lines). The intercept c0 this leaves is kept (and reported).

    Lines with too few points for a stage (flow: 3; efficiency: 3, or 4 with ``p0="fit"``) are skipped
    in that stage and named in the notes.
    """

    name = "canova_staged"
    relative_cost = 1.2
    description = ("Canova grey box (spec 2.2) with the source's staged fit: per-line cubic, k_i per line, "
                   "linear in Ma; power cubic per line with P0 by linear extrapolation, cubic in Ma via extra points")

    smooth: str = "cubic"
    n_samples: int = 25
    p0: str = "linear"
    n_extra: int | None = None

    def __post_init__(self):
        if self.smooth not in ("cubic", "none"):
            raise FamilyError(f"canova_staged: smooth='{self.smooth}' (expected 'cubic' or 'none')")
        if self.p0 not in ("linear", "fit"):
            raise FamilyError(f"canova_staged: p0='{self.p0}' (expected 'linear' or 'fit')")

    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
        return fit_staged(self, m, direction, **options)
