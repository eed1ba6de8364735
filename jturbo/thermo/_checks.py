"""Input checks for the thermo kernels that only act on concrete (non-traced) values.

The kernels are pure JAX and must stay jit/vmap/grad-safe, so they never branch on values. Where an
argument can be out of its physical domain in a way that would otherwise give a silently wrong
number (e.g. a rich mixture fed to a lean-combustion composition), :func:`require` raises a
:class:`ThermoInputError` when called eagerly with concrete values; under ``jit``/``grad`` tracing the
check is skipped (the docstrings say what the kernel then does).
"""

from __future__ import annotations

import jax
import numpy as np

from jturbo.errors import JturboError


class ThermoInputError(JturboError, ValueError):
    """An argument of a thermo function is outside its physical domain."""


_TRACER_ERRORS = (
    jax.errors.TracerArrayConversionError,
    jax.errors.ConcretizationTypeError,
    jax.errors.TracerBoolConversionError,
)


def require(condition, message: str) -> None:
    """Raise :class:`ThermoInputError` with ``message`` if a concrete ``condition`` is not all true."""
    try:
        ok = bool(np.all(np.asarray(condition)))
    except _TRACER_ERRORS:
        return  # traced: cannot check without breaking jit; the kernel documents its behaviour
    if not ok:
        raise ThermoInputError(message)
