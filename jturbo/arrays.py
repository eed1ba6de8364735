"""numpy on the host, ``jax.numpy`` under tracing: the array namespace of a function's inputs.

Model functions are written once and called in two ways: inside compiled fits (JAX tracers) and in the
set-up around them (start values, scales, reference quantities, with numpy inputs). Every ``jnp`` call on
host values is an eager JAX operation, compiled (or loaded from the persistent cache) once per process
and operation: in a fresh ``jturbo compare`` process a few hundred of them cost about a second. Functions
that are used on the host pick their namespace with :func:`array_namespace` and convert with
:func:`asarray`, so host inputs give numpy results and traced inputs traced ones.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def is_jax(x) -> bool:
    """Whether ``x`` is a JAX array or tracer."""
    return isinstance(x, jax.Array)


def array_namespace(*args):
    """``jax.numpy`` if any leaf of ``args`` is a JAX array or tracer, else ``numpy``."""
    return jnp if any(is_jax(x) for x in jax.tree_util.tree_leaves(args)) else np


def asarray(x):
    """``x`` itself when it is a JAX array or tracer; ``jax.numpy.asarray(x)`` for a nested sequence that
    holds one; else ``numpy.asarray(x)``."""
    if is_jax(x):
        return x
    return jnp.asarray(x) if array_namespace(x) is jnp else np.asarray(x)
