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
