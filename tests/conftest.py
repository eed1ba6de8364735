"""Shared test fixtures: where the shared data lives, and the canonical maps."""

from __future__ import annotations

from pathlib import Path

import pytest

import jturbo  # noqa: F401  (float64 on)

from testpaths import (  # noqa: F401  (re-exported for fixtures)
    CANONICAL,
    CANONICAL_MAPS,
    COMPRESSOR_MAPS,
    REPO,
    SHARED,
    SHARED_DATA,
    TURBINE_MAPS,
    kind_of,
)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"shared data not found at {SHARED_DATA}: the suite expects ../shared beside the checkout")
    return SHARED_DATA


@pytest.fixture(scope="session")
def gt35v_path() -> Path:
    return CANONICAL / "gt35v_compressor.csv"
