"""Shared, session-scoped turbine maps and fits (compiled solvers are reused across the test files)."""

from __future__ import annotations

import pytest
from turbine_data import TURBOTOOLS

from jturbo.io import read_map
from jturbo.turbine import get_family
from jturbo.turbine.synthetic import synthetic_vgt_map


@pytest.fixture(scope="session")
def turbotools():
    return read_map(TURBOTOOLS)


@pytest.fixture(scope="session")
def synthetic_exact():
    """Noise-free SYNTHETIC VGT map (4 vane positions) and its truth."""
    return synthetic_vgt_map(flow_noise=0.0, efficiency_noise=0.0, seed=0)


@pytest.fixture(scope="session")
def synthetic_noisy():
    """SYNTHETIC VGT map with the default noise (0.5 % flow, 0.5 points efficiency), seed 0."""
    return synthetic_vgt_map(seed=0)


@pytest.fixture(scope="session")
def canova_turbotools(turbotools):
    return get_family("canova_turbine").fit(turbotools)


@pytest.fixture(scope="session")
def staged_turbotools(turbotools):
    return get_family("canova_turbine_staged").fit(turbotools)


@pytest.fixture(scope="session")
def canova_synthetic_exact(synthetic_exact):
    return get_family("canova_turbine").fit(synthetic_exact[0])


@pytest.fixture(scope="session")
def canova_synthetic_noisy(synthetic_noisy):
    return get_family("canova_turbine").fit(synthetic_noisy[0])


@pytest.fixture(scope="session")
def mlp_synthetic(synthetic_noisy):
    return get_family("mlp_turbine", n_starts=3).fit(synthetic_noisy[0])


@pytest.fixture(scope="session")
def nozzle_vgt(synthetic_exact):
    """Moraal's VGT nozzle (speed-independent, as in the source) at known parameters on the SYNTHETIC VGT
    layout: (map, true params, generator, fit)."""
    import numpy as np

    from jturbo.maps import TurbineMap
    from jturbo.turbine import TurbineFit, scales_for

    m0 = synthetic_exact[0]
    fam = get_family("vgt_nozzle", centrifugal=False)
    true = {"flow": {"A": np.array([0.35, 0.9, -0.2]), "g": np.array([0.12, -0.06, -0.03])},
            "eff": {"a": np.zeros((4, 6))}}
    gen = TurbineFit(fam, true, scales_for(m0)[0])
    q = gen.predict_mass_flow(m0.speed, m0.expansion_ratio, m0.vane_position)
    m = TurbineMap(speed=m0.speed, mass_flow=q, expansion_ratio=m0.expansion_ratio, efficiency=m0.efficiency,
                   vane_position=m0.vane_position, meta=m0.meta)
    return m, true, gen, fam.fit(m)
