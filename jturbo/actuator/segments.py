"""Segmented, decimated identification data for the actuator (speed for long experiments, issue 27).

A long experiment (18-40 k samples at 1 kHz) simulated as one piece costs one long sequential ODE solve
per Levenberg-Marquardt Jacobian: ~16 k explicit steps (the step is capped by the stiff rod and end-stop
modes, :func:`jturbo.actuator.wastegate.stable_dtmax`), each carrying ~30 forward-mode tangents. Cut into
windows of ``window_s`` that are simulated side by side (``vmap``, one batched solve), the sequential
depth falls by the number of windows while the arithmetic stays the same, which is what a 2-core CPU
(or an accelerator) runs fast. This is a *multiple-shooting* formulation with the shooting nodes fixed
at the measurements instead of fitted:

- each window starts from the measured state at its first sample: tank and chamber pressure and rod
  position from a local straight-line fit over the first ``fit_s`` (noise averaged, slope respected),
  rod velocity 0, the pump state from the switch-threshold reconstruction of the *whole* tank trace
  (:func:`jturbo.actuator.identify.pump_state_from_tank`), Dahl state 0;
- consecutive windows overlap by ``burn_s`` and the residuals of a window's first ``burn_s`` are masked
  (the start-state error, mostly the unknown velocity, decays within a few time constants of the
  rod/chamber, < 20 ms), so every sample is counted exactly once;
- the initial tank pressures are fixed at their measured values (not nuisance parameters: with one
  per window they would triple the Jacobian's width for no information);
- the measured channels are decimated to ``output_step_s`` *after* anti-alias filtering: the mean over
  the decimation interval centred on each residual time (a boxcar, whose first zero lies at the new
  sampling rate), with the noise level divided by ``sqrt(step)``, so no sample's information is thrown
  away (plain subsampling would use only every step-th sample).

The model is still integrated at the inputs' full rate; only the residual grid and the sequential length
change. A fit on windows is judged on the *free-run* simulation of the whole experiments
(:func:`jturbo.actuator.identify_flexible.evaluate_free_run`), not on the windows.
"""

from __future__ import annotations

import numpy as np

from jturbo.actuator.reference import REFERENCE_CONSTANTS
from jturbo.actuator.wastegate import ActuatorConstants
from jturbo.timeseries import ACTUATOR_INPUTS, TimeSeries


def _line_at_start(t, y, t0, span_s):
    """Value at ``t0`` of the straight line fitted to ``y`` over ``[t0, t0 + span_s]``."""
    w = (t >= t0) & (t <= t0 + span_s)
    if w.sum() < 3:
        return float(y[np.argmin(np.abs(t - t0))])
    c = np.polyfit(t[w] - t0, y[w], 1)
    return float(c[1])


def boxcar_decimate(y, step: int):
    """Centred moving mean of ``step`` samples (edges: shorter windows), same length as ``y``."""
    y = np.asarray(y, float)
    if step <= 1:
        return y.copy()
    c = np.concatenate([[0.0], np.cumsum(y)])
    n = y.size
    i = np.arange(n)
    lo = np.clip(i - step // 2, 0, n)
    hi = np.clip(lo + step, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


def segment_windows(series, *, window_s: float = 2.0, burn_s: float = 0.05, fit_s: float = 0.03,
                    tank_fit_s: float = 0.1, consts: ActuatorConstants = REFERENCE_CONSTANTS):
    """Cut experiments into overlapping windows; returns a list of dicts.

    Each dict: ``ts`` (the window as a :class:`TimeSeries`), ``t_start``/``t_stop`` (its residuals
    count for ``t_start <= t < t_stop``; the last window's ``t_stop`` is inf), ``p_tank0_kPa``,
    ``p_act0_kPa``, ``x0_mm`` (nan where not measured), ``pump0`` and
    ``experiment`` (index of its experiment). An experiment shorter than ``1.5 window_s`` is one window.
    """
    from jturbo.actuator.identify import pump_state_from_tank

    if window_s <= 2 * burn_s:
        raise ValueError(f"window_s = {window_s} s must exceed twice the burn-in ({burn_s} s)")
    out = []
    for e, ts in enumerate(series):
        ts.validate(required=ACTUATOR_INPUTS, path=ts.meta.get("path"))
        t = np.asarray(ts.time_s, float)
        T = t[-1] - t[0]
        n_win = max(1, int(np.floor(T / window_s + 1.0 / 3.0)))
        edges = t[0] + np.arange(n_win + 1) * (T / n_win)
        pump = None
        pt = None
        if "p_tank_Pa" in ts:
            pt = np.asarray(ts["p_tank_Pa"], float) * 1e-3
            pump = pump_state_from_tank(t, pt, consts=consts)[0]
        for w in range(n_win):
            count_from = edges[w]
            start = edges[0] if w == 0 else edges[w] - burn_s
            stop = edges[w + 1]
            i0 = int(np.searchsorted(t, start - 1e-9))
            i1 = int(np.searchsorted(t, stop + 1e-9))
            win = TimeSeries(t[i0:i1], {k: np.asarray(v)[i0:i1] for k, v in ts.channels.items()}, dict(ts.meta))
            t0 = t[i0]
            d = {"ts": win, "t_start": float(count_from), "experiment": e,
                 "t_stop": float(stop) if w < n_win - 1 else np.inf,
                 "p_tank0_kPa": _line_at_start(t, pt, t0, tank_fit_s) if pt is not None else 32.0,
                 "p_act0_kPa": (_line_at_start(t, np.asarray(ts["p_actuator_Pa"], float) * 1e-3, t0, fit_s)
                                if "p_actuator_Pa" in ts else np.nan),
                 "x0_mm": (_line_at_start(t, np.asarray(ts["position_mm"], float), t0, fit_s)
                           if "position_mm" in ts else np.nan),
                 "pump0": float(pump[i0]) if pump is not None else 0.0}
            out.append(d)
    return out


def windowed_dataset(series, *, window_s: float = 2.0, burn_s: float = 0.05, output_step_s: float = 0.005,
                     consts: ActuatorConstants = REFERENCE_CONSTANTS, decimate: bool = True):
    """``(Dataset, DatasetInfo, p_tank0 (W,))`` of the windows of ``series`` (see the module docstring).

    Noise levels are estimated per experiment on the full-rate data (not per window) and, with
    ``decimate``, the residual channels are boxcar-filtered before subsampling and their noise levels
    divided by ``sqrt(step)``.
    """
    import jax.numpy as jnp

    from jturbo.actuator.identify import _SCALE, _STATE_KEYS, noise_std, prepare_dataset

    series = list(series)
    wins = segment_windows(series, window_s=window_s, burn_s=burn_s, consts=consts)
    sig_full = []
    for ts in series:
        sig_full.append([max(noise_std(np.asarray(ts[c], float) * _SCALE[j]), (1e-3, 1e-3, 1e-4)[j])
                         if c in ts else 1.0 for j, c in enumerate(_STATE_KEYS)])
    filtered = []
    for d in wins:
        ts = d["ts"]
        if decimate:
            dt = float(np.median(np.diff(ts.time_s)))
            step = max(1, int(round(output_step_s / dt)))
            ch = {k: (boxcar_decimate(ts[k], step) if k in _STATE_KEYS else np.asarray(ts[k])) for k in ts.channels}
            ts = TimeSeries(ts.time_s, ch, dict(ts.meta))
        filtered.append(ts)
    data, info = prepare_dataset(filtered, output_step_s=output_step_s, consts=consts)
    mask = np.asarray(data.mask).copy()
    t_out = np.asarray(data.t_out)
    sigma = np.asarray(data.sigma).copy()
    for k, d in enumerate(wins):
        mask[k, (t_out[k] < d["t_start"] - 1e-9) | (t_out[k] >= d["t_stop"] - 1e-9), :] = 0.0
        dt = float(np.median(np.diff(d["ts"].time_s)))
        step = max(1, int(round(output_step_s / dt))) if decimate else 1
        sigma[k] = np.asarray(sig_full[d["experiment"]]) / np.sqrt(step)
    data = data._replace(mask=jnp.asarray(mask), sigma=jnp.asarray(sigma),
                         p_act0=jnp.asarray([d["p_act0_kPa"] for d in wins]),
                         x0=jnp.asarray([d["x0_mm"] for d in wins]),
                         pump0=jnp.asarray([d["pump0"] for d in wins]))
    p_tank0 = np.asarray([d["p_tank0_kPa"] for d in wins])
    return data, info, p_tank0
