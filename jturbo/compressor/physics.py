"""Physics-informed extrapolation penalties on virtual points outside a compressor map (spec 02 §2.8).

Any Model II family (pressure ratio from flow) can add these penalties to its least-squares fit: they are
residuals evaluated on a fixed grid of *virtual points* — speeds below, between and inside the mapped
lines, flows from zero to an extrapolated line end — and are zero when the model extrapolates sensibly.
``weight = 0`` is the plain fit (the caller skips the penalties: results are bit-identical).

The grid (:func:`virtual_grid`, fixed shapes for a given ``n_speeds``/``n_flow``, so every map shares one
compiled fit):

- speeds: a near-standstill speed ``N_eps = EPS_SPEED_FRACTION`` (1 %) x the lowest mapped speed, then
  ``n_speeds`` equally spaced speeds from ``speed_fraction`` (10 %) x the lowest mapped speed to the top
  mapped speed (so speeds between the mapped lines are included);
- line end ``q_end(N) = c0 + c1 N`` [map flow unit], affine in speed and nonzero at standstill (the choke
  flow rule of spec 02 §2.7). Rule: each mapped line is extended linearly through its last two points to
  Pi = 1, ``q_1 = q_last + (Pi_last - 1) / (-dPi/dq)``, the extension capped at ``LINE_END_EXTENSION``
  (50 %) of ``q_last`` (also where the last slope is not negative); ``(c0, c1)`` are the least-squares line
  through the points ``(N_line, q_1)``, with ``c1 >= 0`` and ``c0 >= CHOKE_FLOOR`` (25 %) x the smallest
  ``q_1`` (if the unconstrained line violates a bound the bound is held and the other coefficient refitted).
  Since real lines steepen towards choke, the linear extension overshoots the true Pi = 1 crossing: a model
  that follows the map reaches Pi ~ 1 (or less) at the line end;
- flows on each line: ``n_flow`` equally spaced fractions of the line end, from 0 to ``q_end(N)``; when the
  caller passes the family's flow limit (``flow_limit_fn``), the line ends at ``min(q_end, limit)``
  (the limit held constant in the derivatives: a family's pole guard is not a place to evaluate). A
  limit of 0 is an empty valid range (the head is below Pi = 1 already at zero flow, e.g. a Canova line
  far below the map whose zero-flow head k1/k3 < 0): that line collapses to the point q = 0, where
  penalties 2 and 4 still see its zero-flow pressure ratio (why: docs/notes/compressor_families.md).

Normalisation constants in the grid: ``pr_max`` (largest mapped pressure ratio), ``flow_max`` (largest mapped
flow), the speeds and the affine line end ``choke = (c0, c1)``.

Penalties (:func:`penalty_residuals`; every residual is dimensionless and *relative*: a residual of 0.01
weighs as much as a 1 % pressure-ratio error at one mapped point in the data residual of
:func:`jturbo.compressor.base.flow_residual`; ``relu`` residuals make a squared-relu cost, C¹, so
Levenberg–Marquardt works). With P the pressure ratio on the grid (S speeds x F flows), ``Pl = max(P, 1)``
(the local scale, held constant in the derivatives):

1. ``Pi(N_eps, 0) - 1`` (one residual): Pi -> 1 at zero speed and flow (§2.8 item 1);
2. ``relu(1 - P[:, 0])``: the zero-flow pressure ratio is at least 1 (a compressor at rest builds up);
3. ``sqrt(F - 1) relu(P[:, i+1] - P[:, i]) / Pl`` for every interval right of the line's grid maximum
   (§2.8 item 2: non-increasing right of the zero-slope point; the maximum is located on the grid and held
   constant); the finite difference integrates ``relu(dPi/dq)`` over one grid cell. The factor makes the
   cost of a smooth rise independent of the grid density: a relative rise R spread over a fraction a of a
   line costs R² / a (R² over the whole line: as much as an error R at one measured point), where without
   it the cost fell as 1/(F - 1) and a rise of ~1 % spread along a line was nearly free
   (measurements: docs/notes/compressor_families.md). Left of the maximum,
   ``sqrt(F - 1) relu(P[:, i] - P[:, i+1]) / Pl``: the surge branch rises to the top (each line is unimodal). Without
   it a line whose zero-flow pressure ratio just exceeds its hump has a dip followed by a rise right of its
   maximum — between two grid speeds, where item 2 would not see it;
4. ``relu(P_j(q) + mu g_j - P_{j+1}(q)) / Pl`` at every flow of line j inside line j+1's range (§2.8 item
   4: no crossing, lower speed below higher speed; at q = 0 this is the zero-flow Pi non-decreasing in
   speed). ``g_j = max(P_{j+1}(0) - P_j(0), 0)`` is the two lines' zero-flow gap (held constant in the
   derivatives) and ``mu = CROSS_MARGIN`` (0.1): the higher line must clear the lower one by 10 % of that
   gap. A quadratic penalty balanced against data always leaves a small violation; the margin puts that
   balance point on the feasible side (lines fan out with flow, so the gap at zero flow is the smallest);
5. ``relu(P - 1.5 pr_max) / pr_max`` and ``relu(-P)`` (§2.8 item 6, bounded);
6. ``SMOOTHNESS * (P[i+1] - 2 P[i] + P[i-1]) / pr_max / h^2 * sqrt(h / S)`` with ``h = 1/(F-1)``: the
   curvature in normalised coordinates (flow / line end, Pi / pr_max), scaled so that its cost
   approximates ``SMOOTHNESS^2 * mean over lines of the integral of the squared curvature`` (small:
   it only discourages wiggles, §2.8 item 6);
7. efficiency (when given): ``relu(delta - eta) + relu(eta - (1 - delta))`` with ``delta = EFF_MARGIN``
   (§2.8 item 5, efficiency inside (delta, 1 - delta)). Through a saturating guard (``soft_unit``) the
   penalty's gradient vanishes where the guard saturates: there the guard keeps eta inside [0, 1) and the
   penalty acts near the margin only; pass the guarded efficiency, not a network's raw output (which
   the penalty would lift above delta everywhere it extrapolates, at a cost in in-map accuracy).

:func:`refine_with_physics` polishes any family's fit with these penalties (module-level residuals, cached
per family and direction, so repeated fits compile once).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jturbo.compressor._fitutil import bucket, pad_points, point_mask
from jturbo.compressor.fitted import CompressorFit, efficiency_residual, flow_residual
from jturbo.family import FamilyError, normalise_direction
from jturbo.maps import CompressorMap

#: default grid size: speeds (besides the near-standstill one) and flows per line
N_SPEEDS = 16
N_FLOW = 24
SPEED_FRACTION = 0.1
EPS_SPEED_FRACTION = 0.01
#: line-end rule (module docstring)
LINE_END_EXTENSION = 0.5
CHOKE_FLOOR = 0.25
#: penalty constants (module docstring)
BOUND_FACTOR = 1.5
CROSS_MARGIN = 0.1
SMOOTHNESS = 1e-3
EFF_MARGIN = 0.01
#: weak ridge (relative parameter change) of the polish towards the family's own fit
RIDGE = 1e-3
#: the penalty weight of the measurements in the report and the tests (a suggested starting value)
DEFAULT_WEIGHT = 3.0


def _relu(x):
    return jnp.maximum(x, 0.0)


# ---- the grid -----------------------------------------------------------------------------------
def line_end_coefficients(m: CompressorMap) -> tuple[float, float]:
    """``(c0, c1)`` of the affine line end ``q_end(N) = c0 + c1 N`` (rule in the module docstring)."""
    speeds, q1 = [], []
    for i, s in enumerate(np.asarray(m.line_speeds, float)):
        idx = m.line_points(i)
        q = np.asarray(m.mass_flow, float)[idx]
        p = np.asarray(m.pressure_ratio, float)[idx]
        order = np.argsort(q)
        q, p = q[order], p[order]
        cap = LINE_END_EXTENSION * q[-1]
        ext = cap
        if q.size >= 2 and q[-1] > q[-2]:
            slope = (p[-1] - p[-2]) / (q[-1] - q[-2])
            if slope < 0:
                ext = min(max(p[-1] - 1.0, 0.0) / -slope, cap)
        speeds.append(s)
        q1.append(q[-1] + ext)
    speeds, q1 = np.asarray(speeds), np.asarray(q1)
    floor = CHOKE_FLOOR * float(q1.min())
    if speeds.size >= 2 and np.ptp(speeds) > 0:
        c1, c0 = np.polyfit(speeds, q1, 1)
    else:
        c1, c0 = 0.0, float(q1.mean())
    if c1 < 0.0:
        c1, c0 = 0.0, float(q1.mean())
    if c0 < floor:
        c0 = floor
        c1 = max(float(np.sum((q1 - c0) * speeds) / np.sum(speeds * speeds)), 0.0)
    return float(c0), float(c1)


def virtual_grid(m: CompressorMap, scales=None, *, speed_fraction: float = SPEED_FRACTION,
                 n_speeds: int = N_SPEEDS, n_flow: int = N_FLOW) -> dict:
    """The virtual points of a map (module docstring); a dict of jnp arrays with fixed shapes.

    ``scales`` (the map's :class:`~jturbo.compressor.scales.Scales`) is accepted for the families' call
    convention; the grid is defined in map units and does not need it.

    Keys: ``speeds`` (S,) = [N_eps, n_speeds speeds], ``line_end`` (S,) = c0 + c1 N [map flow unit],
    ``frac`` (F,) flow fractions 0..1, ``speed_eps``, ``pr_max``, ``flow_max`` (scalars), ``choke`` (2,) = (c0, c1).
    """
    if not 0.0 < float(speed_fraction) < 1.0:
        raise FamilyError(f"physics grid: speed_fraction must lie in (0, 1), got {speed_fraction!r}")
    if int(n_speeds) < 2 or int(n_flow) < 4:
        raise FamilyError(f"physics grid: need n_speeds >= 2 and n_flow >= 4, got {n_speeds}, {n_flow}")
    line_speeds = np.asarray(m.line_speeds, float)
    s_min, s_max = float(line_speeds.min()), float(line_speeds.max())
    if not s_min > 0.0:
        raise FamilyError(f"physics grid: the lowest mapped speed must be positive, got {s_min}")
    eps = EPS_SPEED_FRACTION * s_min
    speeds = np.concatenate([[eps], np.linspace(speed_fraction * s_min, s_max, int(n_speeds))])
    c0, c1 = line_end_coefficients(m)
    return {
        "speeds": jnp.asarray(speeds),
        "line_end": jnp.asarray(c0 + c1 * speeds),
        "frac": jnp.linspace(0.0, 1.0, int(n_flow)),
        "speed_eps": jnp.asarray(eps),
        "pr_max": jnp.asarray(float(np.max(m.pressure_ratio))),
        "flow_max": jnp.asarray(float(np.max(m.mass_flow))),
        "choke": jnp.asarray([c0, c1]),
    }


def grid_flows(grid: dict, flow_limit_fn=None):
    """(speeds (S,), flows (S, F)) of the grid lines; line ends capped by ``flow_limit_fn(speed)`` (a limit of
    0, an empty valid range, collapses the line to q = 0; a non-finite one leaves ``q_end``)."""
    speeds = grid["speeds"]
    ends = grid["line_end"]
    if flow_limit_fn is not None:
        lim = jax.lax.stop_gradient(jax.vmap(flow_limit_fn)(speeds))
        ends = jnp.where(jnp.isfinite(lim), jnp.minimum(ends, jnp.maximum(lim, 0.0)), ends)
    return speeds, ends[:, None] * grid["frac"][None, :]


# ---- the penalties --------------------------------------------------------------------------------
def pressure_ratio_penalties(pressure_ratio_fn, grid: dict, flow_limit_fn=None):
    """Penalties 1–6 of the module docstring (1-D, unweighted) for ``pressure_ratio_fn(speed, flow)``."""
    speeds, q = grid_flows(grid, flow_limit_fn)
    S, F = q.shape
    s_line = jnp.broadcast_to(speeds[:, None], (S, F))
    s_next = jnp.broadcast_to(speeds[1:, None], (S - 1, F))
    s_all = jnp.concatenate([s_line.ravel(), s_next.ravel(), grid["speed_eps"][None]])
    q_all = jnp.concatenate([q.ravel(), q[:-1].ravel(), jnp.zeros(1)])
    p_all = jax.vmap(pressure_ratio_fn)(s_all, q_all)
    p = p_all[: S * F].reshape(S, F)
    p_next = p_all[S * F: S * F + (S - 1) * F].reshape(S - 1, F)
    p_zero = p_all[-1]
    scale = jax.lax.stop_gradient(jnp.maximum(jnp.abs(p), 1.0))
    pr_max = grid["pr_max"]

    r_zero = jnp.atleast_1d(p_zero - 1.0)
    r_floor = _relu(1.0 - p[:, 0])
    top = jnp.argmax(jax.lax.stop_gradient(p), axis=1)
    right = jnp.arange(F - 1)[None, :] >= top[:, None]
    dp = jnp.diff(p, axis=1) / scale[:, 1:]
    # x sqrt(F - 1): a rise spread over a fraction of the line costs the same on any grid density (module docstring)
    r_mono = jnp.where(right, _relu(dp), _relu(-dp)) * jnp.sqrt(F - 1.0)
    common = q[:-1] <= q[1:, -1:] * (1.0 + 1e-12)
    gap = jax.lax.stop_gradient(jnp.maximum(p[1:, :1] - p[:-1, :1], 0.0))  # zero-flow gap of neighbours
    r_cross = jnp.where(common, _relu(p[:-1] + CROSS_MARGIN * gap - p_next) / scale[:-1], 0.0)
    r_high = _relu(p - BOUND_FACTOR * pr_max) / pr_max
    r_low = _relu(-p)
    h = 1.0 / (F - 1)
    curv = (p[:, 2:] - 2.0 * p[:, 1:-1] + p[:, :-2]) / pr_max / h**2
    r_smooth = SMOOTHNESS * curv * jnp.sqrt(h / S)
    return jnp.concatenate([r_zero, r_floor, r_mono.ravel(), r_cross.ravel(), r_high.ravel(), r_low.ravel(),
                            r_smooth.ravel()])


def efficiency_penalties(efficiency_fn, grid: dict, flow_limit_fn=None):
    """Penalty 7 of the module docstring (1-D, unweighted): efficiency inside (delta, 1 - delta)."""
    speeds, q = grid_flows(grid, flow_limit_fn)
    S, F = q.shape
    eta = jax.vmap(efficiency_fn)(jnp.broadcast_to(speeds[:, None], (S, F)).ravel(), q.ravel())
    return _relu(EFF_MARGIN - eta) + _relu(eta - (1.0 - EFF_MARGIN))


def penalty_residuals(pressure_ratio_fn, efficiency_fn, grid: dict, flow_limit_fn=None):
    """All penalties (module docstring), unweighted, 1-D: the caller multiplies by its weight.

    ``pressure_ratio_fn(speed, flow) -> scalar`` and ``efficiency_fn`` (or None) are pure JAX functions of
    scalars (map units), closing over the parameters; they are vmapped here. ``flow_limit_fn(speed)``
    (optional) caps each line end at the family's upper flow limit.
    """
    parts = [pressure_ratio_penalties(pressure_ratio_fn, grid, flow_limit_fn)]
    if efficiency_fn is not None:
        parts.append(efficiency_penalties(efficiency_fn, grid, flow_limit_fn))
    return jnp.concatenate(parts)


def physics_residual(data_residual, pr_of_params, eff_of_params=None, flow_limit_of_params=None):
    """A residual ``r(params, data)`` = [data_residual(params, data["data"]), weight x penalties].

    ``pr_of_params(params)`` returns the ``pressure_ratio_fn`` closure (``eff_of_params`` and
    ``flow_limit_of_params`` likewise, optional); ``data = {"data": ..., "grid": virtual_grid(...),
    "weight": w}``. Grid and weight are data, so one compiled fit serves every map and weight; build the
    residual once (module level or cached): the engine caches compiled solvers by the residual's identity.
    """

    def residual(params, data):
        eff = eff_of_params(params) if eff_of_params is not None else None
        lim = flow_limit_of_params(params) if flow_limit_of_params is not None else None
        pen = penalty_residuals(pr_of_params(params), eff, data["grid"], lim)
        return jnp.concatenate([data_residual(params, data["data"]), data["weight"] * pen])

    return residual


# ---- the generic penalised polish -----------------------------------------------------------------
def _upper_limit(family, params, scales):
    def limit(speed):
        return family.flow_limits(params, scales, speed)[1]

    return limit


def _ridge(params, data):
    """Weak pull (``RIDGE``, relative to ``prior_scale``) towards the family's own fit: keeps J^T J regular."""
    flat, _ = ravel_pytree(params)
    return RIDGE * (flat - data["prior"]) / data["prior_scale"]


@functools.lru_cache(maxsize=128)
def _polish_flow_residual(family, direction: str):
    data_res = flow_residual(family, direction)

    def residual(flow_params, data):
        params = {"flow": flow_params, "eff": data["eff_params"]}
        scales = data["scales"]
        pen = pressure_ratio_penalties(lambda s, q: family.pressure_ratio(params, scales, s, q), data["grid"],
                                       _upper_limit(family, params, scales))
        return jnp.concatenate([data_res(flow_params, data), data["weight"] * pen, _ridge(flow_params, data)])

    return residual


@functools.lru_cache(maxsize=128)
def _polish_eff_residual(family):
    data_res = efficiency_residual(family)

    def residual(eff_params, data):
        params = {"flow": data["flow_params"], "eff": eff_params}
        scales = data["scales"]
        pen = efficiency_penalties(lambda s, q: family.efficiency(params, scales, s, q), data["grid"],
                                   _upper_limit(family, params, scales))
        return jnp.concatenate([data_res(eff_params, data), data["weight"] * pen, _ridge(eff_params, data)])

    return residual


def _padded_arrays(m: CompressorMap) -> tuple[dict, np.ndarray]:
    n = m.n_points
    size = bucket(n)
    eff = np.asarray(m.efficiency, float) if m.efficiency is not None else np.zeros(n)
    eff_w = (eff > 0).astype(float) if m.efficiency is not None else np.zeros(n)
    mask = point_mask(n, size)
    arrays = {"speed": pad_points(m.speed, size), "mass_flow": pad_points(m.mass_flow, size),
              "pressure_ratio": pad_points(m.pressure_ratio, size), "efficiency": pad_points(eff, size),
              "eff_weight": pad_points(eff_w, size) * mask}
    return {k: jnp.asarray(v) for k, v in arrays.items()}, mask


def _prior(params) -> tuple[jnp.ndarray, jnp.ndarray]:
    flat, _ = ravel_pytree(jax.tree_util.tree_map(lambda a: jnp.asarray(a, float), params))
    return flat, jnp.maximum(jnp.abs(flat), 1e-3)


def refine_with_physics(fit: CompressorFit, m: CompressorMap, weight: float, direction: str | None = None, *,
                        max_steps: int = 500, grid: dict | None = None, **lsq_options) -> CompressorFit:
    """A penalised polish of any family's fit (spec 02 §2.8 penalties on the virtual grid).

    Starting from ``fit.params`` (the family's own fit): (1) the flow parameters by least squares of
    [the data residual of :func:`~jturbo.compressor.base.flow_residual` (relative error of the variable
    ``direction`` predicts), ``weight`` x penalties 1–6, a weak ridge ``RIDGE x`` relative change of each
    parameter]; (2) the efficiency parameters by least squares of [the efficiency error,
    ``weight`` x penalty 7, the ridge]. Both use the family's ``transforms``; line ends are capped at the
    family's flow limit. The ridge keeps J^T J regular in directions neither data nor penalties determine
    (e.g. coordinates a family holds in its own fit). Returns a new :class:`CompressorFit` (results
    ``flow``/``efficiency`` are the polish's; the family's own results are kept as ``unpenalised_*``) whose
    notes record the weight. ``weight = 0`` returns ``fit`` itself.
    """
    from jturbo.fitting import SolverOptions, least_squares

    weight = float(weight)
    if not weight >= 0.0 or not np.isfinite(weight):
        raise FamilyError(f"physics_weight must be a finite number >= 0, got {weight!r}")
    family = fit.family
    if weight == 0.0:
        return fit
    if "II" not in family.directions:
        raise FamilyError(f"family '{family.name}' has no Model II (pressure ratio from flow): the physics "
                          "penalties (spec 02 §2.8) are stated on pressure ratio and cannot be applied")
    direction = family.check_direction(normalise_direction(direction or fit.direction))
    scales = fit.scales
    grid = virtual_grid(m, scales) if grid is None else grid
    arrays, mask = _padded_arrays(m)
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, float), fit.params)
    tr = family.transforms(fit.params) or {"flow": None, "eff": None}
    prior, prior_scale = _prior(params["flow"])
    data = dict(arrays, scales=scales, eff_params=params["eff"], grid=grid, weight=jnp.asarray(weight),
                prior=prior, prior_scale=prior_scale)
    n_pen = int(pressure_ratio_penalties(lambda s, q: family.pressure_ratio(params, scales, s, q), grid).shape[0])
    w = np.concatenate([mask, np.ones(n_pen + prior.shape[0])])
    res_flow = least_squares(_polish_flow_residual(family, direction), params["flow"], data, weights=w,
                             transform=tr["flow"], options=SolverOptions.from_keywords(
                                 max_steps=max_steps, covariance=False, **lsq_options))
    new = {"flow": res_flow.params, "eff": params["eff"]}
    results = {"flow": res_flow}
    notes = list(fit.notes)
    if fit.has_efficiency and family.predicts_efficiency:
        prior_e, scale_e = _prior(params["eff"])
        data_e = dict(arrays, scales=scales, flow_params=res_flow.params, grid=grid, weight=jnp.asarray(weight),
                      prior=prior_e, prior_scale=scale_e)
        n_pen_e = int(grid["speeds"].shape[0] * grid["frac"].shape[0])
        w_e = np.concatenate([mask, np.ones(n_pen_e + prior_e.shape[0])])
        res_eff = least_squares(_polish_eff_residual(family), params["eff"], data_e, weights=w_e,
                                transform=tr["eff"], options=SolverOptions.from_keywords(
                                    max_steps=max_steps, covariance=False, **lsq_options))
        new["eff"] = res_eff.params
        results["efficiency"] = res_eff
    for k, r in fit.results.items():
        results[f"unpenalised_{k}"] = r
    notes.append(f"{family.name}: polished with physics penalties (spec 02 §2.8) on {grid['speeds'].shape[0]} x "
                 f"{grid['frac'].shape[0]} virtual points, physics_weight = {weight:g}")
    for stage in ("flow", "efficiency"):
        r = results.get(stage)
        if r is not None and not bool(np.all(r.converged)):
            notes.append(f"{family.name}: the physics polish of the {stage} parameters did NOT converge "
                         f"({r.termination}: {r.message})")
    new = jax.tree_util.tree_map(lambda a: np.asarray(a, float), new)
    return dataclasses.replace(fit, params=new, results=results, notes=notes, param_std=None)
