"""Calibration of the prediction bands, measured by the lab (issue 24; bands: :mod:`jturbo.compressor.bands`).

For every point protocol of a compressor comparison and every fold fit, the 90 % band (level
:data:`LEVEL`) of the fold's fit is evaluated at the fold's judged (held-out) points and compared with the
measurements. Per family and protocol the metrics rows are (``output``; the number in ``value``):

- ``coverage_90``: the fraction of judged points whose measured pressure ratio lies inside the band
  (a calibrated 90 % band gives ~0.90; below: over-confident, above: too wide);
- ``band_width``: the mean full width of the band, ``100 (upper - lower) / Pi`` [% of the measured Pi]
  (sharpness: smaller is better at equal coverage);
- ``interval_score``: the mean interval score of Gneiting & Raftery (2007, eq. 43), a proper score of an
  interval ``[l, u]`` at level ``1 - alpha`` for a measurement ``y``::

      IS = (u - l) + (2/alpha) (l - y) 1{y < l} + (2/alpha) (y - u) 1{y > u}

  in % of the measured Pi (alpha = 0.10): width plus a penalty for every miss, lowest for the band that is
  both calibrated and sharp (``jturbo compare --rank-by interval`` ranks by its mean over the extrapolation
  protocols);
- ``efficiency_coverage_90``, ``efficiency_band_width``, ``efficiency_interval_score``: the same for
  efficiency, in percentage points.

How the discrepancy term of each fold's band is learnt without its held-out points: from the ``loso``
residuals of the comparison (each line's error when its own fold left it out), leaving out the records of
the lines this fold holds out; one coefficient each below, between and above the fold's lines
(:func:`jturbo.compressor.bands.discrepancy_from`: between from the interpolated lines' records, below /
above from those plus the records extrapolated to that side — so ``drop_lowest``, whose own record is the
only one below, extrapolates with the interpolation coefficient scaled by its distance). Those records come from fits that saw the fold's held-out lines as training data (nested refits
would multiply the fits by the number of lines); their residuals never include a held-out point. Without a
``loso`` protocol in the comparison the discrepancy is 0 (said in the rows' ``message``).
Data-driven families (more than :data:`jturbo.compressor.bands.MAX_DELTA_PARAMS` parameters) get the
in-map noise plus the discrepancy in the lab (their ensemble of refits would be nested too).
"""

from __future__ import annotations

import numpy as np

from jturbo.compressor import bands as bd
from jturbo.interrupts import reraise_if_interrupted
from jturbo.maps import AbstractMap, CompressorMap

LEVEL = bd.LEVEL
#: the protocols whose fold fits are judged with bands
BAND_PROTOCOLS = ("in_map", "drop_lowest", "drop_two_lowest", "drop_highest", "loso")


def band_outputs(level: float = LEVEL) -> tuple[str, ...]:
    tag = f"{round(100 * level):d}"
    base = (f"coverage_{tag}", "band_width", "interval_score")
    return base + tuple(f"efficiency_{b}" for b in base)


def interval_score(lo, hi, y, alpha: float) -> np.ndarray:
    """Interval score (Gneiting & Raftery 2007, eq. 43) of ``[lo, hi]`` at level ``1 - alpha`` for ``y``."""
    lo, hi, y = (np.asarray(a, float) for a in (lo, hi, y))
    return (hi - lo) + (2.0 / alpha) * np.maximum(lo - y, 0.0) + (2.0 / alpha) * np.maximum(y - hi, 0.0)


def band_stats(lo, hi, y, scale, level: float = LEVEL) -> dict:
    """``{"coverage", "width", "score", "n"}`` of bands ``[lo, hi]`` for measurements ``y``; width and
    score divided by ``scale`` and times 100 (% of Pi for pressure ratio; scale 1: points for efficiency)."""
    lo, hi, y, scale = (np.asarray(a, float) for a in (lo, hi, y, scale))
    inside = (y >= lo) & (y <= hi)
    return {"coverage": float(np.mean(inside)), "width": float(np.mean(100.0 * (hi - lo) / scale)),
            "score": float(np.mean(100.0 * interval_score(lo, hi, y, 1.0 - level) / scale)), "n": int(y.size)}


def _records(run, m: CompressorMap, level: float) -> dict[int, bd.HeldOut]:
    """``{line: HeldOut}`` from the run's ``loso`` folds (empty without them)."""
    out = {}
    for ff in run.folds.get("loso", []):
        if not ff.ok or len(ff.split.held_out) != 1:
            continue
        out[int(ff.split.held_out[0])] = bd.held_out(ff.fit, m.select(ff.split.fit), m.select(ff.split.judge),
                                                     level=level)
    return out


def _fold_bands(ff, m: CompressorMap, records: dict, level: float):
    """The fold's bands, the discrepancy learnt from the records of the lines it did not hold out."""
    held = set(int(i) for i in ff.split.held_out)
    disc = bd.discrepancy_from([r for i, r in records.items() if i not in held], level)
    return bd.base_bands(ff.fit, m.select(ff.split.fit), level=level, discrepancy=disc), disc


def band_rows(run, m: AbstractMap, plans: dict, level: float = LEVEL, row=None) -> list[dict]:
    """Metrics rows (:func:`jturbo.lab.comparison._row` layout plus ``value``) of the bands of one family
    run (module docstring); none for turbine maps, none for a run that failed (its other rows say why)."""
    if not isinstance(m, CompressorMap) or run.family is None or run.error is not None:
        return []
    outs = band_outputs(level)
    rows = []

    def add(protocol, output, status, message="", value=np.nan, n=0, n_fits=0):
        r = row(run.name, protocol, output, status, message, None, None, n_fits)
        r["value"], r["n"] = value, n
        rows.append(r)

    if "II" not in run.family.directions or run.direction != "II":
        why = "bands are stated on pressure ratio (Model II fits only)"
        for p in (p for p in BAND_PROTOCOLS if p in plans):
            for o in outs:
                add(p, o, "not_applicable", why)
        return rows
    try:
        records = _records(run, m, level)
        rec_msg = "" if records else "no loso protocol in this comparison: discrepancy 0 (in-map noise and parameters only)"
    except Exception as e:  # noqa: BLE001 - a band that cannot be computed is a row saying why
        reraise_if_interrupted(e)
        records, rec_msg = {}, f"the loso residual records raised {type(e).__name__}: {e}"
    for p in BAND_PROTOCOLS:
        plan = plans.get(p)
        if plan is None:
            continue
        if not plan.applicable:
            for o in outs:
                add(p, o, "not_applicable", plan.reason)
            continue
        folds = run.folds.get(p, [])
        if not folds or not all(ff.ok for ff in folds):
            bad = next((ff for ff in folds if not ff.ok), None)
            why = f"{bad.split.label}: {bad.error}" if bad is not None else "no fit"
            for o in outs:
                add(p, o, "failed", f"no band: the fit failed ({why})", n_fits=len(folds))
            continue
        acc = {"pressure_ratio": ([], [], [], []), "efficiency": ([], [], [], [])}
        try:
            for ff in folds:
                b, _ = _fold_bands(ff, m, records, level)
                mj = m.select(ff.split.judge)
                s, q = np.asarray(mj.speed, float), np.asarray(mj.mass_flow, float)
                lo, _, hi = b.pressure_ratio(s, q)
                pr = np.asarray(mj.pressure_ratio, float)
                for a, v in zip(acc["pressure_ratio"], (lo, hi, pr, pr)):
                    a.append(v)
                if "efficiency" in b.state and mj.efficiency is not None:
                    eff = np.asarray(mj.efficiency, float)
                    sel = eff > 0
                    lo, _, hi = b.efficiency(s[sel], q[sel])
                    for a, v in zip(acc["efficiency"], (lo, hi, eff[sel], np.ones(int(sel.sum())))):
                        a.append(v)
        except Exception as e:  # noqa: BLE001
            reraise_if_interrupted(e)
            msg = f"the bands raised {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
            for o in outs:
                add(p, o, "failed", msg, n_fits=len(folds))
            continue
        for key, names in (("pressure_ratio", outs[:3]), ("efficiency", outs[3:])):
            lo, hi, y, scale = (np.concatenate(a) if a else np.zeros(0) for a in acc[key])
            if y.size == 0:
                why = "no efficiency band (the fit or the judged points have no efficiency)"
                for o in names:
                    add(p, o, "not_applicable", why, n_fits=len(folds))
                continue
            st = band_stats(lo, hi, y, scale, level)
            bad = not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))
            status, msg = ("failed", "the band is NaN/inf at some judged points") if bad else ("ok", rec_msg)
            for o, v in zip(names, (st["coverage"], st["width"], st["score"])):
                add(p, o, status, msg, value=v, n=st["n"], n_fits=len(folds))
    return rows
