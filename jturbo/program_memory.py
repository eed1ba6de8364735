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
MAPS_FILE = "/proc/self/maps"
LIMIT_FILE = "/proc/sys/vm/max_map_count"

_log = logging.getLogger("jturbo")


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
    """Drop JAX's in-memory compiled programs if this process holds more than ``fraction`` of its mappings.

    Returns True when it released them (then the count is logged on the ``jturbo`` logger at INFO).
    """
    count, limit = map_count(), map_limit()
    if count is None or limit is None or count <= fraction * limit:
        return False
    import jax

    jax.clear_caches()
    gc.collect()
    _log.info("jturbo: %d of at most %d memory mappings held by compiled programs; released JAX's compiled-"
              "program caches (now %s)", count, limit, map_count())
    return True
