"""Smooth physical trends under the MLS correction (spec 02 §2.1, §2.8): Canova, similarity, affinity head; efficiency.

MLS cannot extrapolate (spec 02 §2.1). The MLS family therefore approximates the *residual* of a global,
physically shaped trend and lets the trend carry the map outside the data (see
:mod:`jturbo.compressor.mls`). Pure JAX on scalars.

Pressure-ratio trend ``kind="canova_similarity"`` (default of the MLS family): the Canova grey box on
and below the mapped speeds, the similarity trend above them, blended geometrically::

    Pi_T = Pi_C^(1 - beta) Pi_S^beta,   beta = smoothstep5((N/N_top - 1) / a)            (C², 0 on the map)

with ``a`` = one median line spacing (``band[0]``, see :mod:`jturbo.compressor.mls`). Why: the rational
form (2.40) describes the mapped lines best (its pole gives the steep choke), but its linear Mach law
(2.41) cannot be continued above the map — the fitted k3(Ma) moves the pole into the flow range of a
higher line (docs/notes/compressor_mls.md) — while the similarity law below has no pole and carries the measured trend of the
line shapes with speed.

Pressure-ratio trend ``kind="similarity"`` (head coefficient over the line-end-normalised flow)::

    x = q / q_end(N),  q_end = e0 + e1 N       (affine line end, :func:`jturbo.compressor.physics.line_end_coefficients`)
    h_T = n² H(x, n_e),  H = sum_{j,i=0..2} c_ji x^j n_e^i,   n = N / N_top
    Pi_T = P(1 + h_T)^(k/(k-1))                 (h: isentropic head / (cp T_ref), P: smooth floor at 0.1)

(centrifugal head scaling h ~ U², every line spanning x in [0, 1) up to its line end: the coordinates
of the MLP family too). ``n_e`` is N_rel with the polynomial's speed argument continued exactly for ``a``
above the top line and below the lowest (``band = (a, b, n_min)``), then saturating smoothly (C²,
soft_cap/soft_floor) within ``b`` more: far outside the map the line *shape* H(x) stays that of the
boundary lines, the head still scales with n². Finite for every input (q_end(0) = e0 > 0), Pi_T -> 1 as
N -> 0. Coefficients dimensionless; (3, 3) array ``c[j, i]``; the speed powers i above the number of
mapped lines - 1 are held at 0 (:func:`similarity_free`).

Pressure-ratio trend ``kind="canova"``: the Canova grey-box flow model
``Psi = (k1 + k2 Phi)/(k3 - Phi)``, k_i linear in Ma (spec (2.40)–(2.41)), with its pole guard and line
end (:mod:`jturbo.compressor.rational_flow`); parameters ``{"k1", "k2", "k3"}`` (2 each). Above the
top mapped speed the k_i are evaluated at a Mach number that saturates smoothly at (1 + MACH_FREEZE)
x the top mapped one (:func:`frozen_mach`, MACH_FREEZE = 0.02; exact (2.41) on the mapped range): above
the map the dimensionless characteristic stays that of the top lines (similarity), instead of a linear
extrapolation of k3 in Ma that can move the pole of (2.40) into the flow range of a higher line.

Pressure-ratio trend ``kind="mlp"``: the Model II network of :class:`jturbo.compressor.mlp.CompressorMLP`
(default architecture: 4 tanh neurons; ``Pi_T = (1 + h_ref n² y_0(u))^(gamma/(gamma-1))``, u the network's
inputs in (speed, flow over its affine line end), see that module) with the network's flow parameters
``c = params["flow"]`` (``W1, b1, W2, b2`` and its data-derived constants ``ref``, ``line_end``). Only
its public pure functions are used (:func:`mlp_pressure_ratio`, :func:`mlp_line_end`). Pi_T -> 1 as
N -> 0 (head ~ n²); line end: the network's affine line end ``c0 + c1 N``.

Pressure-ratio trend (``kind="affinity"``): a head coefficient quadratic in the flow coefficient with
coefficients linear in the tip Mach number (spec (2.37)–(2.39) groups)::

    Psi_T = sum_{j=0..2} (c_j0 + c_j1 Ma) Phi^j
    Pi_T  = (1 + Psi_T U² / (2 cp T_ref))^(k/(k-1))                                  (inverse of (2.39))

evaluated as ``Psi_T U² = c0 U² + c1 (Phi U) U + c2 (Phi U)²`` where ``Phi U`` does not depend on speed
(Phi ~ q/N, U ~ N), so the trend is finite and smooth down to zero speed: Pi_T(q, N) -> 1 as q, N -> 0
(spec §2.8 item 1) for any coefficients. With c_2 < 0 each speed line is a concave parabola in head
(non-increasing right of its top, item 2), and at a fixed flow the head U² Psi_T rises with speed where
2 c_0 + c_1 Phi > 0 (no crossing, item 4). The base of the power is floored smoothly
(:func:`jturbo.guards.soft_floor`, floor 0.1, width 0.1: identity for Pi_T >= 0.0036) so that
the trend is finite far beyond the choke. Units: c_j dimensionless (Psi, Phi dimensionless).
``kind="none"``: Pi_T = 1 (then the MLS approximates Pi - 1 itself, i.e. plain (2.34), and tends to
Pi = 1 where there is no data).

Efficiency trend (``kind="affinity"``): a logistic of the same polynomial form,
``eta_T = 1 / (1 + exp(-z))``, ``z = sum_j (d_j0 + d_j1 Ma) Phi^j`` (in (0, 1) for every input; with
d_20 < 0 it falls away from its peak on every line). Phi is evaluated at a speed floored at
``SPEED_FLOOR`` x the top mapped speed (it is infinite at zero speed). ``kind="none"``: a constant
logistic ``z = d_00`` (the mean efficiency). ``kind="mlp"``: the efficiency output of the MLP trend's
network (:func:`mlp_efficiency`; ``d`` its flow parameters), in (0, 1).

Line end (:func:`head_zero_flow`): MLP: the network's affine line end; Canova: its own flow limit
(Pi = 1 or pole guard); similarity: the
stable root of H(x) = 0 times q_end(N); the blend: (1 - beta) x Canova's + beta x similarity's. Affinity: the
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
from jturbo.guards import smoothstep5, soft_cap, soft_floor

TRENDS = ("canova_similarity", "similarity", "affinity", "canova", "mlp", "none")
#: (flow degree + 1, relative-speed degree + 1) of the similarity head polynomial
SIM_COEF = (3, 3)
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


def frozen_mach(scales, speed, speed_top, band=None):
    """(Ma, Ma_eff): the tip Mach number, and the one the Canova coefficients are evaluated at —
    identical up to (1 + a) x the top mapped Mach number, then saturating smoothly (C², soft_cap) at
    (1 + a + b) x it; ``band = (a, b)`` (default ``(0, MACH_FREEZE)``)."""
    a, b = (0.0, MACH_FREEZE) if band is None else (band[0], band[1])
    s = rf.safe_speed(speed)
    ma = sc.mach(scales, s)
    ma_top = sc.mach(scales, speed_top)
    return ma, soft_cap(ma, (1.0 + a + b) * ma_top, b * ma_top)


def _canova_k(c, scales, speed, speed_top, band=None):
    _, ma_e = frozen_mach(scales, speed, speed_top, band)
    return rf.coefficients(c, ma_e)


def canova_pressure_ratio(c, scales, speed, flow, speed_top, band=None):
    """Canova (2.40) with the coefficients frozen above the top mapped Mach number (module docstring)."""
    s = rf.safe_speed(speed)
    k1, k2, k3 = _canova_k(c, scales, speed, speed_top, band)
    phi = sc.flow_coefficient(scales, s, flow)
    cap, w = rf.pole_guard(k3)
    return rf.ratio_from_head(scales, s, rf.head(k1, k2, k3, soft_cap(phi, cap, w)))


def canova_line_end(c, scales, speed, speed_top, band=None):
    """Upper flow limit of :func:`canova_pressure_ratio` (Pi = 1 or pole guard, as
    :func:`jturbo.compressor.rational_flow.flow_limits`, with the frozen coefficients)."""
    s = rf.safe_speed(speed)
    k1, k2, k3 = _canova_k(c, scales, speed, speed_top, band)
    cap, w = rf.pole_guard(k3)
    pole_end = cap - w
    k2s = jnp.where(k2 < 0, k2, -1.0)
    end = jnp.where(k2 < 0, jnp.minimum(-k1 / k2s, pole_end), jnp.where(k1 > 0, pole_end, 0.0))
    hi = sc.mass_flow_from_phi(scales, s, jnp.maximum(end, 0.0))
    return jnp.where(speed > 0, hi, 0.0)


def _frozen_speed(speed, speed_top, band):
    """N_rel, and N_rel held smoothly above 1 + a (saturating at 1 + a + b), ``band = (a, b)``."""
    n = speed / speed_top
    a, b = (0.0, MACH_FREEZE) if band is None else (band[0], band[1])
    ne = soft_cap(n, 1.0 + a + b, b)
    if band is not None and band.shape[0] > 2:
        ne = soft_floor(ne, band[2] - a - b, b)
    return n, ne


def similarity_head(c, end, speed, flow, speed_top, band=None):
    """(h_T, x, n_e, H coefficients in x): ``h_T = n² H(x, n_e)`` (module docstring)."""
    n, ne = _frozen_speed(speed, speed_top, band)
    x = flow / (end[0] + end[1] * jnp.maximum(speed, 0.0))
    pn = jnp.stack([jnp.ones_like(ne), ne, ne * ne])
    cx = c @ pn  # coefficients of 1, x, x², ... at this speed
    H = cx[-1]
    for j in range(cx.shape[0] - 2, -1, -1):
        H = cx[j] + x * H
    return n * n * H, x, cx


def similarity_pressure_ratio(c, end, scales, speed, flow, speed_top, band=None):
    """Pi_T = P(1 + n² H(x, n_e))^(k/(k-1)), P the smooth floor (module docstring)."""
    h, _, _ = similarity_head(c, end, speed, flow, speed_top, band)
    base = soft_floor(1.0 + h, PR_BASE_FLOOR, PR_BASE_FLOOR)
    return base ** (scales.k / (scales.k - 1.0))


def _mlp_family():
    from jturbo.compressor.mlp import CompressorMLP

    return CompressorMLP()


def mlp_pressure_ratio(c, speed, flow):
    """Pi_T of the MLP trend: the Model II network of :class:`jturbo.compressor.mlp.CompressorMLP` (default
    architecture) with flow parameters ``c`` (its ``params["flow"]``) [-]."""
    return _mlp_family().pressure_ratio({"flow": c, "eff": {}}, None, speed, flow)


def mlp_efficiency(c, speed, flow):
    """eta_T of the MLP trend: the network's efficiency output (in (0, 1)) [-]."""
    return _mlp_family().efficiency({"flow": c, "eff": {}}, None, speed, flow)


def mlp_line_end(c, speed):
    """Upper flow limit of the MLP trend: the network's affine line end ``c0 + c1 N`` [map flow unit]."""
    return _mlp_family().flow_limits({"flow": c, "eff": {}}, None, speed)[1]


def above_weight(speed, speed_top, band):
    """beta = smoothstep5((N/N_top - 1) / a): 0 on the map, 1 from a (= ``band[0]``) above its top (C²)."""
    return smoothstep5((speed / speed_top - 1.0) / band[0])


def _canova_band(band):
    return jnp.array([0.0, MACH_FREEZE]) if band is None else jnp.stack([0.0 * band[0], 0.0 * band[0] + MACH_FREEZE])


def pressure_ratio(kind: str, c, scales, speed, flow, speed_top, band=None, end=None):
    """Trend pressure ratio Pi_T (module docstring) [-]; ``speed_top``: top mapped speed [map unit]."""
    if kind == "none":
        return jnp.ones_like(speed * flow)
    if kind == "canova_similarity":
        pc = canova_pressure_ratio(c["canova"], scales, speed, flow, speed_top, _canova_band(band))
        ps = similarity_pressure_ratio(c["similarity"], end, scales, speed, flow, speed_top, band)
        beta = above_weight(speed, speed_top, band)
        return jnp.exp((1.0 - beta) * jnp.log(pc) + beta * jnp.log(ps))
    if kind == "canova":
        return canova_pressure_ratio(c, scales, speed, flow, speed_top, band)
    if kind == "mlp":
        return mlp_pressure_ratio(c, speed, flow)
    if kind == "similarity":
        return similarity_pressure_ratio(c, end, scales, speed, flow, speed_top, band)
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
    """Trend efficiency eta_T = logistic(z) in (0, 1) [-] (``kind="mlp"``: the network's efficiency output)."""
    if kind == "mlp":
        return mlp_efficiency(d, speed, flow)
    return jax.nn.sigmoid(efficiency_logit(kind, d, scales, speed, flow, speed_top))


def _stable_root(c0, c1, c2):
    """(ok, root): the positive root of c0 + c1 z + c2 z² = 0 for c0 > 0, c2 < 0 (no cancellation)."""
    ok = (c0 > 0) & (c2 < 0)
    disc = jnp.where(ok, c1 * c1 - 4.0 * c2 * c0, 1.0)
    return ok, jnp.where(ok, 2.0 * c0 / (-c1 + jnp.sqrt(disc)), 0.0)


def head_zero_flow(kind: str, c, scales, speed, cap, speed_top, band=None, end=None):
    """Flow where Psi_T = 0 on the line at ``speed`` (stable root), or ``cap`` where there is none."""
    if kind == "none":
        return jnp.full_like(speed, cap)
    if kind == "canova_similarity":
        beta = above_weight(speed, speed_top, band)
        qc = head_zero_flow("canova", c["canova"], scales, speed, cap, speed_top, _canova_band(band), end)
        qs = head_zero_flow("similarity", c["similarity"], scales, speed, cap, speed_top, band, end)
        return (1.0 - beta) * qc + beta * qs
    if kind == "similarity":
        _, _, cx = similarity_head(c, end, speed, 0.0, speed_top, band)
        ok, x0 = _stable_root(cx[0], cx[1], cx[2])
        q = x0 * (end[0] + end[1] * jnp.maximum(speed, 0.0))
        return jnp.where(ok, jnp.minimum(q, cap), cap)
    if kind == "canova":
        return jnp.minimum(canova_line_end(c, scales, speed, speed_top, band), cap)
    if kind == "mlp":
        return jnp.minimum(mlp_line_end(c, speed), cap)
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


def similarity_free(n_lines: int) -> np.ndarray:
    """Free coefficients of the similarity head polynomial, (3, 3) booleans: the degree in speed is at most
    ``n_lines - 1`` (a quadratic in N through two speed lines is not determined: its free direction is
    fixed by nothing in the data, and one spacing above the map it gave pressure ratios of ~80 where 4.8
    was measured, NASA HECC vaneless baseline fitted on its two lowest lines)."""
    degree = max(0, min(SIM_COEF[1] - 1, int(n_lines) - 1))
    return np.broadcast_to(np.arange(SIM_COEF[1]) <= degree, SIM_COEF).copy()


def initial_similarity(speed, flow, pressure_ratio_data, end, speed_top, k: float, n_lines: int) -> np.ndarray:
    """Linear least squares of H = h / n² on the similarity features (start of the trend fit), (3, 3);
    the speed powers above ``n_lines - 1`` are 0 (:func:`similarity_free`)."""
    speed, flow, pr = (np.asarray(a, float) for a in (speed, flow, pressure_ratio_data))
    n = speed / speed_top
    x = flow / (end[0] + end[1] * speed)
    h = pr ** ((k - 1.0) / k) - 1.0
    free = similarity_free(n_lines).ravel()
    A = np.column_stack([x**j * n**i for j in range(SIM_COEF[0]) for i in range(SIM_COEF[1])])
    sol = np.zeros(free.size)
    sol[free] = np.linalg.lstsq(A[:, free], h / (n * n), rcond=None)[0]
    return sol.reshape(SIM_COEF)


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
