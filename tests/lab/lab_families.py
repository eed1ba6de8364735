"""Tiny analytic compressor families for the lab tests (independent of the real families' progress).

``Quadratic``: Model I and II, default joint fit of the base contract (so it declares ``batched_refit``:
the lab fits its splits as one vmapped solve), closed-form everything:

    Pi   = 1 + Ma^2 (a0 + a1 Ma) - b (m / M0)^p            (p = ``power``, 2 or 1)
    m    = M0 ((Ma^2 (a0 + a1 Ma) + 1 - Pi) / b)^(1/p)      (Model I, the inverse)
    eta  = c0 + c1 x + c2 x^2,  x = m / (M0 Ma)
    flow limits: (0, the flow where Pi = 1)

with Ma the tip Mach number of the map's scales and M0 = 0.1 kg/s. ``Broken`` returns NaN for speeds
below ``nan_below`` (a model that is undefined outside the map); ``Spy`` records the maps it was fitted on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from jturbo.cli.compare import enable_compilation_cache
from jturbo.compressor import scales as sc
from jturbo.compressor.base import AbstractCompressorFamily
from jturbo.maps import CompressorMap, MapMeta
from testpaths import JAX_CACHE

M0 = 0.1

#: the lab test files share compiled solvers through the suite's persistent cache (testpaths.JAX_CACHE)
enable_compilation_cache(JAX_CACHE)


def head(flow, ma):
    return ma**2 * (flow["a"][0] + flow["a"][1] * ma)


@dataclass(frozen=True)
class Quadratic(AbstractCompressorFamily):
    name: ClassVar[str] = "quadratic_test"
    directions: ClassVar[tuple[str, ...]] = ("I", "II")
    predicts_efficiency: ClassVar[bool] = True
    batched_refit: ClassVar[bool] = True
    power: int = 2

    def init_params(self, m, scales):
        return {"flow": {"a": np.array([0.8, 0.2]), "b": np.asarray(0.5)},
                "eff": {"c": np.array([0.5, 0.2, -0.05])}}

    def pressure_ratio(self, params, scales, speed, mass_flow):
        ma = sc.mach(scales, speed)
        f = params["flow"]
        return 1.0 + head(f, ma) - f["b"] * (mass_flow / M0) ** self.power

    def mass_flow(self, params, scales, speed, pressure_ratio):
        ma = sc.mach(scales, speed)
        f = params["flow"]
        return M0 * ((head(f, ma) + 1.0 - pressure_ratio) / f["b"]) ** (1.0 / self.power)

    def efficiency(self, params, scales, speed, mass_flow):
        ma = sc.mach(scales, speed)
        x = mass_flow / (M0 * ma)
        c = params["eff"]["c"]
        return c[0] + c[1] * x + c[2] * x**2

    def flow_limits(self, params, scales, speed):
        ma = sc.mach(scales, speed)
        f = params["flow"]
        hi = M0 * (jnp.maximum(head(f, ma), 0.0) / f["b"]) ** (1.0 / self.power)
        return jnp.zeros_like(hi), hi


@dataclass(frozen=True)
class Broken(Quadratic):
    """Quadratic inside the map, NaN below ``nan_below`` [rpm]."""

    name: ClassVar[str] = "broken_test"
    nan_below: float = 45000.0

    def pressure_ratio(self, params, scales, speed, mass_flow):
        pr = super().pressure_ratio(params, scales, speed, mass_flow)
        return jnp.where(speed < self.nan_below, jnp.nan, pr)

    def efficiency(self, params, scales, speed, mass_flow):
        e = super().efficiency(params, scales, speed, mass_flow)
        return jnp.where(speed < self.nan_below, jnp.nan, e)


SEEN: list = []


@dataclass(frozen=True)
class Spy(Quadratic):
    """Records every map it is fitted on (in ``SEEN``) and returns the ``Quadratic`` fit of it (so that
    it shares Quadratic's compiled solver and predictions; its own procedure is not batchable)."""

    name: ClassVar[str] = "spy_test"
    batched_refit: ClassVar[bool] = False

    def fit_procedure(self, m, direction="II", **options):
        SEEN.append(m)
        return Quadratic().fit(m, direction, **options)


TRUE = {"flow": {"a": np.array([0.55, 0.12]), "b": np.asarray(0.9)},
        "eff": {"c": np.array([0.2, 0.9, -0.32])}}
META = MapMeta(kind="compressor", name="synthetic quadratic map", source="tests/lab/lab_families.py",
               T_ref_K=298.0, p_ref_Pa=100000.0, diameter_m=0.076)


def synthetic_map(params=TRUE, speeds=(60000.0, 80000.0, 100000.0, 120000.0, 140000.0), n=6, power=2,
                  noise=0.0, seed=0) -> CompressorMap:
    """Points of the ``Quadratic`` model with ``params`` on each speed line, from 25 % to 85 % of the
    line's zero-head flow (optionally with relative noise on the pressure ratio)."""
    fam = Quadratic(power=power)
    m0 = CompressorMap(np.array(speeds), np.full(len(speeds), 0.1), np.full(len(speeds), 1.5), meta=META)
    scales, _ = sc.scales_for(m0)
    rng = np.random.default_rng(seed)
    S, Q, R, E = [], [], [], []
    for s in speeds:
        _, hi = fam.flow_limits(params, scales, jnp.asarray(s))
        q = np.linspace(0.25, 0.85, n) * float(hi)
        pr = np.asarray(fam.pressure_ratio(params, scales, jnp.full(n, s), jnp.asarray(q)))
        eff = np.asarray(fam.efficiency(params, scales, jnp.full(n, s), jnp.asarray(q)))
        pr = pr * (1 + noise * rng.standard_normal(n))
        S.append(np.full(n, s))
        Q.append(q)
        R.append(pr)
        E.append(eff)
    return CompressorMap(np.concatenate(S), np.concatenate(Q), np.concatenate(R), np.concatenate(E), meta=META)
