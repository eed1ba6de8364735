"""The numbers behind the figures of one family (numpy only, no drawing): fitted and extrapolated speed
lines, the lowest line predicted by the ``drop_lowest`` fit, the fitted efficiency field.

:func:`family_curves` is computed right after a family is fitted (inside
:func:`jturbo.lab.compare.compare`, so in the process that traced the family's predictions) and kept in
:attr:`Comparison.curves`; :mod:`jturbo.lab.figures` only draws them. Compressor curves (Model II fits:
flow from the family's lower to its upper flow limit, capped at ``FLOW_CAP`` x the largest mapped flow;
Model I fits: pressure ratio from 1 to 1.3 x the mapped range above 1), at the mapped speeds and at
``EXTRAPOLATION_FRACTIONS`` of the top mapped speed; the efficiency field on ``N_FIELD`` speeds from 10 %
to 100 % of the top speed. Turbine curves: flow, efficiency and U/C against expansion ratio from 1.05 to
1.1 x the largest mapped one, per mapped speed line (with its vane position) and at the same fractions
of the top speed (per vane position).
"""

from __future__ import annotations

import numpy as np

from jturbo.lab.judge import predict

#: extrapolated speed lines, fractions of the top mapped speed (Moraal's 10/30/60 krpm on a ~100 krpm map)
EXTRAPOLATION_FRACTIONS = (0.10, 0.30, 0.60)
N_CURVE = 160
N_FIELD = (48, 80)
FLOW_CAP = 1.25
TURBINE_RATIO_MIN = 1.05


def checked_speed_line(fit, speed: float, flow_cap: float, ratio_top: float, n: int = N_CURVE):
    """``(flow, ratio, cut)`` of a fitted compressor speed line, drawn only where it is valid.

    The line is sampled over its range (Model II: flow from the family's lower to its upper flow limit,
    capped at ``flow_cap``; Model I: pressure ratio from 1 to 1.3 x the mapped range above 1) and ends at
    the first sample that fails :func:`jturbo.lab.judge.line_validity` (non-finite, out of bounds, a
    Model I fold; bounds from the map's largest flow ``flow_cap / FLOW_CAP`` and ratio ``ratio_top``).
    ``cut`` is ``(flow, ratio, reason)`` of the last valid sample when the line was cut there — or when a
    Model II line ends at its flow limit rising to a pressure ratio above 1 (a singularity: the pole
    guard) — else ``None``. A Model I line is cut silently where it turns to reverse flow (above its own
    top, outside the drawn map)."""
    from jturbo.lab.judge import POLE_PR_TOL, line_validity

    lo, hi = predict(fit, "flow_limits", [speed])
    lo = float(lo[0]) if np.isfinite(lo[0]) else 0.0
    declared = bool(np.isfinite(hi[0]))
    hi = float(hi[0]) if declared else flow_cap
    declared = declared and hi < flow_cap
    hi = min(hi, flow_cap)
    if not hi > lo:
        hi, declared = flow_cap, False
    direction = getattr(fit, "direction", "II")
    if direction == "II":
        q = np.linspace(max(lo, 0.0), hi, n)
        r = predict(fit, "predict_pressure_ratio", np.full(n, speed), q)
        x, y = q, r
    else:
        r = np.linspace(1.0, 1.0 + 1.3 * (ratio_top - 1.0), n)
        q = predict(fit, "predict_mass_flow", np.full(n, speed), r)
        x, y = r, q
    k, reason = line_validity(x, y, direction, flow_cap / FLOW_CAP, ratio_top)
    q, r = q[:k], r[:k]
    cut = None
    if reason and k and "reverse flow" not in reason:
        cut = (float(q[-1]), float(r[-1]), reason)
    elif (not reason and direction == "II" and declared and k >= 2 and r[-1] > 1.0 + POLE_PR_TOL
          and r[-1] > r[-2]):
        cut = (float(q[-1]), float(r[-1]), f"singularity: the line ends at the model's flow limit (pole guard) "
                                           f"at pressure ratio {r[-1]:.4g} > 1")
    return q, r, cut


def speed_line(fit, speed: float, flow_cap: float, ratio_top: float, n: int = N_CURVE):
    """(flow, ratio) of a fitted compressor speed line over its valid range (:func:`checked_speed_line`)."""
    q, r, _ = checked_speed_line(fit, speed, flow_cap, ratio_top, n)
    return q, r


def efficiency_field(fit, top_speed: float, flow_cap: float, n_speed: int = N_FIELD[0], n_flow: int = N_FIELD[1]):
    """(Q, R, E) of a Model II fit on speeds from 10 % to 100 % of ``top_speed``; E NaN outside (0, 1)."""
    speeds = np.linspace(EXTRAPOLATION_FRACTIONS[0] * top_speed, top_speed, n_speed)
    lo, hi = predict(fit, "flow_limits", speeds)
    lo = np.where(np.isfinite(lo), np.maximum(lo, 0.0), 0.0)
    hi = np.where(np.isfinite(hi), np.minimum(hi, flow_cap), flow_cap)
    hi = np.where(hi > lo, hi, flow_cap)
    t = np.linspace(0.0, 1.0, n_flow)
    Q = lo[:, None] + (hi - lo)[:, None] * t[None, :]
    S = np.broadcast_to(speeds[:, None], Q.shape)
    R = predict(fit, "predict_pressure_ratio", S.ravel(), Q.ravel()).reshape(Q.shape)
    E = predict(fit, "predict_efficiency", S.ravel(), Q.ravel()).reshape(Q.shape)
    E = np.where(np.isfinite(E) & (E > 0) & (E < 1) & np.isfinite(R), E, np.nan)
    return Q, np.where(np.isfinite(R), R, np.nan), E


def _fold_fit(run, protocol):
    folds = run.folds.get(protocol) if run is not None and run.error is None else None
    return folds[0].fit if folds and folds[0].ok else None


def compressor_curves(run, m) -> dict:
    """``{"mapped": [(speed, q_lo, q_hi, q, r)], "extrapolated": [(fraction, speed, q, r)],
    "drop_lowest": (speed, q, r) or None, "drop_highest": (speed, q, r, cut) or None, "efficiency": (Q, R, E)
    or None, "cuts": [(q, r, reason)]}`` (``cut``: whether the ``drop_highest`` line was cut)
    ({} when not fitted); every line only where valid, ``cuts`` where a line was cut (or ends at a
    singularity), see :func:`checked_speed_line`."""
    fit = _fold_fit(run, "in_map")
    if fit is None:
        return {}
    flow_cap = FLOW_CAP * float(np.max(m.flow))
    ratio_top = float(np.max(m.ratio))
    top = float(np.max(m.line_speeds))
    out = {"mapped": [], "extrapolated": [], "drop_lowest": None, "efficiency": None, "cuts": [],
           "drop_highest": None}

    def line(f, s, what):
        q, r, cut = checked_speed_line(f, s, flow_cap, ratio_top)
        if cut is not None:
            out["cuts"].append((*cut[:2], f"{what}: {cut[2]}"))
        elif q.size == 0:
            out["cuts"].append((np.nan, np.nan, f"{what}: no valid part (not drawn)"))
        return q, r

    for i in range(m.n_lines):
        q_line = np.asarray(m.flow)[m.line_points(i)]
        s = float(m.line_speeds[i])
        out["mapped"].append((s, float(q_line.min()), float(q_line.max()), *line(fit, s, f"line at {s:.6g}")))
    for frac in EXTRAPOLATION_FRACTIONS:
        out["extrapolated"].append((frac, frac * top, *line(fit, frac * top, f"{frac:.0%} of top speed")))
    f_dl = _fold_fit(run, "drop_lowest")
    if f_dl is not None:
        s0 = float(np.min(m.line_speeds))
        out["drop_lowest"] = (s0, *line(f_dl, s0, "drop_lowest prediction"))
    f_dh = _fold_fit(run, "drop_highest")
    if f_dh is not None:  # drawn by the figures only when it was cut (degenerate)
        n_cuts = len(out["cuts"])
        q, r = line(f_dh, top, "drop_highest prediction")
        out["drop_highest"] = (top, q, r, len(out["cuts"]) > n_cuts)
    out["bands"] = band_curves(run, m, fit, out)
    if getattr(fit, "has_efficiency", False) and getattr(fit, "direction", "II") == "II":
        try:
            out["efficiency"] = efficiency_field(fit, top, flow_cap)
        except Exception:  # the islands are decoration: a model that cannot be evaluated still gets lines
            out["efficiency"] = None
    return out


def band_curves(run, m, fit, out: dict) -> dict | None:
    """``{"mapped": [(q, lower, upper)], "extrapolated": [(q, lower, upper)]}``: the 90 % pressure-ratio
    bands of the in-map fit (:mod:`jturbo.compressor.bands`, discrepancy from the run's ``loso`` records,
    :mod:`jturbo.lab.calibration`) along its drawn lines; None for a Model I fit or when the bands cannot
    be computed (the figures then draw the lines without bands)."""
    from jturbo.compressor import bands as bd
    from jturbo.lab import calibration

    if getattr(fit, "direction", "II") != "II" or "II" not in fit.family.directions:
        return None
    try:
        records = calibration._records(run, m, calibration.LEVEL)
        b = bd.base_bands(fit, m, discrepancy=bd.discrepancy_from(list(records.values())))

        def edges(s, q):
            lo, _, hi = b.pressure_ratio(np.full(q.shape, s), q)
            return q, lo, hi

        return {"mapped": [edges(s, q) for s, _, _, q, _ in out["mapped"] if q.size >= 2],
                "extrapolated": [edges(s, q) for _, s, q, _ in out["extrapolated"] if q.size >= 2]}
    except Exception:  # the bands are an addition to the figure: a model without them still gets lines
        return None


def _turbine(fit, what, speed, ratio, vane):
    method = "predict_mass_flow" if what == "flow" else "predict_efficiency"
    return predict(fit, method, speed, ratio) if vane is None else predict(fit, method, speed, ratio, vane)


def turbine_curves(run, m) -> dict:
    """``{"ratio": (K,), "lines": [(speed, vane, q, e, uc)], "extrapolated": [(fraction, speed, vane, q, e,
    uc)], "uc_measured": (n,) or None}`` with e/uc None where the fit has no efficiency / no U/C."""
    fit = _fold_fit(run, "in_map")
    if fit is None:
        return {}
    er = np.asarray(m.expansion_ratio, float)
    r = np.linspace(TURBINE_RATIO_MIN, 1.1 * float(er.max()), N_CURVE)
    has_vane = m.vane_position is not None
    has_eff = bool(getattr(fit, "has_efficiency", False))
    has_uc = callable(getattr(fit, "predict_blade_speed_ratio", None))

    def one(s, v):
        sv = np.full(r.size, s)
        vv = None if v is None else np.full(r.size, v)
        q = _turbine(fit, "flow", sv, r, vv)
        e = _turbine(fit, "eff", sv, r, vv) if has_eff else None
        uc = np.asarray(fit.predict_blade_speed_ratio(sv, r), float) if has_uc else None
        return q, e, uc

    vanes_of_line = np.asarray(m.line_vanes)
    lines = [(float(s), float(vanes_of_line[i]) if has_vane else None, *one(float(s), vanes_of_line[i] if has_vane else None))
             for i, s in enumerate(m.line_speeds)]
    top = float(np.max(m.line_speeds))
    vanes = list(np.unique(vanes_of_line)) if has_vane else [None]
    extra = [(frac, frac * top, None if v is None else float(v), *one(frac * top, v))
             for frac in EXTRAPOLATION_FRACTIONS for v in vanes]
    uc_meas = np.asarray(fit.predict_blade_speed_ratio(m.speed, m.expansion_ratio), float) if has_uc else None
    return {"ratio": r, "lines": lines, "extrapolated": extra, "uc_measured": uc_meas}


def family_curves(run, m) -> dict:
    """:func:`compressor_curves` or :func:`turbine_curves` by map kind ({} for a failed family)."""
    try:
        return compressor_curves(run, m) if m.kind == "compressor" else turbine_curves(run, m)
    except Exception:  # figures then say the family could not be drawn; the metrics are unaffected
        return {}
