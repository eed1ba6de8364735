"""Numeric sanity scores of a fitted compressor model outside its map (spec 08 §8.3, spec 02 §2.8).

API::

    from jturbo.lab.sanity import sanity_scores, all_passed
    rows = sanity_scores(fit, m)                      # grid: 10 % of the lowest mapped speed .. top speed
    rows = sanity_scores(fit, m, speed_min=20000.0)   # or from a given speed (map speed unit)
    all_passed(rows)                                  # True when every applicable check passed

``fit`` is any :class:`jturbo.compressor.CompressorFit` (only ``predict_pressure_ratio``,
``predict_efficiency``, ``flow_limits`` and ``family`` are used), ``m`` the map it was fitted to (for the
speed and flow ranges). A third argument may be a :class:`jturbo.lab.protocols.PhysicsGrid` (the lab's
physics grid): its speeds and flow cap are then used. Each row is a dict
``{"check", "value", "passed", "threshold", "message"}`` with a numeric ``value``. Checks that do not apply
are left out (efficiency for a family without one, the bound without the map); a family without Model II
gets the single row ``{"check": "model_ii", "value": None, "passed": None, ...}``; a turbine map an
empty list.

The grid. ``n_speeds`` speeds from ``speed_min`` (default ``speed_fraction`` = 10 % of the lowest mapped
speed) to the top mapped speed; on each, ``n_flow`` equally spaced flows from 0 to the end of the speed
line: the family's upper flow limit (``flow_limits``: its choke flow, pole guard or Pi = 1 crossing),
capped at ``flow_cap`` x the largest mapped flow (default 1.5) when the family declares none. Pressure
ratio needs Model II (the family's ``pressure_ratio``); efficiency is evaluated where the family has one.

Checks (threshold in brackets; a check passes when its value is at or below it unless stated):

``zero_flow_zero_speed`` [0.01]
    ``|Pi(flow = 0, N_eps) - 1|`` with ``N_eps = 0.1 * speed_min`` (1 % of the lowest mapped speed by
    default): the zero-flow, zero-speed limit (item 1). A physical zero-flow build-up grows like N²
    (Euler head), i.e. ~1e-4 there. The message also gives Pi(0, speed_min).
``stable_branch_monotone`` [0]
    fraction of grid speed lines whose pressure ratio rises (by more than 1e-9 relative) anywhere right
    of the line's top (its maximum: the zero-slope / surge point) (item 2).
``speed_line_crossings`` [0]
    number of pairs of neighbouring grid speed lines where the higher speed's pressure ratio lies below the
    lower speed's (by more than 1e-9 relative) somewhere on their common flow range (item 4).
``efficiency_out_of_range`` [0]
    fraction of grid points with efficiency outside (0, 1) or not finite (item 5).
``c1_slope_jump`` [refinement ratio 0.45]
    C¹ check by finite differences along each line (item 6), in normalised coordinates
    (flow / largest line end, Pi / largest grid Pi). ``value`` is the largest jump of the slope between
    neighbouring intervals on the fine grid (``n_flow`` points). For a C¹ line this jump shrinks in
    proportion to the spacing, for a kink it does not: the same jump is computed on the coarse grid of
    every ``refine``-th point (default 8), and the check passes when
    ``jump_fine <= 0.45 * jump_coarse`` or ``jump_fine <= 1e-3``. Each line is judged from zero flow up
    to one coarse cell before its first interval steeper than 10 in normalised units: a vertical tangent
    at choke is not a kink, and a uniform flow grid cannot resolve the curvature next to it. A line that
    fails is zoomed: up to 3 times, a local grid of 256 intervals over +-4 cells around its largest jump
    (32x finer each time) repeats the test there. A kink keeps its jump under refinement; a smooth but
    narrow feature (a surge branch narrower than the grid spacing at 10 % speed) passes once resolved. (A slope that is continuous but only
    Hölder-continuous with exponent a shrinks like 8^-a: exponents a >= 0.4 pass.)
``choke_flow_monotone`` [0]
    largest relative decrease of the choke flow between neighbouring grid speeds (item 3: choke flow
    increases with speed). The choke flow is the family's flow limit; where it declares none, the flow at
    which the speed line first falls to Pi = 1.
``pressure_ratio_bounded`` [1.5]
    largest grid pressure ratio over the largest mapped one; also fails if any grid Pi < 0 (item 6).
``non_finite`` [0]
    number of NaN/inf among all grid predictions and flow limits. Any such value is also reported with a
    :class:`SanityWarning` (loudly), with the first offending speed and flow.
"""

from __future__ import annotations

import warnings

import numpy as np

#: default grid and thresholds (see the module docstring)
SPEED_FRACTION = 0.1
N_SPEEDS = 24
N_FLOW = 321
REFINE = 8
FLOW_CAP = 1.5
THRESHOLDS = {
    "zero_flow_zero_speed": 0.01,
    "stable_branch_monotone": 0.0,
    "speed_line_crossings": 0.0,
    "efficiency_out_of_range": 0.0,
    "c1_slope_jump": 0.45,
    "choke_flow_monotone": 1e-9,
    "pressure_ratio_bounded": 1.5,
    "non_finite": 0.0,
    "line_fold": 0.0,
    "flow_bounded": 1.5,
}
#: the rows of a Model II fit and of a Model I fit, in order
CHECKS_II = ("zero_flow_zero_speed", "stable_branch_monotone", "speed_line_crossings", "efficiency_out_of_range",
             "c1_slope_jump", "choke_flow_monotone", "pressure_ratio_bounded", "non_finite")
CHECKS_I = ("zero_flow_zero_speed", "stable_branch_monotone", "line_fold", "speed_line_crossings",
            "efficiency_out_of_range", "c1_slope_jump", "choke_flow_monotone", "flow_bounded", "non_finite")
#: checks whose failure means the prediction is degenerate (the lines leave physical bounds, or a line
#: folds back), not just unphysical in shape: the lab reports them with status ``degenerate`` (non-finite
#: values are a failure of their own). Efficiency leaving (0, 1) on the grid is ``violated``, not
#: degenerate: at 10 % of the lowest speed most grey-box efficiency laws saturate at their guard (0 or 1),
#: a §2.8 item-5 defect far outside the map that says nothing about the speed lines; efficiency outside
#: (0, 1) at judged, measured points still makes that protocol row degenerate (jturbo.lab.judge).
DEGENERACY_CHECKS = ("pressure_ratio_bounded", "line_fold", "flow_bounded")
#: Model I grid: the pressure ratios of a line run from 1 to 1 + RATIO_OVERSHOOT (Pi_top(N) - 1)
RATIO_OVERSHOOT = 1.3

#: the requirement of spec 02 §2.8 (item number) that each check measures
SPEC_ITEM = {"zero_flow_zero_speed": 1, "stable_branch_monotone": 2, "choke_flow_monotone": 3,
             "speed_line_crossings": 4, "efficiency_out_of_range": 5, "c1_slope_jump": 6,
             "pressure_ratio_bounded": 6, "non_finite": 6, "line_fold": 2, "flow_bounded": 6}


def checks_for_items(*items: int, direction: str = "II") -> tuple[str, ...]:
    """Names of the checks of a Model ``direction`` fit (:data:`CHECKS_II` / :data:`CHECKS_I`) that measure
    the given spec 02 §2.8 items (in the order of ``THRESHOLDS``), e.g. ``checks_for_items(1, 2, 4, 5, 6)``
    for the acceptance of issues 4 and 5."""
    rows = CHECKS_I if direction == "I" else CHECKS_II
    return tuple(c for c in THRESHOLDS if SPEC_ITEM[c] in items and c in rows)
C1_ABS_TOL = 1e-3
ZOOM_LEVELS = 3
ZOOM_POINTS = 257
C1_SLOPE_CAP = 10.0
REL_TOL = 1e-9


class SanityWarning(UserWarning):
    """A fitted model returned NaN/inf on the sanity grid."""


def _row(check, value, passed, message, threshold=None):
    thr = THRESHOLDS.get(check) if threshold is None else threshold
    return {"check": check, "value": None if value is None else float(value),
            "passed": None if passed is None else bool(passed), "threshold": thr, "message": message}


def all_passed(rows) -> bool:
    """True when every applicable row passed (rows with ``passed=None`` are not applicable)."""
    return all(r["passed"] for r in rows if r["passed"] is not None)


def failed_checks(rows) -> list[str]:
    """Names of the checks that failed."""
    return [r["check"] for r in rows if r["passed"] is False]


def _has(fit, direction):
    return direction in fit.family.directions


def grid_speeds(m=None, grid=None, *, speed_min=None, speed_fraction=SPEED_FRACTION, n_speeds=N_SPEEDS,
                speed_max=None) -> np.ndarray:
    """The grid speeds (ascending, map speed unit)."""
    if grid is not None and speed_min is None:
        return np.asarray(grid.speeds, float)
    if m is None and (speed_min is None or speed_max is None):
        raise ValueError("sanity grid: pass the map (or speed_min and speed_max)")
    line_speeds = np.asarray(m.line_speeds, float) if m is not None else None
    lo = float(speed_min) if speed_min is not None else speed_fraction * float(line_speeds.min())
    hi = float(speed_max) if speed_max is not None else float(line_speeds.max())
    if not 0.0 < lo < hi:
        raise ValueError(f"sanity grid: need 0 < speed_min < speed_max, got {lo}, {hi}")
    return np.linspace(lo, hi, int(n_speeds))


def _line_ends(fit, speeds, cap):
    _, hi = fit.flow_limits(speeds)
    hi = np.asarray(hi, float)
    declared = np.isfinite(hi) & (hi > 0)
    return np.where(declared, np.minimum(hi, cap), cap), declared, hi


def _slope_jumps(q, p, q_scale, p_scale, refine):
    """Per line: (largest slope jump on the fine grid, on the coarse grid, flow where the check stops).

    Slopes are normalised (q / q_scale, Pi / p_scale). Each line is checked from zero flow up to one
    coarse cell before its first fine interval steeper than ``C1_SLOPE_CAP`` (a vertical tangent at
    choke is not a kink, and a uniform flow grid cannot resolve the curvature next to it); both grids
    are judged on that same flow range.
    """
    S, F = q.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        s_f = (np.diff(p, axis=1) / p_scale) / (np.diff(q, axis=1) / q_scale)
    j_fine = np.zeros(S)
    j_coarse = np.zeros(S)
    q_stop = np.zeros(S)
    for j in range(S):
        steep = np.flatnonzero(~np.isfinite(s_f[j]) | (np.abs(s_f[j]) > C1_SLOPE_CAP))
        last = (steep[0] if steep.size else F - 1) - refine  # last usable grid point index
        last = (max(last, 0) // refine) * refine
        q_stop[j] = q[j, last]
        if last < 2 * refine:
            continue
        sf = s_f[j, :last]
        j_fine[j] = float(np.max(np.abs(np.diff(sf))))
        qc, pc = q[j, : last + 1 : refine], p[j, : last + 1 : refine]
        with np.errstate(divide="ignore", invalid="ignore"):
            sc = (np.diff(pc) / p_scale) / (np.diff(qc) / q_scale)
        j_coarse[j] = float(np.max(np.abs(np.diff(sc))))
    return j_fine, j_coarse, q_stop


def _max_jump(q, p, q_scale, p_scale):
    with np.errstate(divide="ignore", invalid="ignore"):
        sl = (np.diff(p, axis=-1) / p_scale) / (np.diff(q, axis=-1) / q_scale)
    ok = np.isfinite(sl) & (np.abs(sl) <= C1_SLOPE_CAP)
    jump = np.where(ok[..., 1:] & ok[..., :-1], np.abs(np.diff(sl, axis=-1)), 0.0)
    return jump.max(axis=-1), jump.argmax(axis=-1)


def _zoom_c1(fit, speeds, q, p, lines, q_scale, p_scale, refine, levels=ZOOM_LEVELS, predict=None):
    """Re-test lines whose slope jump did not shrink, on local grids around the worst jump.

    A kink keeps its slope jump under every refinement; a smooth but narrow feature (e.g. a surge
    branch narrower than the grid spacing at very low speed) shows jumps that shrink once resolved.
    Each level zooms onto +-4 cells of the previous grid with 256 intervals (32x finer). Returns the
    set of lines that still fail after ``levels`` zooms, and the last (fine, coarse) jumps per line.
    """
    predict = fit.predict_pressure_ratio if predict is None else predict
    h = q[:, 1] - q[:, 0]
    _, arg = _max_jump(q, p, q_scale, p_scale)
    centre = q[np.arange(q.shape[0]), arg + 1]
    failing = sorted(lines)
    last = {}
    for _ in range(levels):
        if not failing:
            break
        qs, ss = [], []
        for j in failing:
            lo = max(centre[j] - 4.0 * h[j], q[j, 0])
            hi = min(centre[j] + 4.0 * h[j], q[j, -1])
            qs.append(np.linspace(lo, hi, ZOOM_POINTS))
            ss.append(np.full(ZOOM_POINTS, speeds[j]))
        qz = np.array(qs)
        pz = np.asarray(predict(np.concatenate(ss), qz.ravel()), float).reshape(qz.shape)
        jf, argf = _max_jump(qz, pz, q_scale, p_scale)
        jc, _ = _max_jump(qz[:, ::refine], pz[:, ::refine], q_scale, p_scale)
        still = []
        for k, j in enumerate(failing):
            last[j] = (float(jf[k]), float(jc[k]))
            if not (jf[k] <= THRESHOLDS["c1_slope_jump"] * jc[k] or jf[k] <= C1_ABS_TOL):
                still.append(j)
                centre[j] = qz[k, int(argf[k]) + 1]
                h[j] = qz[k, 1] - qz[k, 0]
        failing = still
    return failing, last


def sanity_direction(fit) -> str | None:
    """The direction the sanity grid evaluates ``fit`` in: its fitted direction when the family has it,
    else the one it has (``None`` when it has neither)."""
    d = getattr(fit, "direction", None)
    if d in ("I", "II") and _has(fit, d):
        return d
    for d in ("II", "I"):
        if _has(fit, d):
            return d
    return None


def sanity_scores(fit, m=None, grid=None, *, speed_min=None, speed_fraction=SPEED_FRACTION,
                  n_speeds=N_SPEEDS, n_flow=N_FLOW, refine=REFINE, flow_cap=FLOW_CAP, speed_max=None) -> list[dict]:
    """The sanity scores of ``fit`` (see the module docstring); a list of row dicts."""
    if m is not None and getattr(m, "kind", "compressor") != "compressor":
        return []
    direction = sanity_direction(fit)
    if direction is None:
        msg = f"not applicable: family '{fit.family.name}' has neither Model I nor Model II"
        return [_row("model", None, None, msg, threshold=None)]
    speeds = grid_speeds(m, grid, speed_min=speed_min, speed_fraction=speed_fraction, n_speeds=n_speeds,
                         speed_max=speed_max)
    n_flow = int(n_flow)
    refine = int(refine)
    if (n_flow - 1) % refine:
        n_flow = ((n_flow - 1) // refine + 1) * refine + 1
    if grid is not None and getattr(grid, "flow_cap", None) is not None:
        cap = float(grid.flow_cap)
    elif m is not None:
        cap = float(flow_cap) * float(np.max(np.asarray(m.mass_flow, float)))
    else:
        raise ValueError("sanity grid: pass the map or a grid with a flow cap")
    if direction == "I":
        return model_i_scores(fit, m, speeds, n_flow=n_flow, refine=refine, cap=cap)
    ends, declared, raw_hi = _line_ends(fit, speeds, cap)
    S, F = speeds.size, n_flow
    frac = np.linspace(0.0, 1.0, F)
    q = ends[:, None] * frac[None, :]
    s = np.broadcast_to(speeds[:, None], q.shape)
    # one call for everything: the lines, the next line at this line's flows, and the zero-flow points
    s_cross = np.broadcast_to(speeds[1:, None], (S - 1, F))
    q_cross = q[:-1]
    low_speed = float(speeds[0])
    n_eps = 0.1 * low_speed
    s_all = np.concatenate([s.ravel(), s_cross.ravel(), [n_eps, low_speed]])
    q_all = np.concatenate([q.ravel(), q_cross.ravel(), [0.0, 0.0]])
    p_all = np.asarray(fit.predict_pressure_ratio(s_all, q_all), float)
    p = p_all[: S * F].reshape(S, F)
    p_next = p_all[S * F: S * F + (S - 1) * F].reshape(S - 1, F)
    p_eps, p_low = p_all[-2], p_all[-1]
    eff = None
    # the fit, not the family, decides: a family with efficiency fitted to a map without efficiency has none
    if fit.has_efficiency:
        eff = np.asarray(fit.predict_efficiency(s.ravel(), q.ravel()), float).reshape(S, F)

    rows = []
    # non-finite values (reported loudly)
    parts = {"pressure_ratio": p_all, "flow_limits": raw_hi}
    if eff is not None:
        parts["efficiency"] = eff.ravel()
    n_bad = int(sum(np.count_nonzero(~np.isfinite(v)) for v in parts.values()))
    where = []
    for name, v in parts.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            i = int(bad[0])
            if name == "flow_limits":
                where.append(f"flow limit at speed {speeds[i]:.6g}")
            else:
                where.append(f"{name} at speed {s_all[i]:.6g}, flow {q_all[i]:.6g}")
    msg = (f"{n_bad} non-finite values on the grid (first: {'; '.join(where)})" if n_bad
           else "every grid prediction finite")
    if n_bad:
        warnings.warn(f"sanity grid of family '{fit.family.name}': {msg}", SanityWarning, stacklevel=2)
    finite = np.isfinite(p)

    # 1. zero flow, zero speed
    v = abs(p_eps - 1.0)
    rows.append(_row("zero_flow_zero_speed", v, bool(np.isfinite(v) and v <= THRESHOLDS["zero_flow_zero_speed"]),
                     f"Pi(0, {n_eps:.6g}) = {p_eps:.8g}; Pi(0, {low_speed:.6g}) = {p_low:.8g}"))

    # 2. monotone right of the top of each line
    bad_lines = []
    for j in range(S):
        pj = p[j]
        if not np.all(np.isfinite(pj)):
            bad_lines.append(j)
            continue
        top = int(np.argmax(pj))
        d = np.diff(pj[top:])
        if d.size and np.max(d) > REL_TOL * max(1.0, float(np.max(np.abs(pj)))):
            bad_lines.append(j)
    frac_bad = len(bad_lines) / S
    rows.append(_row("stable_branch_monotone", frac_bad, frac_bad <= 0.0,
                     "pressure ratio rises right of the top on speed(s) " + ", ".join(f"{speeds[j]:.6g}" for j in bad_lines)
                     if bad_lines else f"all {S} grid lines non-increasing right of their top"))

    # 4. crossings of neighbouring lines on their common flow range
    crossings = []
    for j in range(S - 1):
        common = q[j] <= ends[j + 1] * (1.0 + 1e-12)
        d = p_next[j] - p[j]
        tol = REL_TOL * np.maximum(1.0, np.abs(p[j]))
        hit = common & ((d < -tol) | ~np.isfinite(d))
        if np.any(hit):
            crossings.append(f"{speeds[j]:.6g}/{speeds[j + 1]:.6g} at flow {q[j][np.argmax(hit)]:.6g}")
    rows.append(_row("speed_line_crossings", len(crossings), len(crossings) == 0,
                     "higher speed below lower speed: " + "; ".join(crossings[:5]) if crossings
                     else f"no crossings among {S} grid lines"))

    # 5. efficiency in (0, 1)
    if eff is not None:
        out = ~np.isfinite(eff) | (eff <= 0.0) | (eff >= 1.0)
        v = float(np.mean(out))
        rng = (f"efficiency on the grid in [{np.nanmin(eff):.4g}, {np.nanmax(eff):.4g}]"
               if np.any(np.isfinite(eff)) else "no finite efficiency")
        rows.append(_row("efficiency_out_of_range", v, v <= 0.0, f"{int(out.sum())} of {out.size} points outside (0, 1); {rng}"))

    # 6a. C¹ by refinement
    q_scale = float(np.max(ends))
    p_scale = float(np.nanmax(np.abs(np.where(finite, p, np.nan)))) if np.any(finite) else 1.0
    j_fine, j_coarse, q_stop = _slope_jumps(q, np.where(finite, p, np.nan), q_scale, p_scale, refine)
    ratio_thr = THRESHOLDS["c1_slope_jump"]
    ok_lines = (j_fine <= ratio_thr * j_coarse) | (j_fine <= C1_ABS_TOL)
    worst = int(np.argmax(j_fine)) if S else 0
    v = float(np.max(j_fine)) if S else 0.0
    n_zoomed = int(np.sum(~ok_lines))
    if n_zoomed and np.all(finite):
        still, last = _zoom_c1(fit, speeds, q, p, set(np.flatnonzero(~ok_lines).tolist()), q_scale, p_scale, refine)
        ok_lines = np.ones(S, bool)
        ok_lines[still] = False
        for j in still:
            j_fine[j], j_coarse[j] = last[j]
    passed = bool(np.all(ok_lines)) and bool(np.all(finite))
    bad = np.flatnonzero(~ok_lines)
    rows.append(_row("c1_slope_jump", v, passed,
                     (f"slope does not converge under refinement on speed(s) "
                      + ", ".join(f"{speeds[j]:.6g} (fine {j_fine[j]:.3g} vs coarse {j_coarse[j]:.3g})" for j in bad[:4]))
                     if bad.size else
                     f"largest normalised slope jump {v:.3g} at speed {speeds[worst]:.6g} "
                     f"({refine}x coarser: {j_coarse[worst]:.3g})"
                     + (f"; {n_zoomed} line(s) resolved by local refinement" if n_zoomed else "")))

    # 3. choke flow increasing with speed
    if np.all(declared):
        choke = raw_hi
        how = "the family's flow limit"
    else:
        choke = np.full(S, np.nan)
        for j in range(S):
            top = int(np.argmax(np.where(finite[j], p[j], -np.inf)))
            below = np.flatnonzero(p[j, top:] <= 1.0)
            if below.size:
                i = top + int(below[0])
                if i > 0 and p[j, i - 1] != p[j, i]:
                    t = (p[j, i - 1] - 1.0) / (p[j, i - 1] - p[j, i])
                    choke[j] = q[j, i - 1] + t * (q[j, i] - q[j, i - 1])
                else:
                    choke[j] = q[j, i]
            elif declared[j]:
                choke[j] = raw_hi[j]
        how = "the flow where the line reaches Pi = 1"
    with np.errstate(invalid="ignore", divide="ignore"):
        dec = (choke[:-1] - choke[1:]) / np.abs(choke[:-1])
    if np.all(np.isfinite(choke)):
        v = float(max(0.0, np.max(dec))) if S > 1 else 0.0
        rows.append(_row("choke_flow_monotone", v, v <= THRESHOLDS["choke_flow_monotone"],
                         f"choke flow ({how}) from {choke[0]:.6g} at {speeds[0]:.6g} to {choke[-1]:.6g} at "
                         f"{speeds[-1]:.6g}; largest relative decrease {v:.3g}"))
    else:
        rows.append(_row("choke_flow_monotone", float("nan"), False,
                         f"choke flow ({how}) undefined on {int(np.sum(~np.isfinite(choke)))} grid lines"))

    # 6b. bounded
    p_max_map = float(np.max(np.asarray(m.pressure_ratio, float))) if m is not None else None
    p_max = float(np.nanmax(np.where(finite, p, np.nan))) if np.any(finite) else float("nan")
    p_min = float(np.nanmin(np.where(finite, p, np.nan))) if np.any(finite) else float("nan")
    if p_max_map is not None:
        v = p_max / p_max_map
        rows.append(_row("pressure_ratio_bounded", v, bool(np.isfinite(v) and v <= THRESHOLDS["pressure_ratio_bounded"]
                                                          and p_min >= 0.0),
                         f"grid Pi in [{p_min:.4g}, {p_max:.4g}], largest mapped {p_max_map:.4g}"))
    rows.append(_row("non_finite", n_bad, n_bad == 0, msg))
    return rows


# ---- Model I: flow from pressure ratio ------------------------------------------------------------------
def line_tops(m, speeds) -> np.ndarray:
    """``Pi_top(N)`` of each grid speed: the map's zero-slope (top) points interpolated linearly in speed,
    held at the top line's above it, and below the lowest line scaled like the Euler head,
    ``1 + (Pi_top,low - 1) (N / N_low)^2`` (the grid of the Model I physics penalties of
    :func:`jturbo.compressor.mlp.model1_grid`)."""
    from jturbo.compressor.lines import zero_slope_points

    zs = zero_slope_points(m)
    s, p = np.asarray(zs.speed, float), np.asarray(zs.pressure_ratio, float)
    order = np.argsort(s)
    s, p = s[order], p[order]
    speeds = np.asarray(speeds, float)
    return np.where(speeds < s[0], 1.0 + (p[0] - 1.0) * (speeds / s[0]) ** 2, np.interp(speeds, s, p))


def model_i_scores(fit, m, speeds, *, n_flow=N_FLOW, refine=REFINE, cap=None) -> list[dict]:
    """The sanity rows of a Model I fit (flow from pressure ratio), :data:`CHECKS_I` (module docstring)."""
    from jturbo.lab.judge import BOUND_FACTOR, FOLD_TOL

    if m is None:
        raise ValueError("the Model I sanity grid needs the map (its line tops give the pressure-ratio range)")
    speeds = np.asarray(speeds, float)
    q_max = float(np.max(np.asarray(m.mass_flow, float)))
    top = line_tops(m, speeds)
    S, F = speeds.size, int(n_flow)
    t = np.linspace(0.0, 1.0, F)
    r = 1.0 + RATIO_OVERSHOOT * (top - 1.0)[:, None] * t[None, :]
    inside = r <= top[:, None] * (1.0 + 1e-12)
    s = np.broadcast_to(speeds[:, None], r.shape)
    s_cross = np.broadcast_to(speeds[1:, None], (S - 1, F))
    low_speed = float(speeds[0])
    n_eps = 0.1 * low_speed
    s_all = np.concatenate([s.ravel(), s_cross.ravel(), [n_eps, low_speed]])
    r_all = np.concatenate([r.ravel(), r[:-1].ravel(), [1.0, 1.0]])
    q_all = np.asarray(fit.predict_mass_flow(s_all, r_all), float)
    q = q_all[: S * F].reshape(S, F)
    q_next = q_all[S * F: S * F + (S - 1) * F].reshape(S - 1, F)
    q_eps, q_low = q_all[-2], q_all[-1]
    finite = np.isfinite(q)
    eff = None
    if getattr(fit, "has_efficiency", False):
        use = inside & finite & (q > 0)
        eff = np.full(q.shape, np.nan)
        if np.any(use):
            eff[use] = np.asarray(fit.predict_efficiency(s[use], q[use]), float)
    n_bad = int(np.count_nonzero(~np.isfinite(q_all)))
    if eff is not None:
        use = inside & finite & (q > 0)
        n_bad += int(np.count_nonzero(~np.isfinite(eff[use])))
    if n_bad:
        i = int(np.flatnonzero(~np.isfinite(q_all))[0]) if np.any(~np.isfinite(q_all)) else None
        where = (f"flow at speed {s_all[i]:.6g}, pressure ratio {r_all[i]:.6g}" if i is not None
                 else "efficiency at a grid flow")
        msg = f"{n_bad} non-finite values on the grid (first: {where})"
        warnings.warn(f"sanity grid of family '{fit.family.name}': {msg}", SanityWarning, stacklevel=3)
    else:
        msg = "every grid prediction finite"
    rows = []
    # 1. zero speed, Pi = 1: no flow
    v = abs(q_eps) / q_max
    rows.append(_row("zero_flow_zero_speed", v, bool(np.isfinite(v) and v <= THRESHOLDS["zero_flow_zero_speed"]),
                     f"|m(N = {n_eps:.6g}, Pi = 1)| = {abs(q_eps):.6g} ({v:.3g} of the largest mapped flow "
                     f"{q_max:.6g}); m({low_speed:.6g}, 1) = {q_low:.6g}"))
    # 2. monotone branch: flow non-increasing in Pi up to the line's top
    rising = []
    for j in range(S):
        qj = q[j, inside[j]]
        if not np.all(np.isfinite(qj)) or (qj.size > 1 and np.max(np.diff(qj)) > REL_TOL * max(1.0, float(np.max(np.abs(qj))))):
            rising.append(j)
    v = len(rising) / S
    rows.append(_row("stable_branch_monotone", v, v <= 0.0,
                     "flow rises with pressure ratio below the line top on speed(s) "
                     + ", ".join(f"{speeds[j]:.6g}" for j in rising[:6]) if rising
                     else f"all {S} grid lines: flow non-increasing in pressure ratio from 1 to the line top"))
    # 2b. folds: the line turns back (flow rises above its running minimum by > FOLD_TOL of the mapped flow)
    folds = []
    for j in range(S):
        qj = np.where(finite[j], q[j], np.inf)
        rise = np.where(finite[j], q[j] - np.minimum.accumulate(qj), 0.0)
        k = int(np.argmax(rise))
        if rise[k] > FOLD_TOL * q_max:
            folds.append(f"{speeds[j]:.6g} (rise {rise[k]:.3g} by Pi {r[j, k]:.4g})")
    v = len(folds) / S
    rows.append(_row("line_fold", v, v <= 0.0,
                     f"{len(folds)} of {S} grid lines fold back (flow rises with pressure ratio by more than "
                     f"{FOLD_TOL:.0%} of the largest mapped flow): " + "; ".join(folds[:4]) if folds else
                     f"no grid line folds back on Pi in [1, 1 + {RATIO_OVERSHOOT:g} (Pi_top - 1)]"))
    # 4. crossings: at equal pressure ratio the higher speed passes more flow
    crossings = []
    for j in range(S - 1):
        common = inside[j] & (r[j] <= top[j + 1] * (1.0 + 1e-12))
        d = q_next[j] - q[j]
        tol = REL_TOL * np.maximum(1.0, np.abs(q[j]))
        hit = common & ((d < -tol) | ~np.isfinite(d))
        if np.any(hit):
            crossings.append(f"{speeds[j]:.6g}/{speeds[j + 1]:.6g} at pressure ratio {r[j][np.argmax(hit)]:.6g}")
    rows.append(_row("speed_line_crossings", len(crossings), len(crossings) == 0,
                     "higher speed passes less flow than lower speed: " + "; ".join(crossings[:5]) if crossings
                     else f"no crossings among {S} grid lines"))
    # 5. efficiency in (0, 1) at the predicted flows
    if eff is not None:
        use = inside & finite & (q > 0)
        e = eff[use]
        out = ~np.isfinite(e) | (e <= 0.0) | (e >= 1.0)
        v = float(np.mean(out)) if e.size else 0.0
        rng = (f"efficiency in [{np.nanmin(e):.4g}, {np.nanmax(e):.4g}]" if np.any(np.isfinite(e)) else "no finite efficiency")
        rows.append(_row("efficiency_out_of_range", v, v <= 0.0,
                         f"{int(out.sum())} of {out.size} points (forward flow, Pi up to the line top) outside (0, 1); {rng}"))
    # 6a. C1 along the lines, flow against pressure ratio
    r_scale = float(np.max(r))
    q_scale = float(np.nanmax(np.abs(np.where(finite, q, np.nan)))) if np.any(finite) else 1.0
    j_fine, j_coarse, _ = _slope_jumps(r, np.where(finite, q, np.nan), r_scale, q_scale, refine)
    thr = THRESHOLDS["c1_slope_jump"]
    ok_lines = (j_fine <= thr * j_coarse) | (j_fine <= C1_ABS_TOL)
    n_zoomed = int(np.sum(~ok_lines))
    v = float(np.max(j_fine)) if S else 0.0
    if n_zoomed and np.all(finite):
        still, last = _zoom_c1(fit, speeds, r, q, set(np.flatnonzero(~ok_lines).tolist()), r_scale, q_scale, refine,
                               predict=fit.predict_mass_flow)
        ok_lines = np.ones(S, bool)
        ok_lines[still] = False
        for j in still:
            j_fine[j], j_coarse[j] = last[j]
    bad = np.flatnonzero(~ok_lines)
    rows.append(_row("c1_slope_jump", v, bool(np.all(ok_lines)) and bool(np.all(finite)),
                     ("flow slope does not converge under refinement on speed(s) "
                      + ", ".join(f"{speeds[j]:.6g} (fine {j_fine[j]:.3g} vs coarse {j_coarse[j]:.3g})" for j in bad[:4]))
                     if bad.size else f"largest normalised slope jump {v:.3g} (flow against pressure ratio)"
                     + (f"; {n_zoomed} line(s) resolved by local refinement" if n_zoomed else "")))
    # 3. choke flow (the flow at Pi = 1) non-decreasing in speed
    choke = q[:, 0]
    if np.all(np.isfinite(choke)):
        with np.errstate(invalid="ignore", divide="ignore"):
            dec = (choke[:-1] - choke[1:]) / np.abs(choke[:-1])
        v = float(max(0.0, np.nanmax(dec))) if S > 1 else 0.0
        rows.append(_row("choke_flow_monotone", v, v <= THRESHOLDS["choke_flow_monotone"],
                         f"choke flow (the flow at Pi = 1) from {choke[0]:.6g} at {speeds[0]:.6g} to {choke[-1]:.6g} "
                         f"at {speeds[-1]:.6g}; largest relative decrease {v:.3g}"))
    else:
        rows.append(_row("choke_flow_monotone", float("nan"), False,
                         f"choke flow (the flow at Pi = 1) undefined on {int(np.sum(~np.isfinite(choke)))} grid lines"))
    # 6b. bounded: forward flow up to the line top, at most BOUND_FACTOR x the largest mapped flow
    q_hi = float(np.nanmax(np.where(finite, q, np.nan))) if np.any(finite) else float("nan")
    q_lo = float(np.nanmin(np.where(finite & inside, q, np.nan))) if np.any(finite & inside) else float("nan")
    v = q_hi / q_max
    rows.append(_row("flow_bounded", v, bool(np.isfinite(v) and v <= BOUND_FACTOR and q_lo >= -REL_TOL * q_max),
                     f"grid flow up to {q_hi:.4g} ({v:.3g} x the largest mapped {q_max:.4g}; bound {BOUND_FACTOR:g}); "
                     f"smallest flow below the line tops {q_lo:.4g} (must be >= 0)"))
    rows.append(_row("non_finite", n_bad, n_bad == 0, msg))
    return rows
