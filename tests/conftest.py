"""Shared test fixtures: where the shared data lives, and the canonical maps."""

from __future__ import annotations

from pathlib import Path

import pytest

import jturbo  # noqa: F401  (float64 on)

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
SHARED_DATA = SHARED / "data"
CANONICAL = SHARED_DATA / "maps" / "canonical"
CANONICAL_MAPS = sorted(CANONICAL.glob("*.csv"))


def kind_of(path: Path) -> str:
    for line in path.read_text().splitlines():
        if line.startswith("# kind:"):
            return line.split(":", 1)[1].strip()
    raise ValueError(f"{path} has no kind line")


COMPRESSOR_MAPS = [p for p in CANONICAL_MAPS if kind_of(p) == "compressor"]
TURBINE_MAPS = [p for p in CANONICAL_MAPS if kind_of(p) == "turbine"]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"shared data not found at {SHARED_DATA}: the suite expects ../shared beside the checkout")
    return SHARED_DATA


@pytest.fixture(scope="session")
def gt35v_path() -> Path:
    return CANONICAL / "gt35v_compressor.csv"
