"""jturbo — turbocharger map fitting and engine system identification in pure, differentiable JAX.

``import jturbo`` loads JAX and the map, I/O and fitting entry points only (no pandas, matplotlib, SciPy
or tqdm until a reader, plot or progress bar needs them) and writes nothing. JAX's persistent
compilation cache is switched on by :func:`jturbo.fit` and every ``jturbo`` command
(:mod:`jturbo.runtime`: ``~/.cache/jturbo/jax``; ``JTURBO_CACHE_DIR`` moves it, ``JTURBO_NO_CACHE=1``
turns it off).
"""

from jturbo import _config  # noqa: F401  (enables float64 before any array is made)
from jturbo.errors import FitError, JturboError, MapValidationError
from jturbo.maps import CompressorMap, TurbineMap
from jturbo.io import read_map, write_map
from jturbo.api import fit
from jturbo import runtime  # noqa: F401  (jturbo.runtime.enable_cache() for a script's own jit code)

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
