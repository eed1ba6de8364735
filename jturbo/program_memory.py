"""Compiled XLA programs against the process's memory-map limit: count the mappings, release before the limit.

XLA:CPU gives every kernel of a compiled program memory regions of its own (about three mappings a kernel:
code, read-only data, data; measured on jaxlib 0.10: a fitted family's Levenberg-Marquardt program holds
tens of kernels, a mid-sized gradient program about 80, i.e. ~250 mappings). JAX keeps each compiled
program as long as its jitted function lives, and jturbo's solver caches keep the jitted functions. Linux
refuses a process more than ``vm.max_map_count`` mappings (65 530 by default); when XLA cannot map the
next kernel the whole process dies — a segmentation fault or an abort while compiling or serialising a
program, with no Python error. A long-lived process that compiles many different programs (a notebook
that fits many maps and then builds an engine model, a batch script over maps of different sizes, a
worker of the fitting pool, a test worker) reaches it after a few hundred programs.

:func:`release_if_near_limit` is called at the start of each fit-level entry point (:func:`jturbo.fit`,
each family of a lab comparison, each task of a worker pool): when the process holds more than
``fraction`` of its limit it drops JAX's in-memory caches (:func:`jax.clear_caches`), which frees every
compiled program nothing is running; later calls compile again (or load from the persistent cache,
:mod:`jturbo.runtime`). Results are unchanged; the cost is the recompilation.

Not every mapping is a compiled program (large NumPy and JAX buffers, shared libraries, compiled objects
that live code still holds): what a release leaves is the process's *residual*. A release is due only when
the count exceeds both ``fraction`` of the limit and the residual of the last release plus
:data:`HEADROOM` of the limit, so a process whose residual is itself above ``fraction`` of the limit does
not drop and recompile its programs before every fit (measured in the test suite: a worker with ~30 000
residual mappings released after every test, and the suite ran twice as long).

Linux only (``/proc/self/maps``, ``/proc/sys/vm/max_map_count``); elsewhere the count is unknown and
nothing is released.
"""

from __future__ import annotations

import gc
import logging

#: the share of ``vm.max_map_count`` beyond which :func:`release_if_near_limit` releases the programs: one
#: call of a large program (an engine operating point's Jacobian) can map thousands of regions, so half the
#: limit is kept free
DEFAULT_FRACTION = 0.5
#: the share of the limit that must have been mapped since the last release before the next one is due
HEADROOM = 0.1
#: beyond this share of the limit a release is always due (whatever the residual)
ALWAYS = 0.85
MAPS_FILE = "/proc/self/maps"
LIMIT_FILE = "/proc/sys/vm/max_map_count"

_log = logging.getLogger("jturbo")
#: the mappings left right after the last release in this process (None: no release yet)
_residual: int | None = None


def map_count() -> int | None:
    """The number of memory mappings this process holds (lines of ``/proc/self/maps``); None where unknown."""
    try:
        with open(MAPS_FILE, "rb") as f:
            return f.read().count(b"\n")
    except OSError:
        return None


def map_limit() -> int | None:
    """The most mappings the kernel allows one process (``vm.max_map_count``); None where unknown."""
    try:
        with open(LIMIT_FILE) as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None


def release_if_near_limit(fraction: float = DEFAULT_FRACTION) -> bool:
    """Drop JAX's in-memory compiled programs if this process holds more than ``fraction`` of its mappings
    and more than :data:`HEADROOM` of the limit beyond what the last release left (module docstring), or
    more than :data:`ALWAYS` of the limit in any case.

    Returns True when it released them (then the count is logged on the ``jturbo`` logger at INFO).
    """
    global _residual
    count, limit = map_count(), map_limit()
    if count is None or limit is None:
        return False
    due = fraction * limit if _residual is None else max(fraction * limit, _residual + HEADROOM * limit)
    if count <= min(due, ALWAYS * limit):
        return False
    import jax

    jax.clear_caches()
    gc.collect()
    after = map_count()
    _residual = after
    _log.info("jturbo: %d of at most %d memory mappings held by compiled programs; released JAX's compiled-"
              "program caches (now %s)", count, limit, after)
    return True
