"""Compressor map families (spec 02): one module per family, a registry, and the fitted-model type."""

from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit, FamilyError
from jturbo.compressor.registry import family_names, get_family
from jturbo.compressor.scales import Scales, scales_for
from jturbo.family import PhysicsPenalty

__all__ = ["AbstractCompressorFamily", "CompressorFit", "FamilyError", "PhysicsPenalty", "Scales", "family_names",
           "get_family", "scales_for"]
