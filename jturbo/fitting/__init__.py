"""jturbo.fitting — the differentiable fitting engine (knows nothing about turbochargers).

Public contract: docs/fitting_contract.md. Least squares (Levenberg-Marquardt, Gauss-Newton, optax
Adam / L-BFGS) of any residual(params, data) over parameter pytrees with transforms and free masks;
orthogonal distance regression; multistart and batch fitting as single vmapped solves; covariance
and delta-method uncertainty. See docs/fitting.md for the design and the measured performance.
"""

from jturbo.fitting.api import least_squares
from jturbo.fitting.batch import BatchSolver, bucket_size, fit_batch, fit_ragged, pad_to_bucket
from jturbo.fitting.covariance import delta_method
from jturbo.fitting.kernel import cache_info, clear_cache
from jturbo.fitting.multistart import MultistartSummary, multistart
from jturbo.fitting.odr import odr
from jturbo.fitting.options import SolverOptions
from jturbo.fitting.problem import FitInputError
from jturbo.fitting.result import FitResult
from jturbo.fitting.transforms import Identity, Interval, Positive, Transform

__all__ = [
    "least_squares",
    "SolverOptions",
    "odr",
    "multistart",
    "fit_batch",
    "fit_ragged",
    "BatchSolver",
    "bucket_size",
    "pad_to_bucket",
    "FitResult",
    "MultistartSummary",
    "delta_method",
    "Identity",
    "Positive",
    "Interval",
    "Transform",
    "FitInputError",
    "cache_info",
    "clear_cache",
]
