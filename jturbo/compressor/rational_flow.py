"""The rational head–flow form shared by Canova and Jensen & Kristensen, with its pole guarded.

Flow model (spec (2.40)–(2.41), Moraal M27):

    Psi = (k1 + k2 Phi) / (k3 - Phi),     k_i = k_i1 + k_i2 Ma          (i = 1, 2, 3)

with Ma, Phi, Psi the tip Mach number, flow coefficient and head parameter of spec (2.37)–(2.39)
(:mod:`jturbo.compressor.scales`). Written as a hyperbola, ``Psi = -k2 - A / (k3 - Phi)`` with
``A = -(k1 + k2 k3)``: for ``A > 0`` the speed line falls monotonically, from the zero-flow head
``Psi(0) = k1/k3`` through zero head (pressure ratio 1) at ``Phi_0 = -k1/k2`` to ``-inf`` at the pole
``Phi = k3``. Model I (spec, Moraal M29) is the closed-form inverse ``Phi = (k3 Psi - k1)/(k2 + Psi)``.

Parameters (physical, the spec's): ``{"k1": [k11, k12], "k2": [k21, k22], "k3": [k31, k32]}`` [-].

Guards (never cross the pole; bounded and C² everywhere, spec 02 §2.2 and §2.8 item 6):

- Model II: the flow coefficient is passed through ``soft_cap(Phi, k3 - POLE_MARGIN |k3|, POLE_WINDOW |k3|)``
  (:mod:`jturbo.guards`): exactly (2.40) for ``Phi <= k3 (1 - POLE_MARGIN - POLE_WINDOW)``,
  beyond it the flow used by (2.40) saturates smoothly just left of the pole, so the pressure ratio
  levels off instead of diverging. The term ``1 + Psi U²/(2 cp T_ref)`` is floored smoothly at
  ``PR_FLOOR**((k-1)/k)`` (so ``Pi >= PR_FLOOR``, never NaN) — this only acts far right of the
  zero-head point, where ``Pi < 0.4``.
- Model I: the head is capped smoothly half-way between the zero-flow head ``k1/k3`` and the asymptote
  ``-k2`` (inverse singular there): above the zero-flow pressure ratio the model returns bounded reverse
  (negative) flow. The inverse is exact for every pressure ratio below the cap, in particular on the
  whole mapped line (``A > 0`` required: a rising speed line has no physical Model I branch; fits report it).
- Speed is floored at ``SPEED_FLOOR`` map units so that speed 0 returns the zero-speed limit (Pi = 1,
  flow 0) instead of 0/0.

Valid range of a speed line (:func:`flow_limits`): from zero flow to the zero-head flow ``Phi_0``
(pressure ratio 1; right of it (2.44) efficiency would be negative) or to the start of the pole guard,
whichever is smaller.

Fitting keeps the pole right of every mapped point by construction (:func:`k3_from_internal`): with anchors
``(Ma_j, y_j)`` — ``y_j = (1 + fit_margin) max Phi`` of mapped line ``j``, plus ``(0, eps)`` and
``(Ma_ext, eps)`` so that ``k3 > 0`` on the whole extrapolation range ``[0, Ma_ext]`` (Moraal's constraint) —

    k32 = s,    k31 = tau logsumexp((y_j - s Ma_j) / tau) + gap_scale softplus(g)

so ``k3(Ma_j) > y_j`` for every anchor and every (s, g) (the smooth max is an upper bound of the max).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp

from jturbo.arrays import array_namespace
from jturbo.compressor import scales as sc
from jturbo.guards import soft_cap, soft_floor

#: relative distance of the pole guard's saturation level from the pole (Phi_cap = k3 (1 - margin))
POLE_MARGIN = 0.005
#: relative width of the pole guard's transition (identity below k3 (1 - POLE_MARGIN - POLE_WINDOW))
POLE_WINDOW = 0.005
#: smallest pressure ratio Model II returns (smooth floor; acts only far beyond the zero-head point)
PR_FLOOR = 0.3
#: width of the smooth floor on 1 + Psi U^2/(2 cp T_ref)
BASE_WINDOW = 0.05
#: speeds below this (map units) are evaluated at it: the zero-speed limit without 0/0
SPEED_FLOOR = 1e-6
_TINY = 1e-12


def coefficients(flow: dict, ma):
    """k1, k2, k3 at tip Mach number ``ma``: k_i = k_i1 + k_i2 Ma, spec (2.41)."""
    k1 = flow["k1"][0] + flow["k1"][1] * ma
    k2 = flow["k2"][0] + flow["k2"][1] * ma
    k3 = flow["k3"][0] + flow["k3"][1] * ma
    return k1, k2, k3


def head(k1, k2, k3, phi):
    """Psi = (k1 + k2 Phi)/(k3 - Phi), spec (2.40) (no guard)."""
    return (k1 + k2 * phi) / (k3 - phi)


def flow_coefficient_of_head(k1, k2, k3, psi):
    """Phi = (k3 Psi - k1)/(k2 + Psi), the Model I inverse of (2.40) (no guard)."""
    return (k3 * psi - k1) / (k2 + psi)


def pole_guard(k3):
    """(saturation level, width) of the Model II flow guard left of the pole Phi = k3."""
    a = jnp.abs(k3)
    return k3 - POLE_MARGIN * a - _TINY, POLE_WINDOW * a + _TINY


def safe_speed(speed):
    return jnp.maximum(speed, SPEED_FLOOR)


def guarded_phi(flow: dict, scales, speed, mass_flow):
    """(Phi after the pole guard, Ma, (k1, k2, k3)) at a corrected speed and flow."""
    s = safe_speed(speed)
    ma = sc.mach(scales, s)
    k1, k2, k3 = coefficients(flow, ma)
    phi = sc.flow_coefficient(scales, s, mass_flow)
    cap, w = pole_guard(k3)
    return soft_cap(phi, cap, w), ma, (k1, k2, k3)


def ratio_from_head(scales, speed, psi):
    """Pi = (1 + Psi U²/(2 cp T_ref))^(k/(k-1)) (inverse of spec (2.39)) with the smooth floor PR_FLOOR."""
    u = sc.tip_speed(scales, speed)
    x = (scales.k - 1.0) / scales.k
    base = 1.0 + psi * u**2 / (2.0 * scales.cp * scales.T_ref_K)
    base = soft_floor(base, PR_FLOOR**x, BASE_WINDOW)
    return base ** (1.0 / x)


def pressure_ratio(flow: dict, scales, speed, mass_flow):
    """Model II pressure ratio [-] at corrected speed [map unit] and corrected flow [map unit], guarded."""
    phi, _, (k1, k2, k3) = guarded_phi(flow, scales, speed, mass_flow)
    return ratio_from_head(scales, safe_speed(speed), head(k1, k2, k3, phi))


def mass_flow(flow: dict, scales, speed, pressure_ratio):
    """Model I corrected flow [map unit] at corrected speed and pressure ratio (closed-form inverse, guarded)."""
    s = safe_speed(speed)
    ma = sc.mach(scales, s)
    k1, k2, k3 = coefficients(flow, ma)
    psi = sc.head_parameter(scales, s, pressure_ratio)
    k3s = jnp.maximum(k3, _TINY)
    a_pos = jnp.maximum(-(k1 + k2 * k3), 0.0)
    psi0 = k1 / k3s
    cap = psi0 + 0.5 * a_pos / k3s
    w = 0.25 * a_pos / k3s + _TINY
    psi_e = soft_cap(psi, cap, w)
    den = jnp.minimum(k2 + psi_e, -_TINY)
    phi = (k3 * psi_e - k1) / den
    return sc.mass_flow_from_phi(scales, s, phi)


def flow_limits(flow: dict, scales, speed):
    """(0, highest valid flow) of the speed line at ``speed`` [map unit] (see module docstring)."""
    s = safe_speed(speed)
    ma = sc.mach(scales, s)
    k1, k2, k3 = coefficients(flow, ma)
    cap, w = pole_guard(k3)
    pole_end = cap - w
    k2s = jnp.where(k2 < 0, k2, -1.0)
    zero_head = -k1 / k2s
    end = jnp.where(k2 < 0, jnp.minimum(zero_head, pole_end), jnp.where(k1 > 0, pole_end, 0.0))
    end = jnp.maximum(end, 0.0)
    hi = sc.mass_flow_from_phi(scales, s, end)
    hi = jnp.where(speed > 0, hi, 0.0)
    return jnp.zeros_like(hi), hi


#: width of the efficiency models' flow guard, as a fraction of the valid flow range
EFF_FLOW_WINDOW = 0.05


def efficiency_flow(flow: dict, scales, speed, mass_flow):
    """The flow at which the efficiency models are evaluated: ``mass_flow`` on the whole valid range
    [0, hi] (:func:`flow_limits`), smoothly saturating at ``hi (1 + EFF_FLOW_WINDOW)`` beyond it
    (:func:`jturbo.guards.soft_cap` starting at hi). Beyond the zero-head flow the pressure
    ratio is below 1 and the efficiency definitions lose their meaning; the guard keeps efficiency bounded
    and C² there (spec 02 §2.8 items 5, 6) instead of following the power polynomial to a sign change."""
    _, hi = flow_limits(flow, scales, speed)
    w = EFF_FLOW_WINDOW * hi + 1e-12
    return soft_cap(mass_flow, hi + w, w)


def pole_limited(flow: dict, scales, speed):
    """True where the pole guard (not the zero-head point) ends the valid range of the speed line."""
    ma = sc.mach(scales, safe_speed(speed))
    k1, k2, k3 = coefficients(flow, ma)
    cap, w = pole_guard(k3)
    k2s = jnp.where(k2 < 0, k2, -1.0)
    return jnp.where(k2 < 0, -k1 / k2s >= cap - w, k1 > 0)


# ---- fit-time reparametrisation of k3 (numpy set-up, JAX map) ------------------------------------------
#: padded number of pole anchors (compile once for maps with up to ANCHOR_PAD - 2 speed lines)
ANCHOR_PAD = 32
#: anchors padded with this (very negative) value drop out of the smooth max
_ANCHOR_OFF = -1e3


def pole_anchors(line_mach: np.ndarray, line_phi_max: np.ndarray, mach_extrap: float,
                 fit_margin: float) -> dict:
    """Anchors of the k3 constraint (see module docstring) padded to a fixed size.

    Returns ``{"x", "y", "tau", "gap_scale"}`` (arrays/floats): ``k3(x_j) > y_j`` is enforced.
    """
    y_lines = (1.0 + fit_margin) * np.asarray(line_phi_max, float)
    eps = fit_margin * float(np.min(np.asarray(line_phi_max, float)))
    x = np.concatenate([np.asarray(line_mach, float), [0.0, float(mach_extrap)]])
    y = np.concatenate([y_lines, [eps, eps]])
    n = x.size
    if n > ANCHOR_PAD:
        pad = n
    else:
        pad = ANCHOR_PAD
    xp = np.zeros(pad)
    yp = np.full(pad, _ANCHOR_OFF)
    xp[:n], yp[:n] = x, y
    scale = float(np.mean(y_lines))
    return {"x": xp, "y": yp, "tau": 1e-3 * scale, "gap_scale": 0.1 * scale}


def _softplus(u):
    return array_namespace(u).logaddexp(u, 0.0)


def _softplus_inv(t):
    return t + np.log(-np.expm1(-t))


def k3_floor(slope, anchors):
    """Smooth upper bound ``tau logsumexp((y_j - slope x_j)/tau)`` of max_j (y_j - slope x_j).

    The smallest admissible k31 for a slope k32 (padding anchors at y = -1e3 contribute nothing).
    """
    tau = anchors["tau"]
    z = (anchors["y"] - slope * anchors["x"]) / tau
    if array_namespace(slope, anchors) is np:  # host set-up: the same number without eager JAX operations
        top = float(np.max(z))
        return tau * (top + np.log(np.sum(np.exp(z - top))))
    return tau * logsumexp(z)


def k3_from_internal(s, g, anchors):
    """(k31, k32) from the unconstrained (s, g) of the fit (see module docstring)."""
    return array_namespace(s, g, anchors).stack([k3_floor(s, anchors) + anchors["gap_scale"] * _softplus(g), s])


def internal_from_k3(k3, anchors, min_gap_frac: float = 0.05):
    """(s, g) for a physical (k31, k32); an infeasible k31 is lifted to ``min_gap_frac`` gap_scale above."""
    k3 = np.asarray(k3, float)
    s = float(k3[1])
    gap = (float(k3[0]) - float(k3_floor(s, anchors))) / anchors["gap_scale"]
    gap = max(gap, min_gap_frac)
    return s, float(_softplus_inv(gap))


def algebraic_init(phi, psi, ma, w=None, iterations: int = 3) -> np.ndarray:
    """Initial (k1, k2, k3) coefficients (3 x 2) from a linear least-squares fit of (2.40)–(2.41).

    (2.40) multiplied out, ``Psi Phi = k3 Psi - k1 - k2 Phi``, is linear in the six k_ij; the residual is
    re-weighted by ``1/(k3 - Phi)`` of the previous iterate (Sanathanan–Koerner), which turns it into an
    error in Psi. ``w``: optional per-point weights (0 = ignore).
    """
    phi, psi, ma = (np.asarray(a, float) for a in (phi, psi, ma))
    w = np.ones_like(phi) if w is None else np.asarray(w, float)
    basis = np.column_stack([-np.ones_like(ma), -ma, -phi, -phi * ma, psi, psi * ma])
    rhs = psi * phi
    wk = w.copy()
    coef = np.zeros(6)
    for _ in range(iterations):
        sol, *_ = np.linalg.lstsq(basis * wk[:, None], rhs * wk, rcond=None)
        coef = sol
        k3 = coef[4] + coef[5] * ma
        d = k3 - phi
        if np.any(d <= 0):
            break
        wk = w / np.maximum(d, 1e-3 * np.max(np.abs(d)))
    return coef.reshape(3, 2)
