"""Euler-work efficiency model (enthalpy based) shared by the ZSLM and ellipse families.

Isentropic efficiency is the isentropic enthalpy rise over the work actually absorbed per unit mass:

    eta_E = dh_is / dh_act = cp T_ref h / (U_c^2 mu) = Psi / (2 mu)            (spec (1.4), (2.39))

with ``h = Pi^((k-1)/k) - 1`` taken from the *family's own pressure-ratio model* (so the efficiency
drops with the pressure ratio towards choke, and the two stay consistent in extrapolation) and the
work coefficient ``mu = dh_act / U_c^2`` from Euler's turbomachinery equation with slip plus parasitic
losses:

    mu(Phi, n) = softplus_d(sigma0 + sigma1 n - (kappa0 + kappa1 n) Phi) + (zeta0 + zeta1 / n^2) / |Phi|_e

- ``sigma0 + sigma1 n``: slip-factor work coefficient at zero through-flow (Euler: c_theta2 = sigma U_c),
  with a linear Mach-number (n = Ma) correction;
- ``(kappa0 + kappa1 n) Phi``: the through-flow term of Euler's equation (blade back-sweep / exit flow
  angle: the work coefficient falls linearly with the flow coefficient);
- ``zeta0 / Phi``: disc-friction and recirculation work; their power scales like rho U_c^3 r_c^2, i.e.
  per unit mass and U_c^2 like 1 / Phi;
- ``zeta1 / (n^2 Phi)``: parasitic power growing only like U_c (bearing-like friction), which makes the
  efficiency fall at low speed — this is what lets the model extrapolate to low speed with a falling,
  bounded efficiency instead of a constant one.

``softplus_d(x) = d log(1 + exp(x / d))`` with ``d = 0.01`` keeps the Euler term positive (far beyond
choke at low speed, where Phi grows without bound, the through-flow term would otherwise make the work
negative); ``|Phi|_e = sqrt(Phi^2 + 1e-12)`` and ``n_e = sqrt(n^2 + 1e-12)`` keep the model finite at zero
flow and at standstill. ``zeta0, zeta1 > 0`` (transforms), so ``mu > 0`` everywhere.

Extended regions. ``eta_E`` is then passed through a smooth clip to ``[eta_floor, 0.99]``:

    eta = eta_floor + (0.99 - eta_floor) S((eta_E - eta_floor) / (0.99 - eta_floor)),
    S(x) = delta [softplus(x / delta) - softplus((x - 1) / delta)],  delta = 0.02,

``S`` is smooth, increasing, inside [0, 1] (exactly 0 or 1 only where it saturates in floating point),
and equal to ``x`` within 1e-7 for 0.28 <= x <= 0.72 (within 1e-5 for 0.18 <= x <= 0.82). Where the model's pressure ratio falls below 1 (restriction behaviour beyond choke,
spec 02 §2.8 item 7) or the flow vanishes, ``eta_E <= 0`` and the efficiency settles smoothly at the
constant ``eta_floor`` (default 0.2, the constant efficiency the literature assumes in the restriction
and surge regions: thesis §1.4.4, [81]; spec 02 §2.7 "constant efficiency in the extended regions").
So the efficiency is C-infinity in the model's head and flow and always within [eta_floor, 0.99], i.e.
strictly inside (0, 1).

Parameters ``{"work": [sigma0, sigma1], "through_flow": [kappa0, kappa1], "parasitic": [zeta0, zeta1]}``
(dimensionless). Initial values come from a linear least-squares fit of ``mu_i = Psi_i / (2 eta_i)``
(measured Pi and eta), which is linear in all six parameters once the softplus is dropped.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jturbo.compressor._fitutil import WEAK_PRIOR_WEIGHT, bucket, pad_points, point_mask, prior_rows, with_data_dof
from jturbo.compressor.reduced import head_from_pressure_ratio, reduced_flow, reduced_speed
from jturbo.compressor.scales import Scales

SOFT_WORK = 0.01
CLIP_SHARPNESS = 0.02
PHI_EPS = 1e-6
SPEED_EPS = 1e-6
DEFAULT_FLOOR = 0.2
#: upper end of the smooth clip: in floating point S saturates at exactly 1, so the cap sits below 1
CAP = 0.99
MIN_PARASITIC = 1e-8


def _softplus(x, d):
    return d * jnp.logaddexp(x / d, 0.0)


def smooth_clip(eta_e, floor, cap=CAP):
    """``floor + (cap - floor) S((eta_e - floor) / (cap - floor))`` (see module docstring)."""
    x = (eta_e - floor) / (cap - floor)
    x = jnp.clip(x, -10.0, 10.0)  # S is flat to 1e-200 there: clipping only avoids inf - inf
    d = CLIP_SHARPNESS
    s = d * (jnp.logaddexp(x / d, 0.0) - jnp.logaddexp((x - 1.0) / d, 0.0))
    return floor + (cap - floor) * s


def work_coefficient(eff: dict, n, phi):
    """mu(Phi, n) = dh_act / U_c^2 (see module docstring)."""
    n_e = jnp.sqrt(n**2 + SPEED_EPS**2)
    phi_e = jnp.sqrt(phi**2 + PHI_EPS**2)
    s, k, z = eff["work"], eff["through_flow"], eff["parasitic"]
    euler = _softplus(s[0] + s[1] * n - (k[0] + k[1] * n) * phi, SOFT_WORK)
    return euler + (z[0] + z[1] / n_e**2) / phi_e


def euler_efficiency_raw(eff: dict, scales: Scales, n, q, h):
    """eta_E = h / ((k - 1) n^2 mu) = Psi / (2 mu), before the clip; n reduced speed, q reduced flow."""
    n_e = jnp.sqrt(n**2 + SPEED_EPS**2)
    phi = q / n_e
    mu = work_coefficient(eff, n, phi)
    return h / ((scales.k - 1.0) * n_e**2 * mu)


def euler_efficiency(eff: dict, scales: Scales, n, q, h, floor: float = DEFAULT_FLOOR):
    """Isentropic efficiency in (floor, 1): smooth clip of :func:`euler_efficiency_raw`."""
    return smooth_clip(euler_efficiency_raw(eff, scales, n, q, h), floor)


def transforms():
    """``zeta0, zeta1 > 0`` so that mu > 0 everywhere; sigma and kappa free."""
    from jturbo.fitting import Identity, Positive

    return {"work": Identity(), "through_flow": Identity(), "parasitic": Positive()}


def init_params(m, scales: Scales) -> dict:
    """Linear least squares of mu_i = Psi_i / (2 eta_i) on the measured points (module docstring)."""
    if m.efficiency is None:
        return {"work": jnp.array([1.0, 0.0]), "through_flow": jnp.array([1.0, 0.0]),
                "parasitic": jnp.array([1e-3, 1e-3])}
    eta = np.asarray(m.efficiency, float)
    ok = (eta > 0.25) & (eta < 0.95)  # away from the clip, where mu = Psi / (2 eta) is linear in the parameters
    if np.count_nonzero(ok) < 6:
        ok = eta > 0.0
    n = np.asarray(reduced_speed(scales, np.asarray(m.speed, float)))[ok]
    q = np.asarray(reduced_flow(scales, np.asarray(m.mass_flow, float)))[ok]
    h = np.asarray(head_from_pressure_ratio(scales, np.asarray(m.pressure_ratio, float)))[ok]
    eta = eta[ok]
    phi = q / n
    target = h / ((scales.k - 1.0) * n**2 * eta)
    a = np.column_stack([np.ones_like(n), n, -phi, -n * phi, 1.0 / phi, 1.0 / (n**2 * phi)])
    scale = np.maximum(np.abs(a).max(axis=0), 1e-300)
    use = np.ones(6, bool)
    coef = np.zeros(6)
    for _ in range(3):  # the parasitic terms must be positive: refit without a negative one
        c, *_ = np.linalg.lstsq(a[:, use] / scale[use], target, rcond=None)
        coef = np.zeros(6)
        coef[use] = c / scale[use]
        neg = [j for j in (4, 5) if use[j] and coef[j] <= 0.0]
        if not neg:
            break
        use[neg] = False
    if not np.all(np.isfinite(coef)):
        coef = np.array([float(np.median(target)), 0.0, 0.0, 0.0, 0.0, 0.0])
    # a parasitic term the data do not call for starts at 10 % of the Euler work it would add at the median
    # point (a start well inside the transform, so that the fit can still move it either way)
    typical = 0.1 * float(np.median(np.abs(target))) * float(np.median(phi))
    z = np.where(coef[4:] > 0.0, coef[4:], typical * np.array([1.0, float(np.median(n)) ** 2]))
    return {"work": jnp.asarray(coef[0:2]), "through_flow": jnp.asarray(coef[2:4]), "parasitic": jnp.asarray(z)}


# ---- fitting ------------------------------------------------------------------------------------------
def _efficiency_residual(eff, data):
    """[error in efficiency (fraction) at the points, prior rows]; the flow model's head h is data."""
    sc = data["scales"]
    pred = jax.vmap(euler_efficiency, in_axes=(None, None, 0, 0, 0, None))(
        eff, sc, data["n"], data["q"], data["h"], data["floor"])
    flat, _ = ravel_pytree(eff)
    return jnp.concatenate([pred - data["eta"], flat - data["prior"]])


def fit_efficiency(m, scales: Scales, h_model, floor: float = DEFAULT_FLOOR, *, max_steps: int = 300,
                   **lsq_options):
    """Least squares of the efficiency error (points) with the family's head ``h_model`` at the points.

    Points with efficiency 0 (gas-turbine padding rows) are masked. Returns a FitResult.
    """
    from jturbo.fitting import SolverOptions, least_squares

    if m.efficiency is None:
        from jturbo.compressor.base import FamilyError

        raise FamilyError("fit_efficiency needs a map with an efficiency column")
    size = bucket(m.n_points)
    eta = np.asarray(m.efficiency, float)
    w = pad_points((eta > 0).astype(float), size) * point_mask(m.n_points, size)
    data: dict = {
        "scales": scales,
        "n": np.asarray(pad_points(reduced_speed(scales, np.asarray(m.speed, float)), size)),
        "q": np.asarray(pad_points(reduced_flow(scales, np.asarray(m.mass_flow, float)), size)),
        "h": np.asarray(pad_points(h_model, size)),
        "eta": np.asarray(pad_points(eta, size)),
        "floor": np.asarray(float(floor)),
    }
    p0 = init_params(m, scales)
    centre, w_prior = prior_rows(p0, {k: np.full(np.shape(v), WEAK_PRIOR_WEIGHT) for k, v in p0.items()})
    data["prior"] = np.asarray(centre)
    res = least_squares(_efficiency_residual, p0, data, weights=np.concatenate([w, w_prior]),
                        transform=transforms(), options=SolverOptions.from_keywords(max_steps=max_steps, **lsq_options))
    return with_data_dof(res, int(np.sum(eta > 0)))
