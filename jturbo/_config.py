"""The one place where jturbo's global JAX configuration is set.

Fitting needs float64: Levenberg-Marquardt on maps with pressure ratios near 1 and Jacobians spanning
many decades loses its last digits (and its convergence tests) in float32.
"""

import jax

#: the package version (here, so that low layers can name it without importing the whole package)
__version__ = "0.1.0"

jax.config.update("jax_enable_x64", True)
