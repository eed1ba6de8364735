"""Synthetic truth for the grey-box family tests: known parameters and maps generated from them.

The parameter values are rounded versions of fits to the GT35V map (so the synthetic maps look like a
real automotive compressor: 7 speed lines 50-133 krpm, pressure ratio up to ~4), chosen strictly inside
every constraint of the fits. ``synthetic_map`` evaluates a family's own predict functions on each speed
line between 30 % and 90 % of the line's valid flow range (:meth:`CompressorFit.flow_limits`), with
optional Gaussian noise (relative on pressure ratio, absolute on efficiency), so a fit can be checked
against the parameters that made the data.
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from jturbo.compressor import CompressorFit, get_family, scales_for
from jturbo.maps import CompressorMap, MapMeta

SPEEDS = np.array([50400.0, 64200.0, 78000.0, 91800.0, 105600.0, 119400.0, 133100.0])
META = MapMeta(kind="compressor", name="synthetic grey-box truth", T_ref_K=298.0, p_ref_Pa=100000.0,
               diameter_m=0.076)

RATIONAL_FLOW = {"k1": np.array([0.5137, -0.2342]), "k2": np.array([-2.460, 0.8763]),
                 "k3": np.array([0.3643, -0.1448])}

TRUTH = {
    "canova": {
        "flow": RATIONAL_FLOW,
        "eff": {"b1": np.array([0.0, 2.232e6, -1.858e6, -4.289e5]),
                "b2": np.array([0.0, 8.860e3, -1.157e6, 1.164e6]),
                "b3": np.array([0.0, -6.552e4, 3.601e5, -2.528e5]),
                "P0": np.array([0.0, 9.171e3, -2.894e4, 2.603e4])},
    },
    "jensen_kristensen": {
        "flow": RATIONAL_FLOW,
        "eff": {"a1": np.array([56.13, -303.7, -2.0]), "a2": np.array([-9.227, 42.07, -1.125]),
                "a3": np.array([0.6028, -0.5553, 0.1363])},
    },
    "mueller": {
        "flow": {"w": np.array([0.1116, 0.007674]), "h": np.array([-0.8549, 1.2179, -0.45]),
                 "c": np.array([5.6058, -2.1349, 0.9320])},
        "eff": {"e": np.array([-0.8905, 4.0103, -1.7683]), "d": np.array([4.1197, -0.276, 0.4493]),
                "q": np.array([0.076, 0.0191])},
    },
}
TRUTH["canova_staged"] = TRUTH["canova"]


def truth(name: str) -> dict:
    return jax.tree_util.tree_map(lambda a: np.array(a, float), TRUTH[name])


def synthetic_map(name: str, n_per_line: int = 9, noise_pr: float = 0.0, noise_eff: float = 0.0,
                  seed: int = 0, frac=(0.3, 0.9)) -> CompressorMap:
    fam = get_family(name)
    template = CompressorMap(SPEEDS.repeat(2), np.tile([0.1, 0.2], SPEEDS.size), np.full(2 * SPEEDS.size, 2.0),
                             meta=META)
    scales, nominal = scales_for(template)
    assert not nominal
    fit = CompressorFit(fam, truth(name), scales, "II")
    speed, flow = [], []
    for s in SPEEDS:
        hi = float(fit.flow_limits(s)[1][0])
        q = np.linspace(frac[0] * hi, frac[1] * hi, n_per_line)
        speed.append(np.full_like(q, s))
        flow.append(q)
    speed, flow = np.concatenate(speed), np.concatenate(flow)
    pr = fit.predict_pressure_ratio(speed, flow)
    eta = fit.predict_efficiency(speed, flow)
    rng = np.random.default_rng(seed)
    pr = pr * (1.0 + noise_pr * rng.standard_normal(pr.size))
    eta = eta + noise_eff * rng.standard_normal(eta.size)
    return CompressorMap(speed, flow, pr, eta, meta=META)


@functools.lru_cache(maxsize=None)
def cached_map(name: str, noise_pr: float = 0.0, noise_eff: float = 0.0, seed: int = 0) -> CompressorMap:
    return synthetic_map(name, noise_pr=noise_pr, noise_eff=noise_eff, seed=seed)


def flat(tree) -> np.ndarray:
    return np.concatenate([np.ravel(np.asarray(a, float)) for a in jax.tree_util.tree_leaves(tree)])


def assert_params_close(got, want, rtol: float) -> None:
    """Every parameter leaf within ``rtol`` of the truth, relative to the leaf's largest |value|."""
    for g, w, path in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want),
                          [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(want)[0]]):
        g, w = np.asarray(g, float), np.asarray(w, float)
        scale = float(np.max(np.abs(w)))
        np.testing.assert_allclose(g, w, rtol=rtol, atol=rtol * scale, err_msg=f"parameter {path}")
