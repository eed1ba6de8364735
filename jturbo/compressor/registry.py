"""Compressor family registry: name -> family class (``module:Class``, imported on first use).

Adding a family is one module plus one line here.
"""

from __future__ import annotations

import importlib

from jturbo.compressor.base import AbstractCompressorFamily, FamilyError

_FAMILIES: dict[str, str] = {
    "canova": "jturbo.compressor.canova:Canova",
    "canova_staged": "jturbo.compressor.canova:CanovaStaged",
    "jensen_kristensen": "jturbo.compressor.jensen_kristensen:JensenKristensen",
    "mueller": "jturbo.compressor.mueller:Mueller",
    "zslm": "jturbo.compressor.zslm:ZSLM",
    "ellipse": "jturbo.compressor.ellipse:Ellipse",
    "mlp": "jturbo.compressor.mlp:CompressorMLP",
    "mlp_model1": "jturbo.compressor.mlp:CompressorMLPModel1",
    "mls": "jturbo.compressor.mls:MLS",
    "hybrid": "jturbo.compressor.hybrid:Hybrid",
}


def family_names() -> list[str]:
    return list(_FAMILIES)


def get_family(name: str | AbstractCompressorFamily, **options) -> AbstractCompressorFamily:
    """The family registered as ``name`` (options are the family's dataclass fields)."""
    if isinstance(name, AbstractCompressorFamily):
        return name
    try:
        target = _FAMILIES[name]
    except KeyError:
        raise FamilyError(f"unknown compressor family '{name}'; known: {', '.join(_FAMILIES)}") from None
    module, cls = target.split(":")
    return getattr(importlib.import_module(module), cls)(**options)
