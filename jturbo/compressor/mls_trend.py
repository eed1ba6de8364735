"""Smooth physical trends under the MLS correction (spec 02 §2.1, §2.8): affinity-law head, logistic efficiency.

MLS cannot extrapolate (spec 02 §2.1). The MLS family therefore approximates the *residual* of a global,
physically shaped trend and lets the trend carry the map outside the data (see
:mod:`jturbo.compressor.mls`). Pure JAX on scalars.

Pressure-ratio trend ``kind="canova"`` (default of the MLS family): the Canova grey-box flow model
``Psi = (k1 + k2 Phi)/(k3 - Phi)``, k_i linear in Ma (spec (2.40)–(2.41)), with its pole guard and line
end (:mod:`jturbo.compressor.rational_flow`); parameters ``{"k1", "k2", "k3"}`` (2 each). Above the
top mapped speed the k_i are evaluated at a Mach number that saturates smoothly at (1 + MACH_FREEZE)
x the top mapped one (:func:`frozen_mach`, MACH_FREEZE = 0.02; exact (2.41) on the mapped range): above
the map the dimensionless characteristic stays that of the top lines (similarity), instead of a linear
extrapolation of k3 in Ma that can move the pole of (2.40) into the flow range of a higher line.

Pressure-ratio trend (``kind="affinity"``): a head coefficient quadratic in the flow coefficient with
coefficients linear in the tip Mach number (spec (2.37)–(2.39) groups)::

    Psi_T = sum_{j=0..2} (c_j0 + c_j1 Ma) Phi^j
    Pi_T  = (1 + Psi_T U² / (2 cp T_ref))^(k/(k-1))                                  (inverse of (2.39))

evaluated as ``Psi_T U² = c0 U² + c1 (Phi U) U + c2 (Phi U)²`` where ``Phi U`` does not depend on speed
(Phi ~ q/N, U ~ N), so the trend is finite and smooth down to zero speed: Pi_T(q, N) -> 1 as q, N -> 0
(spec §2.8 item 1) for any coefficients. With c_2 < 0 each speed line is a concave parabola in head
(non-increasing right of its top, item 2), and at a fixed flow the head U² Psi_T rises with speed where
2 c_0 + c_1 Phi > 0 (no crossing, item 4). The base of the power is floored smoothly
(:func:`jturbo.compressor.guards.soft_floor`, floor 0.1, width 0.1: identity for Pi_T >= 0.0036) so that
the trend is finite far beyond the choke. Units: c_j dimensionless (Psi, Phi dimensionless).
``kind="none"``: Pi_T = 1 (then the MLS approximates Pi - 1 itself, i.e. plain (2.34), and tends to
Pi = 1 where there is no data).

Efficiency trend (``kind="affinity"``): a logistic of the same polynomial form,
``eta_T = 1 / (1 + exp(-z))``, ``z = sum_j (d_j0 + d_j1 Ma) Phi^j`` (in (0, 1) for every input; with
d_20 < 0 it falls away from its peak on every line). Phi is evaluated at a speed floored at
``SPEED_FLOOR`` x the top mapped speed (it is infinite at zero speed). ``kind="none"``: a constant
logistic ``z = d_00`` (the mean efficiency).

Line end (:func:`head_zero_flow`): Canova: its own flow limit (Pi = 1 or pole guard). Affinity: the
flow at which Psi_T = 0 (Pi_T = 1) on a line, the stable root
``Phi_0 = 2 c_0 / (-c_1 + sqrt(c_1² - 4 c_2 c_0))`` (c_0 > 0, c_2 < 0); elsewhere ``None``-like: the
caller's cap.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import rational_flow as rf
from jturbo.compressor import scales as sc
from jturbo.compressor.guards import soft_cap, soft_floor

TRENDS = ("affinity", "canova", "none")
N_COEF = (3, 2)
SPEED_FLOOR = 1e-3
PR_BASE_FLOOR = 0.1
MACH_FREEZE = 0.02


def _kappa(scales):
    """Phi U per unit corrected flow [m/s per flow unit] (independent of speed)."""
    return sc.flow_coefficient(scales, 1.0, 1.0) * sc.tip_speed(scales, 1.0)


def _mach_tip(scales, speed):
    U = sc.tip_speed(scales, speed)
    return U / jnp.sqrt(scales.k * scales.R * scales.T_ref_K), U


def head_u2(c, scales, speed, flow):
    """Psi_T U² [m²/s²] (module docstring); ``c`` shape (3, 2)."""
    ma, U = _mach_tip(scales, speed)
    phiu = _kappa(scales) * flow
    c0 = c[0, 0] + c[0, 1] * ma
    c1 = c[1, 0] + c[1, 1] * ma
    c2 = c[2, 0] + c[2, 1] * ma
    return c0 * U * U + c1 * phiu * U + c2 * phiu * phiu


def frozen_mach(scales, speed, speed_top):
    """(Ma, Ma_eff): the tip Mach number, and the one the Canova coefficients are evaluated at —
    identical up to the top mapped speed, then saturating smoothly (C², soft_cap) at
    (1 + MACH_FREEZE) x its Mach number."""
    s = rf.safe_speed(speed)
    ma = sc.mach(scales, s)
    ma_top = sc.mach(scales, speed_top)
    return ma, soft_cap(ma, (1.0 + MACH_FREEZE) * ma_top, MACH_FREEZE * ma_top)


def _canova_k(c, scales, speed, speed_top):
    _, ma_e = frozen_mach(scales, speed, speed_top)
    return rf.coefficients(c, ma_e)


def canova_pressure_ratio(c, scales, speed, flow, speed_top):
    """Canova (2.40) with the coefficients frozen above the top mapped Mach number (module docstring)."""
    s = rf.safe_speed(speed)
    k1, k2, k3 = _canova_k(c, scales, speed, speed_top)
    phi = sc.flow_coefficient(scales, s, flow)
    cap, w = rf.pole_guard(k3)
    return rf.ratio_from_head(scales, s, rf.head(k1, k2, k3, soft_cap(phi, cap, w)))


def canova_line_end(c, scales, speed, speed_top):
    """Upper flow limit of :func:`canova_pressure_ratio` (Pi = 1 or pole guard, as
    :func:`jturbo.compressor.rational_flow.flow_limits`, with the frozen coefficients)."""
    s = rf.safe_speed(speed)
    k1, k2, k3 = _canova_k(c, scales, speed, speed_top)
    cap, w = rf.pole_guard(k3)
    pole_end = cap - w
    k2s = jnp.where(k2 < 0, k2, -1.0)
    end = jnp.where(k2 < 0, jnp.minimum(-k1 / k2s, pole_end), jnp.where(k1 > 0, pole_end, 0.0))
    hi = sc.mass_flow_from_phi(scales, s, jnp.maximum(end, 0.0))
    return jnp.where(speed > 0, hi, 0.0)


def pressure_ratio(kind: str, c, scales, speed, flow, speed_top):
    """Trend pressure ratio Pi_T (module docstring) [-]; ``speed_top``: top mapped speed [map unit]."""
    if kind == "none":
        return jnp.ones_like(speed * flow)
    if kind == "canova":
        return canova_pressure_ratio(c, scales, speed, flow, speed_top)
    base = 1.0 + head_u2(c, scales, speed, flow) / (2.0 * scales.cp * scales.T_ref_K)
    base = soft_floor(base, PR_BASE_FLOOR, PR_BASE_FLOOR)
    return base ** (scales.k / (scales.k - 1.0))


def efficiency_logit(kind: str, d, scales, speed, flow, speed_top):
    """z of the logistic efficiency trend (module docstring)."""
    if kind == "none":
        return d[0, 0] + 0.0 * speed * flow
    s = jnp.maximum(speed, SPEED_FLOOR * speed_top)
    ma, _ = _mach_tip(scales, s)
    phi = sc.flow_coefficient(scales, s, flow)
    return (d[0, 0] + d[0, 1] * ma) + (d[1, 0] + d[1, 1] * ma) * phi + (d[2, 0] + d[2, 1] * ma) * phi * phi


def efficiency(kind: str, d, scales, speed, flow, speed_top):
    """Trend efficiency eta_T = logistic(z) in (0, 1) [-]."""
    return jax.nn.sigmoid(efficiency_logit(kind, d, scales, speed, flow, speed_top))


def head_zero_flow(kind: str, c, scales, speed, cap, speed_top):
    """Flow where Psi_T = 0 on the line at ``speed`` (stable root), or ``cap`` where there is none."""
    if kind == "none":
        return jnp.full_like(speed, cap)
    if kind == "canova":
        return jnp.minimum(canova_line_end(c, scales, speed, speed_top), cap)
    ma, U = _mach_tip(scales, speed)
    c0 = c[0, 0] + c[0, 1] * ma
    c1 = c[1, 0] + c[1, 1] * ma
    c2 = c[2, 0] + c[2, 1] * ma
    ok = (c0 > 0) & (c2 < 0)
    disc = jnp.where(ok, c1 * c1 - 4.0 * c2 * c0, 1.0)
    phi0 = jnp.where(ok, 2.0 * c0 / (-c1 + jnp.sqrt(disc)), 0.0)
    q = phi0 * U / _kappa(scales)
    return jnp.where(ok, jnp.minimum(q, cap), cap)


# ---- initial values (numpy, once per fit) ----------------------------------------------------------------
def initial_head(scales, speed, flow, pressure_ratio_data) -> np.ndarray:
    """Linear least squares of Psi_T U² on the measured head (deterministic start for the fit)."""
    speed, flow, pr = (np.asarray(a, float) for a in (speed, flow, pressure_ratio_data))
    U = np.asarray(sc.tip_speed(scales, speed))
    ma = U / np.sqrt(scales.k * scales.R * scales.T_ref_K)
    phiu = float(_kappa(scales)) * flow
    h = 2.0 * scales.cp * scales.T_ref_K * (pr ** ((scales.k - 1.0) / scales.k) - 1.0)
    cols = [U * U, ma * U * U, phiu * U, ma * phiu * U, phiu**2, ma * phiu**2]
    A = np.column_stack(cols) / (U * U)[:, None]
    sol, *_ = np.linalg.lstsq(A, h / (U * U), rcond=None)
    return sol.reshape(3, 2)


def initial_efficiency(kind: str, scales, speed, flow, eta, speed_top) -> np.ndarray:
    """Linear least squares of logit(eta) (deterministic start for the efficiency trend fit)."""
    eta = np.clip(np.asarray(eta, float), 0.02, 0.98)
    z = np.log(eta / (1.0 - eta))
    if kind == "none":
        out = np.zeros((3, 2))
        out[0, 0] = float(np.mean(z))
        return out
    s = np.maximum(np.asarray(speed, float), SPEED_FLOOR * speed_top)
    U = np.asarray(sc.tip_speed(scales, s))
    ma = U / np.sqrt(scales.k * scales.R * scales.T_ref_K)
    phi = np.asarray(sc.flow_coefficient(scales, s, np.asarray(flow, float)))
    cols = [np.ones_like(ma), ma, phi, ma * phi, phi**2, ma * phi**2]
    sol, *_ = np.linalg.lstsq(np.column_stack(cols), z, rcond=None)
    return sol.reshape(3, 2)
