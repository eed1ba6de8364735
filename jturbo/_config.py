"""The one place where jturbo's global JAX configuration is set.

Fitting needs float64: Levenberg-Marquardt on maps with pressure ratios near 1 and Jacobians spanning
many decades loses its last digits (and its convergence tests) in float32.
"""

import jax

jax.config.update("jax_enable_x64", True)
