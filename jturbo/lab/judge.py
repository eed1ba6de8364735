"""Pointwise errors of a fitted model on a map's measured points (spec 08 §8.2), numpy only.

Outputs (``OUTPUTS``), each an error per point:

- ``pressure_ratio`` (compressor families with Model II): ``100 (Pi_pred(N, m) - Pi) / Pi`` [%] at the
  measured corrected speed N and flow m.
- ``mass_flow`` (compressor families with Model I, turbine families): ``100 (m_pred(N, Pi) - m) / m`` [%]
  at the measured speed and pressure (expansion) ratio.
- ``orthogonal_distance``: signed distance from the measured point to the predicted speed line at the
  point's own speed, in normalised coordinates ``x = m / dm``, ``y = Pi / dPi`` where ``dm`` and ``dPi``
  are the spans (max - min) of the measured flow and ratio of the *whole* map (so the measured map is a
  unit square and the number is a percentage of the map's extent, the same for every family and
  protocol of one map) [% of map extent]. The predicted line is sampled at ``N_CURVE`` points over its
  valid range — Model II fits: flow from the family's lower flow limit to its upper limit, capped at
  ``FLOW_CAP`` x the largest mapped flow; Model I fits (and turbines): ratio from ``RATIO_RANGE[0]`` to
  ``RATIO_RANGE[1]`` x the largest mapped ratio — and the distance is the exact distance to that
  polyline (non-finite samples are left out of the polyline; the non-finite values themselves are
  caught by the sanity scores). Sign: + where the predicted line passes above (to the right of) the
  point, like a positive pressure-ratio error.
- ``efficiency``: ``100 (eta_pred(N, m) - eta)`` [percentage points], only at points with a measured
  efficiency > 0 (gas-turbine maps pad with efficiency 0 at ratio <= 1).

Every function returns, per output, ``(errors, valid)``: ``errors`` has one value per map point (NaN where
not evaluated, non-finite where the model returned a non-finite prediction), ``valid`` marks the points
that have a measurement of that output. :func:`summarize` gives the statistics of
:func:`jturbo.lab.metrics.error_stats` (mean signed, population std, RMS, max |e|, n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jturbo.maps import AbstractMap, CompressorMap, TurbineMap
from jturbo.padding import bucket_size

OUTPUTS = ("pressure_ratio", "mass_flow", "orthogonal_distance", "efficiency")
#: what each output's numbers are
UNITS = {"pressure_ratio": "% (relative)", "mass_flow": "% (relative)",
         "orthogonal_distance": "% of the map's normalised extent", "efficiency": "percentage points"}
N_CURVE = 513
FLOW_CAP = 1.5
RATIO_RANGE = (1.0, 1.3)


@dataclass(frozen=True)
class Normalisation:
    """Spans of the measured flow and ratio of a map: the unit square of the orthogonal distance."""

    flow_span: float
    ratio_span: float

    @staticmethod
    def of(m: AbstractMap) -> "Normalisation":
        q, r = np.asarray(m.flow, float), np.asarray(m.ratio, float)
        return Normalisation(float(np.ptp(q)) or float(np.max(np.abs(q))) or 1.0,
                             float(np.ptp(r)) or float(np.max(np.abs(r))) or 1.0)


def summarize(e) -> dict:
    """``{"mean_pct", "std_pct", "rms_pct", "max_pct", "n"}`` of errors ``e`` (same definitions as
    :func:`jturbo.lab.metrics.error_stats`: signed mean, population std (ddof 0), RMS, max |e|)."""
    e = np.asarray(e, float).ravel()
    if e.size == 0:
        return {"mean_pct": np.nan, "std_pct": np.nan, "rms_pct": np.nan, "max_pct": np.nan, "n": 0}
    return {"mean_pct": float(np.mean(e)), "std_pct": float(np.std(e)), "rms_pct": float(np.sqrt(np.mean(e**2))),
            "max_pct": float(np.max(np.abs(e))), "n": int(e.size)}


def polyline_distance(px, py, cx, cy) -> np.ndarray:
    """Distance from points (px, py) (shape (n,)) to polylines (cx, cy) (shape (n, K), one per point).

    Segments with a non-finite end are skipped; a point whose polyline has no finite segment gets NaN.
    """
    px, py = np.asarray(px, float)[:, None], np.asarray(py, float)[:, None]
    ax, ay, bx, by = cx[:, :-1], cy[:, :-1], cx[:, 1:], cy[:, 1:]
    dx, dy = bx - ax, by - ay
    ok = np.isfinite(ax) & np.isfinite(ay) & np.isfinite(bx) & np.isfinite(by)
    L2 = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(L2 > 0, ((px - ax) * dx + (py - ay) * dy) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = np.hypot(px - (ax + t * dx), py - (ay + t * dy))
    d = np.where(ok, d, np.inf)
    out = d.min(axis=1)
    return np.where(np.isfinite(out), out, np.nan)


#: prediction calls are padded to these sizes, so that every map, protocol and figure reuses a few
#: compiled shapes per family (a jitted function recompiles for every new input shape)
PAD_SIZES = (256, 4096, 32768)


def _pad_size(n: int) -> int:
    return bucket_size(n, PAD_SIZES, beyond="multiple")


def predict(fit, method: str, *arrays) -> np.ndarray:
    """``getattr(fit, method)(*arrays)`` on 1-D arrays padded to :data:`PAD_SIZES` (copies of the first
    value), result sliced back; works for any fitted model with vectorised predict methods."""
    arrays = [np.atleast_1d(np.asarray(a, float)).ravel() for a in arrays]
    n = max(a.size for a in arrays)
    arrays = [np.broadcast_to(a, (n,)) if a.size == 1 else a for a in arrays]
    size = _pad_size(n)
    padded = [np.concatenate([a, np.full(size - n, a[0])]) for a in arrays]
    out = getattr(fit, method)(*padded)
    if isinstance(out, tuple):
        return tuple(np.asarray(o, float)[:n] for o in out)
    return np.asarray(out, float)[:n]


def _family(fit):
    return fit.family


def _directions(fit) -> tuple[str, ...]:
    return tuple(fit.family.directions)


def _has_efficiency(fit) -> bool:
    return bool(getattr(fit, "has_efficiency", False))


def _compressor_curves(fit, m: CompressorMap, norm: Normalisation):
    """(signed distance per point as fraction of the normalised extent, the fit's own prediction at every
    point in its direction: ``("pressure_ratio" | "mass_flow", values)``).

    The curves (one per distinct speed) and the own predictions are evaluated in ONE prediction call."""
    speed, q, pr = (np.asarray(a, float) for a in (m.speed, m.mass_flow, m.pressure_ratio))
    n = speed.size
    t = np.linspace(0.0, 1.0, N_CURVE)
    # one curve per distinct speed (points of a line usually share it): the same curves, fewer evaluations
    speeds, line_of = np.unique(speed, return_inverse=True)
    k = speeds.size
    if getattr(fit, "direction", "II") == "II":
        lo, hi = predict(fit, "flow_limits", speeds)
        cap = FLOW_CAP * float(np.max(q))
        lo = np.where(np.isfinite(lo), np.maximum(lo, 0.0), 0.0)
        hi = np.where(np.isfinite(hi), np.minimum(hi, cap), cap)
        hi = np.where(hi > lo, hi, cap)
        cq = lo[:, None] + (hi - lo)[:, None] * t[None, :]
        cs = np.broadcast_to(speeds[:, None], cq.shape)
        both = np.asarray(predict(fit, "predict_pressure_ratio", np.concatenate([speed, cs.ravel()]),
                                  np.concatenate([q, cq.ravel()])), float)
        own, cr = both[:n], both[n:].reshape(k, N_CURVE)
        sign, output = np.sign(own - pr), "pressure_ratio"
    else:
        r_lo, r_hi = RATIO_RANGE[0], RATIO_RANGE[1] * float(np.max(pr))
        cr = np.broadcast_to(r_lo + (r_hi - r_lo) * t[None, :], (k, N_CURVE))
        cs = np.broadcast_to(speeds[:, None], cr.shape)
        both = np.asarray(predict(fit, "predict_mass_flow", np.concatenate([speed, cs.ravel()]),
                                  np.concatenate([pr, cr.ravel()])), float)
        own, cq = both[:n], both[n:].reshape(k, N_CURVE)
        sign, output = np.sign(own - q), "mass_flow"
    cq, cr = cq[line_of], cr[line_of]
    d = polyline_distance(q / norm.flow_span, pr / norm.ratio_span, cq / norm.flow_span, cr / norm.ratio_span)
    d = np.where(np.isfinite(own), d, np.nan)
    return sign * d, (output, own)


def compressor_errors(fit, m: CompressorMap, norm: Normalisation | None = None) -> dict:
    """``{output: (errors, valid)}`` for a fitted compressor model on every point of ``m``."""
    from jturbo.lab.metrics import errors_pct

    norm = norm or Normalisation.of(m)
    speed, q, pr = (np.asarray(a, float) for a in (m.speed, m.mass_flow, m.pressure_ratio))
    n = speed.size
    every = np.ones(n, bool)
    out = {}
    dirs = _directions(fit)
    with np.errstate(invalid="ignore", over="ignore"):
        distance, (own_output, own) = _compressor_curves(fit, m, norm)
        if "II" in dirs:
            p = own if own_output == "pressure_ratio" else predict(fit, "predict_pressure_ratio", speed, q)
            out["pressure_ratio"] = (_errors(errors_pct, np.asarray(p, float), pr, "relative"), every)
        if "I" in dirs:
            p = own if own_output == "mass_flow" else predict(fit, "predict_mass_flow", speed, pr)
            out["mass_flow"] = (_errors(errors_pct, np.asarray(p, float), q, "relative"), every)
        out["orthogonal_distance"] = (100.0 * distance, every)
        if _has_efficiency(fit) and m.efficiency is not None:
            eff = np.asarray(m.efficiency, float)
            ok = eff > 0
            p = np.asarray(predict(fit, "predict_efficiency", speed, q), float)
            e = np.full(n, np.nan)
            e[ok] = _errors(errors_pct, p[ok], eff[ok], "absolute")
            out["efficiency"] = (e, ok)
    return out


def _errors(errors_pct, pred, meas, kind):
    """errors_pct where the prediction is finite, the non-finite prediction kept (so it is seen)."""
    bad = ~np.isfinite(pred)
    e = np.full(pred.shape, np.nan)
    if np.any(~bad):
        e[~bad] = errors_pct(pred[~bad], meas[~bad], kind)
    e[bad] = pred[bad]  # NaN / +-inf stay visible as such
    return e


def _turbine_predict_flow(fit, speed, ratio, vane):
    if vane is None:
        return predict(fit, "predict_mass_flow", speed, ratio)
    return predict(fit, "predict_mass_flow", speed, ratio, vane)


def _turbine_predict_eff(fit, speed, ratio, vane):
    if vane is None:
        return predict(fit, "predict_efficiency", speed, ratio)
    return predict(fit, "predict_efficiency", speed, ratio, vane)


def turbine_errors(fit, m: TurbineMap, norm: Normalisation | None = None) -> dict:
    """``{output: (errors, valid)}`` for a fitted turbine model: flow (relative, at the measured
    expansion ratio), orthogonal distance in normalised (expansion ratio, flow), efficiency (points)."""
    from jturbo.lab.metrics import errors_pct

    norm = norm or Normalisation.of(m)
    speed, q, er = (np.asarray(a, float) for a in (m.speed, m.mass_flow, m.expansion_ratio))
    vane = None if m.vane_position is None else np.asarray(m.vane_position, float)
    n = speed.size
    every = np.ones(n, bool)
    out = {}
    with np.errstate(invalid="ignore", over="ignore"):
        own = _turbine_predict_flow(fit, speed, er, vane)
        out["mass_flow"] = (_errors(errors_pct, own, q, "relative"), every)
        t = np.linspace(0.0, 1.0, N_CURVE)
        r_lo, r_hi = RATIO_RANGE[0] + 1e-3, RATIO_RANGE[1] * float(np.max(er))
        # one curve per distinct (speed, vane position): the same curves, fewer evaluations
        keys, line_of = np.unique(np.stack([speed, speed if vane is None else vane], axis=1), axis=0,
                                  return_inverse=True)
        line_of = np.ravel(line_of)
        k = keys.shape[0]
        cr = np.broadcast_to(r_lo + (r_hi - r_lo) * t[None, :], (k, N_CURVE))
        cs = np.broadcast_to(keys[:, :1], cr.shape)
        cv = None if vane is None else np.broadcast_to(keys[:, 1:], cr.shape).ravel()
        cq = _turbine_predict_flow(fit, cs.ravel(), cr.ravel(), cv).reshape(k, N_CURVE)[line_of]
        cr = cr[line_of]
        d = polyline_distance(er / norm.ratio_span, q / norm.flow_span, cr / norm.ratio_span, cq / norm.flow_span)
        d = np.where(np.isfinite(own), np.sign(own - q) * d, np.nan)
        out["orthogonal_distance"] = (100.0 * d, every)
        if _has_efficiency(fit) and m.efficiency is not None:
            eff = np.asarray(m.efficiency, float)
            ok = eff > 0
            p = _turbine_predict_eff(fit, speed, er, vane)
            e = np.full(n, np.nan)
            e[ok] = _errors(errors_pct, p[ok], eff[ok], "absolute")
            out["efficiency"] = (e, ok)
    return out


def pointwise_errors(fit, m: AbstractMap, norm: Normalisation | None = None) -> dict:
    """Dispatch on the map kind (:func:`compressor_errors` / :func:`turbine_errors`)."""
    if isinstance(m, CompressorMap):
        return compressor_errors(fit, m, norm)
    if isinstance(m, TurbineMap):
        return turbine_errors(fit, m, norm)
    raise TypeError(f"pointwise_errors: expected a CompressorMap or TurbineMap, got {type(m).__name__}")


def supported_outputs(family, kind: str) -> dict[str, str]:
    """``{output: ""}`` for the outputs a family can be judged on, ``{output: reason}`` for the others."""
    out = {}
    if kind == "compressor":
        dirs = tuple(family.directions)
        out["pressure_ratio"] = "" if "II" in dirs else "the family has no Model II (pressure ratio from flow)"
        out["mass_flow"] = "" if "I" in dirs else "the family has no Model I (flow from pressure ratio)"
    else:
        out["pressure_ratio"] = "turbine maps are judged on flow at the measured expansion ratio"
        out["mass_flow"] = ""
    out["orthogonal_distance"] = ""
    out["efficiency"] = ("" if family.predicts_efficiency
                         else "the family does not predict efficiency")
    return out


# ---- the physics grid ------------------------------------------------------------------------------
def compressor_grid(fit, grid) -> dict:
    """A fitted compressor model on a :class:`~jturbo.lab.protocols.PhysicsGrid`.

    Each grid speed line runs over flows ``f * flow_end(N)`` for the grid's ``flow_fractions`` f in [0, 1]
    (flow 0 included), with ``flow_end`` the family's upper flow limit capped at ``grid.flow_cap``.
    Returns ``{"speed": (S,), "flow": (S, F), "pressure_ratio": (S, F), "efficiency": (S, F) or None,
    "flow_end": (S,)}``; Model I-only fits get ``"pressure_ratio"`` None and ``"flow"`` from the model at
    ratios from 1 to the largest grid ratio (key ``"ratio"``).
    """
    speeds = np.asarray(grid.speeds, float)
    f = np.asarray(grid.flow_fractions, float)
    S, F = speeds.size, f.size
    out = {"speed": speeds}
    if "II" in _directions(fit) and getattr(fit, "direction", "II") == "II":
        _, hi = predict(fit, "flow_limits", speeds)
        hi = np.asarray(hi, float)
        end = np.where(np.isfinite(hi), np.minimum(hi, grid.flow_cap), grid.flow_cap)
        end = np.where(end > 0, end, grid.flow_cap)
        q = end[:, None] * f[None, :]
        s = np.broadcast_to(speeds[:, None], q.shape)
        out.update(flow_end=end, flow=q,
                   pressure_ratio=np.asarray(predict(fit, "predict_pressure_ratio", s.ravel(), q.ravel()), float).reshape(S, F))
    else:
        r = 1.0 + (RATIO_RANGE[1] - 1.0) * f
        s = np.broadcast_to(speeds[:, None], (S, F))
        rr = np.broadcast_to(r[None, :], (S, F))
        q = np.asarray(predict(fit, "predict_mass_flow", s.ravel(), rr.ravel()), float).reshape(S, F)
        out.update(flow_end=np.nanmax(np.where(np.isfinite(q), q, np.nan), axis=1), flow=q, ratio=rr,
                   pressure_ratio=None)
    out["efficiency"] = None
    if _has_efficiency(fit):
        qq = np.where(np.isfinite(out["flow"]), out["flow"], 0.0)
        s = np.broadcast_to(speeds[:, None], qq.shape)
        out["efficiency"] = np.asarray(predict(fit, "predict_efficiency", s.ravel(), qq.ravel()), float).reshape(qq.shape)
    return out


def turbine_grid(fit, grid) -> dict:
    """A fitted turbine model on the physics grid: every grid speed (per vane position) x every grid
    expansion ratio. Returns ``{"speed": (S,), "vane": (S,), "ratio": (F,), "flow": (S, F),
    "efficiency": (S, F) or None}``."""
    speeds = np.asarray(grid.speeds, float)
    ratios = np.asarray(grid.ratios, float)
    S, F = speeds.size, ratios.size
    s = np.broadcast_to(speeds[:, None], (S, F)).ravel()
    r = np.broadcast_to(ratios[None, :], (S, F)).ravel()
    v = np.broadcast_to(np.asarray(grid.vanes, float)[:, None], (S, F)).ravel() if grid.vgt else None
    out = {"speed": speeds, "vane": np.asarray(grid.vanes, float), "ratio": ratios,
           "flow": _turbine_predict_flow(fit, s, r, v).reshape(S, F), "efficiency": None, "pressure_ratio": None}
    if _has_efficiency(fit):
        out["efficiency"] = _turbine_predict_eff(fit, s, r, v).reshape(S, F)
    return out


def grid_nonfinite(values: dict) -> tuple[int, int]:
    """(non-finite count, total count) over the array outputs of :func:`compressor_grid` /
    :func:`turbine_grid`."""
    bad = total = 0
    for k in ("flow", "pressure_ratio", "efficiency"):
        a = values.get(k)
        if a is None:
            continue
        a = np.asarray(a, float)
        bad += int(np.sum(~np.isfinite(a)))
        total += int(a.size)
    return bad, total


# ---- degeneracy: predictions that are not usable results ----------------------------------------------
#: A protocol result (family x protocol x output) is *degenerate* when the prediction it judges is not a
#: usable extrapolation, whatever its error statistics say. The checks (each gives a reason):
#:
#: - ``error``: the RMS of the relative pressure-ratio or flow error (or of the orthogonal distance, in %
#:   of the map's extent) exceeds ``DEGENERATE_RMS_PCT`` = 100 %. Rationale: a relative error of 100 %
#:   is a prediction of twice the measured value (or of zero); a line that is off by more than the
#:   measured value itself, on average, says nothing about the map. (The threshold is not tuned to any
#:   map: it is the scale of the quantity itself.)
#: - ``out of bounds``: a prediction at a judged point, or on the predicted line at a judged speed over
#:   the judged range, with pressure ratio <= 0 or > ``BOUND_FACTOR`` (1.5) x the largest mapped one
#:   (the bound of the sanity check ``pressure_ratio_bounded``), flow < 0 or > 1.5 x the largest mapped
#:   flow, efficiency outside (0, 1).
#: - ``non-finite`` predictions on the checked line (at the judged points they already make the row
#:   ``failed``).
#: - ``singularity``: the family's own end of the speed line (``flow_limits``: its pole guard) lies inside
#:   the judged flow range, at a pressure ratio above 1 that the line rises to (a line that ends at Pi = 1
#:   ends at its zero-head flow, and a falling line at a declared end, neither is a singularity): the
#:   prediction beyond it is the guard's saturation, not the model (e.g. the rational flow law of
#:   ``canova`` whose pole k3 moves left of a higher line's flows when extrapolated upward).
#: - ``fold`` (Model I lines, flow from pressure ratio): along the line over the judged pressure ratios
#:   the flow rises again, above its running minimum, by more than ``FOLD_TOL`` (1 %) of
#:   the largest mapped flow: the line turns back (folds or loops) and is no function of flow. (1 % of
#:   the map's flow is the size of a visible kink in the figures; smaller rises are reported by the
#:   sanity check ``stable_branch_monotone`` instead.)
#:
#: The line checks sample each judged speed line at ``N_CHECK`` points over its judged range: Model II
#: from the smallest to the largest judged flow of the line, Model I from its smallest to its largest
#: judged pressure ratio (what a line does outside the judged range is the physics protocol's business:
#: the sanity checks ``line_fold``, ``flow_bounded``, ``pressure_ratio_bounded`` over the whole grid). Only the fitted direction's line is checked (the other output, e.g. Model I flow of a
#: Model II fit through its inverse, gets the error and bound checks at the judged points); the
#: orthogonal distance, measured to that line, is degenerate whenever the fitted output is.
DEGENERATE_RMS_PCT = 100.0
BOUND_FACTOR = 1.5
FOLD_TOL = 0.01
N_CHECK = 129
#: a flow limit whose pressure ratio is above 1 + this, and rising towards it (from ``1 - POLE_STEP`` of
#: the limit), is a singularity (a pole the line rises to), not a zero-head end or a declared line end
POLE_PR_TOL = 1e-3
POLE_STEP = 0.02


def line_validity(x, y, direction: str, flow_max: float, ratio_max: float) -> tuple[int, str]:
    """How far a sampled speed line is valid: ``(n, reason)`` with the first ``n`` samples valid and
    ``reason`` ("" when the whole line is) naming the check that ends it (see the degeneracy notes above).

    ``direction == "II"``: ``x`` flow, ``y`` pressure ratio (ascending flow); ``"I"``: ``x`` pressure ratio
    (ascending), ``y`` flow. A fold ends the valid part at the flow minimum before the rise."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = x.size
    finite = np.isfinite(x) & np.isfinite(y)
    if direction == "II":
        low, high = y <= 0.0, y > BOUND_FACTOR * ratio_max
        what, limit = "pressure ratio", BOUND_FACTOR * ratio_max
    else:
        low, high = y < 0.0, y > BOUND_FACTOR * flow_max
        what, limit = "flow", BOUND_FACTOR * flow_max
    events = []
    bad = np.flatnonzero(~finite)
    if bad.size:
        events.append((int(bad[0]), f"non-finite prediction at {x[bad[0]]:.6g}"))
    for mask, text in ((low, f"{what} <= 0" if direction == "II" else "reverse flow (flow < 0)"),
                       (high, f"{what} above {BOUND_FACTOR:g} x the largest mapped ({limit:.4g})")):
        hit = np.flatnonzero(finite & mask)
        if hit.size:
            i = int(hit[0])
            events.append((i, f"out of bounds: {text} at {x[i]:.6g} ({what} {y[i]:.4g})"))
    if direction == "I" and n > 1:
        yf = np.where(finite, y, np.inf)
        run_min = np.minimum.accumulate(yf)
        rise = np.where(finite, y - run_min, 0.0)
        hit = np.flatnonzero(rise > FOLD_TOL * flow_max)
        if hit.size:
            i = int(hit[0])
            turn = int(np.argmin(yf[: i + 1]))
            events.append((turn + 1, f"fold: the line turns back at pressure ratio {x[turn]:.4g} (flow rises "
                                     f"by {rise[i]:.3g} > {FOLD_TOL:.0%} of the largest mapped flow by {x[i]:.4g})"))
    if not events:
        return n, ""
    i, reason = min(events, key=lambda e: e[0])
    return i, reason


def _unique(items):
    return list(dict.fromkeys(items))


def degeneracy_checks(fit, m: AbstractMap, idx, errs: dict) -> dict[str, list[str]]:
    """Reasons, per output, why the predictions of ``fit`` judged on the map points ``idx`` are degenerate
    (out of bounds at the judged points; for compressors also the line checks of the fitted direction),
    see the notes above; the RMS threshold is applied by the caller to the pooled errors of a protocol.
    ``errs`` is :func:`pointwise_errors` of ``fit``. Empty lists: nothing degenerate."""
    idx = np.asarray(idx, int)
    out = {o: [] for o in errs}
    if idx.size == 0:
        return out
    q_all, r_all = np.asarray(m.flow, float), np.asarray(m.ratio, float)
    flow_max, ratio_max = float(np.max(q_all)), float(np.max(r_all))
    line = np.asarray(m.line)
    bounds = {"pressure_ratio": (r_all, 0.0, BOUND_FACTOR * ratio_max, "pressure ratio"),
              "mass_flow": (q_all, 0.0, BOUND_FACTOR * flow_max, "flow")}
    for o, (meas, lo, hi, what) in bounds.items():
        if o not in errs or (o == "pressure_ratio" and m.kind != "compressor"):
            continue
        e, valid = errs[o]
        sel = idx[valid[idx]]
        with np.errstate(invalid="ignore", over="ignore"):
            pred = meas[sel] * (1.0 + e[sel] / 100.0)
        strict_low = pred <= lo if o == "pressure_ratio" else pred < lo
        bad = np.isfinite(pred) & (strict_low | (pred > hi))
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            out[o].append(f"out of bounds: predicted {what} {pred[k]:.4g} at point {int(sel[k])} (line "
                          f"{int(line[sel[k]])}; allowed {'(' if o == 'pressure_ratio' else '['}0, {hi:.4g}], "
                          f"{BOUND_FACTOR:g} x the largest mapped){'' if bad.sum() == 1 else f', {int(bad.sum())} points'}")
    if "efficiency" in errs and m.efficiency is not None:
        e, valid = errs["efficiency"]
        sel = idx[valid[idx]]
        pred = np.asarray(m.efficiency, float)[sel] + e[sel] / 100.0
        bad = np.isfinite(pred) & ((pred <= 0.0) | (pred >= 1.0))
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            out["efficiency"].append(f"out of bounds: predicted efficiency {pred[k]:.6g} outside (0, 1) at point "
                                     f"{int(sel[k])}{'' if bad.sum() == 1 else f', {int(bad.sum())} points'}")
    if isinstance(m, CompressorMap):
        direction = getattr(fit, "direction", "II")
        own = "pressure_ratio" if direction == "II" else "mass_flow"
        if own in out:
            out[own] += compressor_line_checks(fit, m, idx, direction)
        if own in out and out[own] and "orthogonal_distance" in out:
            out["orthogonal_distance"].append(f"the predicted line is degenerate ({own}: {out[own][0]})")
    return {o: _unique(v) for o, v in out.items()}


def compressor_line_checks(fit, m: CompressorMap, idx, direction: str) -> list[str]:
    """Line checks (non-finite, out of bounds, singularity, fold) of the fitted speed line at the speed of
    every map line with judged points in ``idx``, over the judged range (notes above); one prediction call."""
    q_all, r_all, s_all = (np.asarray(a, float) for a in (m.flow, m.ratio, m.speed))
    flow_max, ratio_max = float(np.max(q_all)), float(np.max(r_all))
    line = np.asarray(m.line)
    lines = np.unique(line[idx])
    speeds = np.array([float(np.mean(s_all[idx][line[idx] == k])) for k in lines])
    t = np.linspace(0.0, 1.0, N_CHECK)
    reasons = []
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        if direction == "II":
            _, hi = predict(fit, "flow_limits", speeds)
            lo = np.array([float(np.min(q_all[idx][line[idx] == k])) for k in lines])
            q_end = np.array([float(np.max(q_all[idx][line[idx] == k])) for k in lines])
            x = lo[:, None] + (q_end - lo)[:, None] * t[None, :]
            hi_f = np.where(np.isfinite(hi), hi, np.inf)
            at_hi = np.where(np.isfinite(hi_f), hi_f, 0.0)
            s = np.broadcast_to(speeds[:, None], x.shape)
            y_all = predict(fit, "predict_pressure_ratio", np.concatenate([s.ravel(), speeds, speeds]),
                            np.concatenate([x.ravel(), at_hi, (1.0 - POLE_STEP) * at_hi]))
            y = y_all[: x.size].reshape(x.shape)
            p_hi, p_before = y_all[x.size: x.size + speeds.size], y_all[x.size + speeds.size:]
        else:
            r_lo = np.array([float(np.min(r_all[idx][line[idx] == k])) for k in lines])
            r_end = np.array([float(np.max(r_all[idx][line[idx] == k])) for k in lines])
            x = r_lo[:, None] + (r_end - r_lo)[:, None] * t[None, :]
            s = np.broadcast_to(speeds[:, None], x.shape)
            y = predict(fit, "predict_mass_flow", s.ravel(), x.ravel()).reshape(x.shape)
    for j, k in enumerate(lines):
        tag = f"line {int(k)} (speed {speeds[j]:.6g})"
        n, why = line_validity(x[j], y[j], direction, flow_max, ratio_max)
        if why:
            reasons.append(f"{tag}: {why}")
        if direction == "II" and np.isfinite(hi_f[j]) and 0.0 < hi_f[j] < q_end[j] and np.isfinite(p_hi[j]) \
                and p_hi[j] > 1.0 + POLE_PR_TOL and p_hi[j] > p_before[j]:
            reasons.append(f"{tag}: singularity: the model's line ends (its flow limit, a pole guard) at flow "
                           f"{hi_f[j]:.4g}, inside the judged flow range up to {q_end[j]:.4g}, at pressure ratio "
                           f"{p_hi[j]:.4g} > 1")
    return reasons
