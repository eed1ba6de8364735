"""Quadratic-polynomial baseline: the example family of ``docs/example_family.md`` (one module, one registry line).

Model II (pressure ratio from flow), with the tip Mach number ``Ma`` (spec (2.37)) and the dimensionless
flow ``x = m / m_ref``, ``m_ref = rho_ref pi r_c^2 a_ref`` (the flow of inlet-density air through the
impeller's tip-circle area at the speed of sound; ``rho_ref = p_ref / (R T_ref)``, ``a_ref =
sqrt(k R T_ref)``)::

    Pi(N, m)  = 1 + a Ma^2 + c Ma x - b x^2                         (a > 0, b > 0)
    eta(N, m) = soft_unit(e0 + e1 x + e2 x^2 + e3 Ma + e4 Ma x + e5 Ma^2)
    flow limit: the flow where Pi = 1, x_end = Ma (c + sqrt(c^2 + 4 a b)) / (2 b)

so Pi = 1 at standstill, each speed line is a downward parabola in flow, and the efficiency is a full
quadratic polynomial in (x, Ma) kept in (0, 1) by :func:`jturbo.guards.soft_unit`. Fit: the
default joint fit of :mod:`jturbo.compressor.base` (relative pressure-ratio error, then efficiency error),
from a linear least-squares start; ``a`` and ``b`` are kept positive by a parameter transform. Because it
keeps that default fit it declares ``batched_refit``: the lab fits all its protocol splits as one vmapped
solve (:mod:`jturbo.compressor.joint_batch`).

It is a baseline to compare the physical families against, not a model to extrapolate with: it is not in
the user registry (``jturbo families`` does not list it, ``compare all`` does not run it); the contract
test registers it with one line (``tests/test_family_contract.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from jturbo.compressor import scales as sc
from jturbo.compressor.base import AbstractCompressorFamily, map_has_efficiency
from jturbo.guards import soft_unit
from jturbo.fitting import Identity, Positive
from jturbo.maps import CompressorMap

#: the registry line that makes it a registered family (name -> "module:Class")
REGISTRY_LINE = {"quadratic_baseline": "jturbo.compressor.quadratic_baseline:QuadraticBaseline"}


def reference_flow(scales: sc.Scales):
    """m_ref = rho_ref pi r_c^2 a_ref [kg/s] (module docstring)."""
    g = scales.gas
    rho = scales.p_ref_Pa / (g.R * scales.T_ref_K)
    a = jnp.sqrt(g.k * g.R * scales.T_ref_K)
    return rho * jnp.pi * scales.radius_m**2 * a


def _eff_terms(x, ma):
    return jnp.stack([jnp.ones_like(x), x, x * x, ma, ma * x, ma * ma], axis=-1)


@dataclass(frozen=True)
class QuadraticBaseline(AbstractCompressorFamily):
    """Quadratic polynomial in (Ma, x) for pressure ratio and efficiency (module docstring); no options."""

    name: ClassVar[str] = "quadratic_baseline"
    directions: ClassVar[tuple[str, ...]] = ("II",)
    predicts_efficiency: ClassVar[bool] = True
    batched_refit: ClassVar[bool] = True
    relative_cost: ClassVar[float] = 0.5
    description: ClassVar[str] = ("quadratic-polynomial baseline: Pi = 1 + a Ma^2 + c Ma x - b x^2, efficiency "
                                  "a quadratic in (x, Ma); default joint fit")

    def init_params(self, m: CompressorMap, scales: sc.Scales) -> dict:
        """Linear least squares of Pi - 1 on (Ma^2, Ma x, -x^2) and of eta on the six efficiency terms."""
        ma = np.asarray(sc.mach(scales, np.asarray(m.speed, float)))
        x = np.asarray(m.mass_flow, float) / float(reference_flow(scales))
        A = np.column_stack([ma**2, ma * x, -x**2])
        (a, c, b), *_ = np.linalg.lstsq(A, np.asarray(m.pressure_ratio, float) - 1.0, rcond=None)
        flow = {"a": np.asarray(max(a, 1e-3)), "b": np.asarray(max(b, 1e-3)), "c": np.asarray(c)}
        e = np.zeros(6)
        e[0] = 0.7
        if map_has_efficiency(m):
            ok = np.asarray(m.efficiency, float) > 0
            E = np.asarray(_eff_terms(x[ok], ma[ok]))
            e, *_ = np.linalg.lstsq(E, np.asarray(m.efficiency, float)[ok], rcond=None)
        return {"flow": flow, "eff": {"e": np.asarray(e, float)}}

    def transforms(self, params: dict):
        return {"flow": {"a": Positive(), "b": Positive(), "c": Identity()}, "eff": None}

    def pressure_ratio(self, params, scales, speed, mass_flow):
        f = params["flow"]
        ma = sc.mach(scales, speed)
        x = mass_flow / reference_flow(scales)
        return 1.0 + f["a"] * ma**2 + f["c"] * ma * x - f["b"] * x**2

    def efficiency(self, params, scales, speed, mass_flow):
        ma = sc.mach(scales, speed)
        x = mass_flow / reference_flow(scales)
        return soft_unit(_eff_terms(x, ma) @ params["eff"]["e"])

    def flow_limits(self, params, scales, speed):
        f = params["flow"]
        ma = sc.mach(scales, speed)
        r = (f["c"] + jnp.sqrt(f["c"] ** 2 + 4.0 * f["a"] * f["b"])) / (2.0 * f["b"])
        return jnp.zeros_like(ma), reference_flow(scales) * ma * r
