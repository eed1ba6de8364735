"""Mean value engine model (MVEM) library: control volumes and restrictions (spec 05 §5.7).

Modules (one job each):

- :mod:`~jturbo.mvem.components` — pure component equations (volume, restrictions, throttle,
  intercooler, engine, shaft, lags)
- :mod:`~jturbo.mvem.turbo` — compressor/turbine models: VEP4's own fits, bounded variants, and any
  fitted family of the project (``jturbo.fit`` results)
- :mod:`~jturbo.mvem.model` — assembly by name into one ODE right-hand side, diffrax integration, vmap
- :mod:`~jturbo.mvem.steady` — steady state by root solve (implicit differentiation)
- :mod:`~jturbo.mvem.vep4` — the VEP4 configuration from the bundled parameter files
"""

from jturbo import _config  # noqa: F401
from jturbo.mvem.model import (
    ConstantInputs,
    InterpolatedInputs,
    Lag,
    Link,
    Model,
    ModelError,
    Shaft,
    SolverOptions,
    Volume,
    compiled_batch_simulate,
    compiled_simulate,
    evaluate,
    named_outputs,
    rhs,
    simulate,
)

__all__ = ["ConstantInputs", "InterpolatedInputs", "Lag", "Link", "Model", "ModelError", "Shaft", "SolverOptions",
           "Volume", "compiled_batch_simulate", "compiled_simulate", "evaluate", "named_outputs", "rhs", "simulate"]
