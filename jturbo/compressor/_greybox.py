"""Fit plumbing shared by the grey-box families (Canova, Jensen & Kristensen, Mueller).

Numpy set-up and result assembly only; the models are in the family modules and the optimiser is
:func:`jturbo.fitting.least_squares`.

- Per-line statistics of a map in the dimensionless groups (:func:`line_table`).
- Padding of the per-point arrays to a few fixed sizes (:func:`padded_points`), with zero weights on the
  padding, so that maps of different sizes reuse one compiled fit per size bucket.
- :func:`solve`: least squares in a family's *internal* coordinates ``z`` (unconstrained, well scaled),
  mapped to the physical parameters by a pure function ``to_physical(z, ctx)``; the covariance of ``z``
  is propagated to the physical parameters by the Jacobian of that map (delta method).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jturbo.compressor import scales as sc
from jturbo.maps import CompressorMap
from jturbo.padding import bucket_size, pad_to

#: per-point array sizes a map is padded to (larger maps: a multiple of the last). One size for every
#: canonical map: each fit stage compiles once (~5-10 s on a CI core) and a padded point costs ~nothing.
POINT_BUCKETS = (256,)


def bucket(n: int, buckets=POINT_BUCKETS) -> int:
    """Smallest bucket >= n, above the largest its next multiple (:func:`jturbo.padding.bucket_size`)."""
    return bucket_size(n, buckets, beyond="multiple")


@dataclass(frozen=True)
class LineTable:
    """Per speed line: mean speed [map unit], tip Mach number, point indices (sorted by flow), max Phi."""

    speed: np.ndarray
    mach: np.ndarray
    phi_max: np.ndarray
    index: tuple

    @property
    def n_lines(self) -> int:
        return int(self.speed.size)


def np_groups(scales: sc.Scales, speed, mass_flow=None, pressure_ratio=None) -> dict:
    """Ma, Phi, Psi (spec (2.37)–(2.39)) in numpy, for set-up code (no JAX dispatch, no per-shape
    compilation); the same formulas as :mod:`jturbo.compressor.scales` (tested to agree)."""
    R, cp, k = float(scales.R), float(scales.cp), float(scales.k)
    T, p, r = float(scales.T_ref_K), float(scales.p_ref_Pa), float(scales.radius_m)
    rpm = np.asarray(speed, float) * float(scales.rpm_per_unit)
    u = np.pi * rpm * r / 30.0
    out = {"mach": u / np.sqrt(k * R * T), "tip_speed": u}
    if mass_flow is not None:
        out["phi"] = np.asarray(mass_flow, float) * R * T / ((np.pi**2 / 30.0) * r**3 * p * rpm)
    if pressure_ratio is not None:
        out["psi"] = 2.0 * cp * T * (np.asarray(pressure_ratio, float) ** ((k - 1.0) / k) - 1.0) / u**2
    return out


def np_mass_flow_from_phi(scales: sc.Scales, speed, phi) -> np.ndarray:
    """Inverse of the flow coefficient (numpy twin of :func:`jturbo.compressor.scales.mass_flow_from_phi`)."""
    R, T = float(scales.R), float(scales.T_ref_K)
    rpm = np.asarray(speed, float) * float(scales.rpm_per_unit)
    return np.asarray(phi, float) * (np.pi**2 / 30.0) * float(scales.radius_m) ** 3 * float(scales.p_ref_Pa) * rpm / (R * T)


def point_groups(m: CompressorMap, scales: sc.Scales) -> dict:
    """Ma, Phi, Psi per point (numpy), spec (2.37)–(2.39)."""
    return np_groups(scales, m.speed, m.mass_flow, m.pressure_ratio)


def line_table(m: CompressorMap, scales: sc.Scales) -> LineTable:
    g = point_groups(m, scales)
    idx = tuple(m.line_points(i) for i in range(m.n_lines))
    speed = np.asarray(m.line_speeds, float)
    return LineTable(speed=speed, mach=np_groups(scales, speed)["mach"],
                     phi_max=np.array([g["phi"][i].max() for i in idx]), index=idx)


def padded_points(m: CompressorMap, size: int | None = None) -> dict:
    """Per-point arrays padded to ``bucket(n)`` with copies of point 0 and weight 0.

    Keys: speed, mass_flow, pressure_ratio, efficiency, weight (1 on real points), eff_weight (1 where the
    map has an efficiency > 0).
    """
    n = m.n_points
    size = bucket(n) if size is None else size

    def p(a, fill="first"):
        return jnp.asarray(pad_to(np.asarray(a, float), size, fill))

    eff = np.asarray(m.efficiency, float) if m.efficiency is not None else np.full(n, 0.5)
    eff_w = (eff > 0).astype(float) if m.efficiency is not None else np.zeros(n)
    return {
        "speed": p(m.speed),
        "mass_flow": p(m.mass_flow),
        "pressure_ratio": p(m.pressure_ratio),
        "efficiency": p(eff, 0.5),
        "weight": p(np.ones(n), 0.0),
        "eff_weight": p(eff_w, 0.0),
    }


def mach_extrap(line_mach: np.ndarray, factor: float) -> float:
    """Upper end of the Mach range a fit keeps its constraints on: ``factor`` x the top mapped Mach."""
    return float(factor * np.max(line_mach))


# ---- solving in internal coordinates ---------------------------------------------------------------
class Solved:
    """A least-squares solve in internal coordinates, with the physical parameters and their std."""

    def __init__(self, result, params, std):
        self.result = result
        self.params = params
        self.std = std


def solve(residual, to_physical, z0, data, weights, *, max_steps: int, **lsq) -> Solved:
    """``least_squares(residual, z0, data, weights)``, then physical ``to_physical(z, data["ctx"])`` and std.

    ``residual(z, data)`` and ``to_physical(z, ctx)`` must be module-level functions (stable identity:
    the compiled solver is reused). The std is ``sqrt(diag(J C J^T))`` with ``C`` the covariance of ``z``
    and ``J`` the Jacobian of ``to_physical`` (``nan`` where the covariance is unavailable).
    """
    from jturbo.fitting import SolverOptions, least_squares

    res = least_squares(residual, z0, data, weights=weights,
                        options=SolverOptions.from_keywords(max_steps=max_steps, **lsq))
    ctx = data["ctx"]
    z = jax.tree_util.tree_map(lambda a: np.asarray(a, float), res.params)
    params, J = _physical_and_jacobian(to_physical)(z, ctx)
    params = jax.tree_util.tree_map(np.asarray, params)
    # flat sizes and the std tree in numpy (the order of ``ravel_pytree``): no eager JAX operations here
    n_z = sum(np.size(a) for a in jax.tree_util.tree_leaves(z))
    leaves, treedef = jax.tree_util.tree_flatten(params)
    n_p = sum(np.size(a) for a in leaves)
    cov = getattr(res, "covariance", None)
    if cov is None or np.shape(cov) != (n_z, n_z):
        std_flat = np.full(n_p, np.nan)
    else:
        J = np.asarray(J)
        std_flat = np.sqrt(np.clip(np.diag(J @ np.asarray(cov) @ J.T), 0.0, None))
    ends = np.cumsum([np.size(a) for a in leaves])[:-1]
    std = treedef.unflatten([piece.reshape(np.shape(a)) for piece, a in zip(np.split(std_flat, ends), leaves)])
    return Solved(res, params, std)


@functools.lru_cache(maxsize=128)
def _physical_and_jacobian(to_physical):
    """jit of (z, ctx) -> (to_physical(z, ctx), d flat(physical) / d flat(z)), compiled once per map."""

    def fn(z, ctx):
        zflat, unravel = ravel_pytree(z)

        def flat_phys(zf):
            return ravel_pytree(to_physical(unravel(zf), ctx))[0]

        return to_physical(z, ctx), jax.jacfwd(flat_phys)(zflat)

    return jax.jit(fn)


def tree_tolist(tree):
    return jax.tree_util.tree_map(lambda a: np.asarray(a).tolist(), tree)
