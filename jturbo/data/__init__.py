"""Bundled sample maps (see ``PROVENANCE.md`` in this folder)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

DEFAULT_MAP = "gt35v_compressor.csv"
SAMPLE_MAPS = ("gt35v_compressor.csv", "nasa_hecc_vaned_diffuser_12mil.csv")


def sample_path(name: str = DEFAULT_MAP) -> Path:
    """Path of a bundled sample file (default: the GT35V compressor map)."""
    if name not in SAMPLE_MAPS:
        raise FileNotFoundError(f"no bundled sample '{name}'; bundled: {', '.join(SAMPLE_MAPS)}")
    return Path(str(resources.files(__package__).joinpath(name)))
