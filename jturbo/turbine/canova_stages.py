"""The stages of the source's procedure for the Canova turbine flow (thesis §2.5, spec 03 §3.2).

Used by the family :class:`jturbo.turbine.canova_staged.CanovaTurbineStaged` and, as its start, by
:class:`jturbo.turbine.canova.CanovaTurbine` (closed-form stages and a grid search, no optimiser).

Per measured vane (rack) position, with the model of :mod:`jturbo.turbine.canova`:

1. n from the position's mean measured efficiency, spec (2.50) ("for convenience ... constant for each
   rack position").
2. A 2nd-order polynomial of the flow in expansion ratio over the position's points (Figure 2.25); its
   maximum (the vertex; the largest measured flow if the parabola is not concave) estimates the maximum
   reduced flow m_max.
3. An extra point far out, beta = ``beta_far`` = 20, where Cd = 1 and the flow is m_max: there the
   orifice is choked at any speed, so (2.48)–(2.49) give Omega = m_max / f*(n) (in map flow units per
   unit f; Omega is constant per position).
4. Cd at every data point from (2.48)–(2.49): Cd_i = m_i / (Omega f(beta_eff,i; n)).
5. Cd as a 2nd-order polynomial in expansion ratio, least squares over the points plus the extra point
   (20, 1); Cd is assumed independent of speed.

beta_0(N) (2.52) needs the rotor's inlet and outlet radii. The source took them from the geometry; maps
do not give the exducer radius, so unless ``exducer_ratio`` (r_out / r_in) is given, the single geometry
factor g = 1 - (r_out / r_in)^2 is chosen on the grid 0, 0.01, ..., 0.95 as the value whose staged model
has the smallest RMS relative flow error (a grid evaluation of the closed-form stages, not an optimiser).

The efficiency coefficients are fitted per vane position exactly as in the joint family (the source's
per-position fit with linear interpolation between positions). The source reports flow errors "up to
15 %"; every fit records its RMS and maximum flow error against that in its notes.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jturbo import thermo
from jturbo.maps import TurbineMap
from jturbo.turbine import scales as sc
from jturbo.turbine.base import FamilyError, bucket

BETA_FAR = 20.0
CD_FAR = 1.0
G_GRID = np.round(np.arange(0.0, 0.9501, 0.01), 2)
SOURCE_MAX_ERROR_PCT = 15.0


@functools.partial(jax.jit, static_argnums=(5,))
def _f_grid(scales, speed, ratio, n_points, grid, delta):
    """f(beta_eff; n) (G, n) at every point for every geometry factor of ``grid`` (G,), spec (2.49)–(2.52)."""
    beta_0 = sc.zero_flow_ratio(scales, speed[None, :], grid[:, None])
    beta_eff = thermo.effective_expansion_ratio(ratio[None, :], beta_0)
    return thermo.polytropic_flow_function(beta_eff, n_points[None, :], delta)


@functools.partial(jax.jit, static_argnums=(2,))
def _f_far(beta_far, n, delta):
    return thermo.polytropic_flow_function(jnp.full(n.shape, beta_far), n, delta)


def _stages(m: TurbineMap, scales: sc.TurbineScales, n: np.ndarray, g: float, f_points: np.ndarray,
            f_far: np.ndarray, beta_far: float) -> dict:
    """Stages 2–5 at one g, given f(beta_eff; n) at every point and f(beta_far; n) per vane (numpy only)."""
    v = sc.map_vanes(m)
    beta = np.asarray(m.expansion_ratio, float)
    q = np.asarray(m.mass_flow, float)
    vanes = np.asarray(scales.vanes)
    m_max, concave, omega, coef = (np.zeros(vanes.size), np.zeros(vanes.size, bool), np.zeros(vanes.size),
                                   np.zeros((vanes.size, 3)))
    pred = np.full(q.size, np.nan)
    for j, xi in enumerate(vanes):
        sel = v == xi
        if np.unique(beta[sel]).size < 3:
            raise FamilyError(f"canova_turbine_staged: vane position {xi:g} has fewer than 3 distinct expansion "
                              f"ratios; the staged 2nd-order fits need at least 3")
        p = np.polyfit(beta[sel], q[sel], 2)
        concave[j] = p[0] < 0
        m_max[j] = np.polyval(p, -p[1] / (2.0 * p[0])) if concave[j] else float(np.max(q[sel]))
        omega[j] = m_max[j] / float(f_far[j])
        f_i = f_points[sel]
        if np.any(f_i <= 0):
            pred[sel] = np.inf
            continue
        cd = q[sel] / (omega[j] * f_i)
        coef[j] = np.polyfit(np.concatenate([beta[sel], [beta_far]]), np.concatenate([cd, [CD_FAR]]), 2)
        pred[sel] = np.polyval(coef[j], beta[sel]) * omega[j] * f_i
    err = 100.0 * (pred / q - 1.0)
    return {"g": float(g), "n": np.asarray(n, float), "m_max": m_max, "concave": concave, "omega": omega, "c": coef,
            "pred": pred, "rms_pct": float(np.sqrt(np.mean(err**2))), "max_pct": float(np.max(np.abs(err)))}


def staged_flow_search(m: TurbineMap, scales: sc.TurbineScales, n: np.ndarray, g: float | None = None, *,
                       beta_far: float = BETA_FAR, delta: float = 0.01) -> dict:
    """The staged flow model at geometry factor ``g``, or at the grid value of g with the smallest RMS error.

    Keys: ``g``, ``n`` (V,), ``m_max`` (V,), ``concave`` (V,) bool, ``omega`` (V,) [map flow unit per unit f],
    ``c`` (V, 3) Cd polynomial coefficients (highest power first, ``numpy.polyval`` order), ``pred`` (n,),
    ``rms_pct``, ``max_pct`` (relative flow errors; inf where a point lies at or below beta_0) and, for the
    grid search, ``g_grid_rms_pct``.
    """
    grid = G_GRID if g is None else np.array([float(g)])
    v = sc.map_vanes(m)
    vanes = np.asarray(scales.vanes)
    n = np.asarray(n, float)
    n_points = n[np.searchsorted(vanes, v)]
    size = bucket(m.n_points)
    pad = lambda a: jnp.asarray(np.concatenate([a, np.full(size - a.size, a[0])]))  # noqa: E731
    # (G, n): one compiled evaluation for the whole grid (padded to a fixed size)
    F = np.asarray(_f_grid(scales, pad(np.asarray(m.speed, float)), pad(np.asarray(m.expansion_ratio, float)),
                           pad(n_points), jnp.asarray(grid, float), float(delta)))[:, :m.n_points]
    f_far = np.asarray(_f_far(float(beta_far), jnp.asarray(n), float(delta)))  # choked at any speed
    best, rms = None, []
    for gi, f_points in zip(grid, F):
        st = _stages(m, scales, n, float(gi), f_points, f_far, beta_far)
        rms.append(st["rms_pct"])
        if np.isfinite(st["rms_pct"]) and (best is None or st["rms_pct"] < best["rms_pct"]):
            best = st
    if best is None:
        raise FamilyError("canova_turbine_staged: every geometry factor tried puts a mapped point at or below the "
                          "zero-flow ratio beta_0(N)")
    if g is None:
        best["g_grid_rms_pct"] = np.asarray(rms)
    return best


def to_joint_convention(st: dict, scales: sc.TurbineScales) -> dict:
    """Per-vane ``area`` (V,), ``cd`` (V, 2), ``n`` (V,) of :mod:`jturbo.turbine.canova` from staged values.

    Cd_src(beta) = Cd_src(beta_ref) (1 + d1 x + d2 x^2), x = beta/beta_ref - 1, so the product
    Omega Cd is unchanged: area = Omega Cd_src(beta_ref) / m_ref, d1 = Cd_src'(beta_ref) beta_ref / Cd_src(beta_ref),
    d2 = c2 beta_ref^2 / Cd_src(beta_ref).
    """
    br = float(scales.ratio_ref)
    area, cd = [], []
    for omega, c in zip(st["omega"], st["c"]):
        c_br = float(np.polyval(c, br))
        if not c_br > 0:
            raise FamilyError(f"canova_turbine_staged: the staged discharge coefficient is {c_br:.4g} <= 0 at the "
                              f"largest mapped expansion ratio {br:g}")
        area.append(omega * c_br / float(scales.flow_ref))
        cd.append([float(np.polyval(np.polyder(c), br)) * br / c_br, c[0] * br**2 / c_br])
    return {"area": np.asarray(area), "cd": np.asarray(cd), "n": np.asarray(st["n"], float)}
