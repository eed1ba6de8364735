"""jturbo — turbocharger map fitting and engine system identification in pure, differentiable JAX."""

from jturbo import _config  # noqa: F401  (enables float64 before any array is made)
from jturbo.errors import FitError, JturboError, MapValidationError
from jturbo.maps import CompressorMap, TurbineMap

__version__ = "0.1.0"

__all__ = [
    "CompressorMap",
    "TurbineMap",
    "FitError",
    "JturboError",
    "MapValidationError",
    "__version__",
]
