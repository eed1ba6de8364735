"""Numeric checks of spec 02 §2.8 items 1, 2, 4, 5, 6 for a fitted compressor family (test helper).

Each check returns ``(ok, detail)``; the tests assert ``ok`` and print ``detail`` on failure. They act on
a :class:`jturbo.compressor.CompressorFit` only through its public predictions, flow limits and JAX
derivatives, so they are independent of how a family is written.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def extrapolation_speeds(m, low: float = 20000.0, n: int = 8) -> np.ndarray:
    """From ``low`` (20 krpm, in the map's unit) up to the top mapped speed."""
    top = float(np.max(m.speed))
    return np.linspace(low, top, n)


def valid_flows(fit, speed: float, n: int = 200, frac: float = 1.0) -> np.ndarray:
    _, hi = fit.flow_limits(speed)
    return np.linspace(0.0, frac * float(hi[0]), n)


def item1_zero_flow_zero_speed(fit, m) -> tuple[bool, str]:
    """Pi -> 1 as flow -> 0 and speed -> 0: Pi(N, 0) - 1 shrinks monotonically with N, ~N², and is 0 at N = 0."""
    top = float(np.max(m.speed))
    speeds = top * np.array([0.5, 0.2, 0.1, 0.03, 0.01, 1e-3])
    pr0 = fit.predict_pressure_ratio(speeds, np.zeros_like(speeds)) - 1.0
    at_zero = float(fit.predict_pressure_ratio(0.0, 0.0)) - 1.0
    ok = bool(np.all(np.isfinite(pr0)) and np.all(np.diff(np.abs(pr0)) < 0) and abs(pr0[-1]) < 1e-4
              and abs(at_zero) < 1e-9)
    return ok, f"Pi(N, 0) - 1 at N/N_top = 0.5 .. 1e-3: {pr0}; at N = 0: {at_zero}"


def item2_non_increasing(fit, speeds, right_of=None) -> tuple[bool, str]:
    """On each speed line, dPi/dm <= 0 over the valid range (right of ``right_of(speed)`` if given)."""
    bad = []
    for s in speeds:
        q = valid_flows(fit, s)
        if right_of is not None:
            q = q[q >= right_of(s)]
        if q.size < 2:
            continue
        pr = fit.predict_pressure_ratio(np.full_like(q, s), q)
        d = np.diff(pr)
        tol = 1e-12 * np.max(np.abs(pr))
        if np.any(d > tol):
            bad.append(f"{s:.6g} (max rise {d.max():.3g})")
    return not bad, "pressure ratio rises with flow on line(s) " + ", ".join(bad)


def item4_no_crossing(fit, speeds) -> tuple[bool, str]:
    """Successive speed lines: the lower speed's pressure ratio lies below the higher's on their common range."""
    bad = []
    for s0, s1 in zip(speeds[:-1], speeds[1:]):
        hi = min(float(fit.flow_limits(s0)[1][0]), float(fit.flow_limits(s1)[1][0]))
        q = np.linspace(0.0, hi, 200)
        p0 = fit.predict_pressure_ratio(np.full_like(q, s0), q)
        p1 = fit.predict_pressure_ratio(np.full_like(q, s1), q)
        if np.any(p0 >= p1):
            i = int(np.argmax(p0 - p1))
            bad.append(f"{s0:.6g}/{s1:.6g} at flow {q[i]:.4g}")
    return not bad, "speed lines cross: " + ", ".join(bad)


def item5_efficiency(fit, speeds) -> tuple[bool, str]:
    """0 < eta < 1 on every line, and eta rises to one peak and then falls (at most one sign change of deta/dm)."""
    bad = []
    for s in speeds:
        q = valid_flows(fit, s)[1:]
        eta = fit.predict_efficiency(np.full_like(q, s), q)
        if not (np.all(np.isfinite(eta)) and np.all(eta > 0) and np.all(eta < 1)):
            bad.append(f"{s:.6g}: eta in [{np.min(eta):.4g}, {np.max(eta):.4g}]")
            continue
        d = np.sign(np.diff(eta))
        d = d[d != 0]
        changes = int(np.sum(d[1:] != d[:-1]))
        if changes > 1 or (changes == 1 and d[0] < 0):
            bad.append(f"{s:.6g}: {changes} change(s) of slope sign, first slope {d[0]:+.0f}")
    return not bad, "efficiency not in (0, 1) or not single-peaked on: " + ", ".join(bad)


def _derivative_jump_vanishes(dfun, params, scales, s, q, g, levels: int = 4) -> tuple[bool, list]:
    """Zoom into the largest jump of the derivative g(q): for a C¹ function the largest jump between
    neighbours shrinks with the spacing (here ~40x per zoom, 4000 points on +-50 spacings around it); a
    kink keeps it. True if the jump falls below 20 % of the previous level's at every zoom, or is
    negligible: a slope change that moves the value by less than 1e-9 over the whole flow range."""
    span = float(q[-1] - q[0])
    jumps = [float(np.max(np.abs(np.diff(g))))]
    if jumps[0] * span < 1e-9:
        return True, jumps
    for _ in range(levels):
        i = int(np.argmax(np.abs(np.diff(g))))
        h = float(q[1] - q[0])
        centre = 0.5 * float(q[i] + q[i + 1])
        q = jnp.linspace(centre - 50 * h, centre + 50 * h, 4000)
        g = np.asarray(dfun(params, scales, jnp.full_like(q, s), q)[1])
        jumps.append(float(np.max(np.abs(np.diff(g)))))
        if jumps[-1] > 0.2 * jumps[-2]:
            return False, jumps
        if jumps[-1] <= 1e-9 * (np.max(np.abs(g)) + 1e-300):
            break
    return True, jumps


def item6_bounded_c1(fit, speeds, flow_scale: float, outputs=("pressure_ratio", "efficiency"),
                     zero_speed_outputs=("pressure_ratio",)) -> tuple[bool, str]:
    """Bounded (|value| < 1e3, finite, finite derivative) from zero flow to 2x the flow limit of each line
    (at speed 0, to 2 x ``flow_scale``), and C¹ there: the largest jump of the derivative between
    neighbouring points of a 4000-point grid must vanish under zooming (:func:`_derivative_jump_vanishes`).
    At speed 0 only ``zero_speed_outputs`` are tested for C¹, the others for boundedness: efficiency is a
    function of Phi = m/N and has no C¹ limit in m at N = 0.
    """
    fam, params, scales = fit.family, fit.params, fit.scales
    bad = []
    for out in outputs:
        if out == "efficiency" and not fit.has_efficiency:
            continue
        fn = getattr(fam, out)
        dfun = jax.jit(jax.vmap(jax.value_and_grad(fn, argnums=3), in_axes=(None, None, 0, 0)))
        for s in list(speeds) + [0.0]:
            hi = float(fit.flow_limits(s)[1][0]) if s > 0 else float(flow_scale)
            q = jnp.linspace(0.0, 2.0 * hi, 4000)
            sp = jnp.full_like(q, s)
            v, g = (np.asarray(a) for a in dfun(params, scales, sp, q))
            if not (np.all(np.isfinite(v)) and np.all(np.isfinite(g))):
                bad.append(f"{out} at speed {s:.6g}: non-finite value or derivative")
                continue
            if np.max(np.abs(v)) > 1e3:
                bad.append(f"{out} at speed {s:.6g}: |value| up to {np.max(np.abs(v)):.3g}")
                continue
            if s == 0.0 and out not in zero_speed_outputs:
                continue
            ok, jumps = _derivative_jump_vanishes(dfun, params, scales, s, q, g)
            if not ok:
                bad.append(f"{out} at speed {s:.6g}: derivative jump does not vanish when zooming: "
                           f"{np.array2string(np.asarray(jumps), precision=3)}")
    return not bad, "; ".join(bad)
