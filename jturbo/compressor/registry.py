"""Compressor family registry: name -> family class (``module:Class``, imported on first use).

Adding a family is one module plus one line here (:class:`jturbo.family.Registry`).
"""

from __future__ import annotations

from jturbo.compressor.base import AbstractCompressorFamily, FamilyError  # noqa: F401  (re-exported)
from jturbo.family import Registry

REGISTRY = Registry("compressor", AbstractCompressorFamily, {
    "canova": "jturbo.compressor.canova:Canova",
    "canova_staged": "jturbo.compressor.canova_staged:CanovaStaged",
    "jensen_kristensen": "jturbo.compressor.jensen_kristensen:JensenKristensen",
    "mueller": "jturbo.compressor.mueller:Mueller",
    "zslm": "jturbo.compressor.zslm:ZSLM",
    "ellipse": "jturbo.compressor.ellipse:Ellipse",
    "mlp": "jturbo.compressor.mlp:CompressorMLP",
    "mlp_model1": "jturbo.compressor.mlp:CompressorMLPModel1",
    "mls": "jturbo.compressor.mls:MLS",
    "hybrid": "jturbo.compressor.hybrid:Hybrid",
})

family_names = REGISTRY.family_names
family_class = REGISTRY.family_class
get_family = REGISTRY.get_family
