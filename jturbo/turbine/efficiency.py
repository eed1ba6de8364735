"""Turbine efficiency as a quadratic in the blade-speed ratio (thesis (2.45)–(2.47), Moraal M54, spec 03 §3.1, §3.5).

For a vane position xi (coefficients ``a(xi) = w(xi) @ A``, :mod:`jturbo.turbine.vane`):

    eta_t = a1 + a2 s + (a3 + a4 s) x + (a5 + a6 s) x^2                         (2.46)

with x = U/C the blade-speed ratio (2.45) (:func:`jturbo.turbine.scales.blade_speed_ratio`) and
s = N / N_ref the speed relative to the top mapped speed line (``scales.speed_ref``), so a2, a4, a6 are
per unit of N/N_ref (divide by N_ref for the source's per-rpm coefficients). ``A`` has shape (B, 6).

Extrapolation in speed. Inside the mapped speed range s is used as it is. Outside, the speed-linear
coefficients are held near their values at the nearest mapped speed: s passes through a smooth clamp
(``soft_floor(s, s_min - 0.1, 0.1)`` and ``soft_cap(s, 1 + 0.1, 0.1)``, the identity on the mapped range,
C2, saturating 0.1 beyond it). A linear speed trend of the parabola's coefficients, extrapolated to 10 %
speed, can flip its curvature and send the efficiency at low U/C above 1; the efficiency curve over U/C
of the lowest mapped line is the physically sensible low-speed extrapolation (U/C is the similarity
parameter of the velocity triangles).

Guards (pure, C^2, identity on any real map): U/C passes through ``soft_cap(x, 3, 0.5)`` (identity below
2.5; U/C -> inf at expansion ratio -> 1 would otherwise make the quadratic infinite), and the result
through ``soft_unit`` (a smooth map onto (0, 1) that is the identity to < 1e-4 points between 0.05 and
0.95), so the efficiency stays in [0, 1] everywhere (spec 03 §3.6; it reaches 0 in floating point where
the parabola is far below 0, e.g. at U/C -> 0, where the physical efficiency vanishes with the blade speed).

Fitting: the model is linear in A, so the initial guess is the weighted linear least-squares solution,
and :func:`fit_efficiency` refines it with :func:`jturbo.fitting.least_squares` (it gives the covariance).
For fixed speed the efficiency is an inverted parabola in U/C (Moraal M54): mapped lines often span only
U/C ~ 0.55–0.7, where the curvature is poorly determined, and a speed-linear curvature can then turn
positive (a convex parabola, efficiency rising towards 1 away from the map). The fit therefore keeps the
curvature -(a5 + a6 s) >= ``min_curvature`` (0.5 per (U/C)^2; real turbines show ~1–2) at every vane
position and at both ends of the clamped speed range, by the penalty residuals
``10 relu(a5 + a6 s + min_curvature)``; where the data satisfy it the penalty is inactive and the fit is
the unconstrained least-squares solution; where it acts, the fit notes say so. Coefficients the data cannot determine (e.g. the
speed terms of a vane position mapped at one speed only) are found by a rank-revealing QR and held at 0,
with a note. Efficiency points <= 0 (padding of gas-turbine maps) get weight 0; the low-expansion-ratio
option (:func:`efficiency_weights`) down-weights or excludes the points a heat-transfer artefact biases
(Moraal, "Heat transfer effects"; spec 03 §3.5).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from jturbo.guards import soft_cap, soft_floor, soft_unit
from jturbo.turbine import scales as sc
from jturbo.turbine import vane as vb

N_TERMS = 6
TERM_NAMES = ("a1", "a2*s", "a3*x", "a4*s*x", "a5*x^2", "a6*s*x^2")
#: smallest curvature -(a5 + a6 s) of the inverted parabola kept by the fit, and the penalty weight
MIN_CURVATURE = 0.5
CURVATURE_WEIGHT = 10.0
UC_CAP = 3.0
UC_CAP_WIDTH = 0.5
SPEED_CLAMP = 0.1


def clamped_speed(scales: sc.TurbineScales, speed):
    """s = N / N_ref, identity on the mapped range, smoothly held within 0.1 beyond it (module docstring)."""
    s = speed / scales.speed_ref
    s_lo = scales.speed_min / scales.speed_ref
    s = soft_floor(s, s_lo - SPEED_CLAMP, SPEED_CLAMP)
    return soft_cap(s, 1.0 + SPEED_CLAMP, SPEED_CLAMP)


def features(scales: sc.TurbineScales, speed, expansion_ratio):
    """The six terms [1, s, x, s x, x^2, s x^2] of (2.46) at one point (s clamped N/N_ref, x = capped U/C)."""
    s = clamped_speed(scales, speed)
    x = soft_cap(sc.blade_speed_ratio(scales, speed, expansion_ratio), UC_CAP, UC_CAP_WIDTH)
    return jnp.stack([jnp.ones_like(x), s, x, s * x, x * x, s * x * x])


def efficiency_from_features(a_row, feats):
    """eta = soft_unit(feats @ a_row), spec (2.46) with the (0, 1) guard."""
    return soft_unit(jnp.dot(feats, a_row))


def efficiency(a, mode: str, degree: int, scales: sc.TurbineScales, speed, expansion_ratio, vane):
    """Turbine efficiency [-] at one point, spec (2.46)–(2.47); ``a`` (B, 6)."""
    w = vb.basis(mode, degree, scales.vanes, vane)
    return efficiency_from_features(w @ a, features(scales, speed, expansion_ratio))


def curvature(a_rows, s):
    """Coefficient of x^2 in (2.46), a5 + a6 s, for coefficient rows (K, 6) at speeds s (S,): (K, S)."""
    return a_rows[:, 4:5] + a_rows[:, 5:6] * s[None, :]


def eff_residual(p, data):
    """Efficiency errors (fraction) per point, then the inverted-parabola penalties.

    ``p = {"a": (B, 6)}``; data: ``X`` (n, 6) features, ``W`` (n, B) basis rows, ``eta`` (n,); ``Wk`` (K, B)
    basis rows of the measured vane positions, ``s_k`` (2,) the ends of the (clamped) speed range,
    ``kappa_min`` and ``lam``: penalty ``lam * relu(a5 + a6 s + kappa_min)`` at each vane and end.
    """
    pred = soft_unit(jnp.sum(data["X"] * (data["W"] @ p["a"]), axis=-1))
    kappa = curvature(data["Wk"] @ p["a"], data["s_k"])
    return jnp.concatenate([pred - data["eta"], data["lam"] * jnp.maximum(kappa + data["kappa_min"], 0.0).ravel()])


def efficiency_weights(expansion_ratio, efficiency, cutoff: float | None, low_weight: float) -> np.ndarray:
    """Weight of each efficiency point: 0 where efficiency <= 0, ``low_weight`` where beta < ``cutoff``.

    ``cutoff=None`` keeps every point at weight 1 (the option is off).
    """
    eff = np.asarray(efficiency, float)
    w = (eff > 0).astype(float)
    if cutoff is not None:
        w = np.where(np.asarray(expansion_ratio, float) < cutoff, w * low_weight, w)
    return w


_features_batch = jax.jit(jax.vmap(features, in_axes=(None, 0, 0)))


def design(scales, speed, expansion_ratio, vane, mode: str, degree: int):
    """Per-point features X (n, 6) and basis rows W (n, B) (numpy, through the pure functions above).

    Pass arrays padded to a few fixed sizes (:func:`jturbo.turbine.base.padded_points`): the batched
    functions are compiled once per size.
    """
    X = np.asarray(_features_batch(scales, jnp.asarray(speed, float), jnp.asarray(expansion_ratio, float)))
    W = vb.basis_rows(mode, degree, scales.vanes, vane)
    return X, W


def linear_solution(X, W, eta, weights, rtol: float = 1e-9):
    """Weighted linear least squares of the unguarded (2.46): (A (B, 6), free mask (B, 6), n_fixed).

    Columns of the Kronecker design W_b X_i that the data do not determine (relative pivot below
    ``rtol`` in a column-pivoted QR) are held at 0 (mask False).
    """
    B = W.shape[1]
    D = (W[:, :, None] * X[:, None, :]).reshape(X.shape[0], B * N_TERMS)
    sw = np.sqrt(np.asarray(weights, float))
    Dw, y = D * sw[:, None], np.asarray(eta, float) * sw
    col = np.linalg.norm(Dw, axis=0)
    scale = np.where(col > 0, col, 1.0)
    _, R, piv = scipy.linalg.qr(Dw / scale, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > rtol * (diag[0] if diag.size and diag[0] > 0 else 1.0)))
    keep = np.sort(piv[:rank])
    coef = np.zeros(B * N_TERMS)
    if rank:
        sol, *_ = np.linalg.lstsq(Dw[:, keep], y, rcond=None)
        coef[keep] = sol
    free = np.zeros(B * N_TERMS, bool)
    free[keep] = True
    return coef.reshape(B, N_TERMS), free.reshape(B, N_TERMS), B * N_TERMS - rank


def speed_range_ends(scales: sc.TurbineScales) -> np.ndarray:
    """The two ends of the clamped relative speed range: s_min - 0.1 and 1 + 0.1 (see :func:`clamped_speed`)."""
    return np.array([scales.speed_min / scales.speed_ref - SPEED_CLAMP, 1.0 + SPEED_CLAMP])


def fit_efficiency(scales, speed, expansion_ratio, vane, eta, weights, mode: str, degree: int, *,
                   min_curvature: float | None = MIN_CURVATURE, max_steps: int = 50, **lsq):
    """Least squares of spec (2.46) over all points (see module docstring).

    Returns ``(A, FitResult, notes)``; ``weights`` are per point (0 = excluded, e.g. padding).
    ``min_curvature`` (None: off): the parabola in U/C is kept inverted with curvature >= this at every vane
    position and speed of the clamped range, by a penalty of weight ``CURVATURE_WEIGHT`` (the curvature is
    linear in s, so the two ends of the range suffice).
    """
    from jturbo.fitting import SolverOptions, least_squares

    X, W = design(scales, speed, expansion_ratio, vane, mode, degree)
    a0, free, n_fixed = linear_solution(X, W, eta, weights)
    notes = []
    if n_fixed:
        names = [f"row {b} {TERM_NAMES[i]}" for b in range(a0.shape[0]) for i in range(N_TERMS) if not free[b, i]]
        notes.append("efficiency: the data do not determine " + ", ".join(names) + "; held at 0")
    Wk = vb.basis_rows(mode, degree, scales.vanes, scales.vanes)
    s_k = speed_range_ends(scales)
    on = min_curvature is not None
    data = {"X": jnp.asarray(X), "W": jnp.asarray(W), "eta": jnp.asarray(eta, float), "Wk": jnp.asarray(Wk),
            "s_k": jnp.asarray(s_k), "kappa_min": jnp.asarray(float(min_curvature) if on else 0.0),
            "lam": jnp.asarray(CURVATURE_WEIGHT if on else 0.0)}
    w = np.concatenate([np.asarray(weights, float), np.ones(Wk.shape[0] * s_k.size)])
    res = least_squares(eff_residual, {"a": jnp.asarray(a0)}, data, weights=jnp.asarray(w),
                        free={"a": np.asarray(free)} if n_fixed else None,
                        options=SolverOptions.from_keywords(max_steps=max_steps, **lsq))
    a = np.asarray(res.params["a"])
    if on:
        k0 = np.asarray(curvature(Wk @ a0, s_k))
        if np.any(k0 > -float(min_curvature)):
            k1 = np.asarray(curvature(Wk @ a, s_k))
            notes.append(f"efficiency: the unconstrained parabola in U/C is not inverted with curvature >= "
                         f"{min_curvature:g} everywhere (curvature {(-k0).min():.3g} at worst); kept inverted by the "
                         f"penalty (curvature now >= {(-k1).min():.3g})")
    return a, res, notes
