"""jturbo — turbocharger map fitting and engine system identification in pure, differentiable JAX."""

from jturbo import _config  # noqa: F401  (enables float64 before any array is made)
from jturbo.errors import FitError, JturboError, MapValidationError
from jturbo.maps import CompressorMap, TurbineMap
from jturbo.io import read_map, write_map
from jturbo.api import fit

from jturbo._config import __version__

__all__ = [
    "CompressorMap",
    "TurbineMap",
    "FitError",
    "JturboError",
    "MapValidationError",
    "fit",
    "read_map",
    "write_map",
    "__version__",
]
