"""Memory a fit will need, and the memory this machine has, checked before the work starts.

Most families fit in memory linear in the number of map points with small constants (a 200 000-point
map needs tens of MB). The data-driven families do not (issue 18 item 12: a 200 000-row map made the
MLS fit ask XLA for 420 GB and die with ``RESOURCE_EXHAUSTED``):

- ``mls`` (and ``hybrid``, which fits an MLS member): the leave-one-speed-line-out radius fit evaluates
  the MLS kernel of every node at every node, ``n x n`` pairs (padded to the node bucket);
- ``mlp`` / ``mlp_model1``: the multistart trains ``n_starts`` networks at once, memory ``n_starts x n``.

A family states its estimate as ``fit_memory_bytes(n_points, n_lines) -> bytes or None`` (None: no
estimate, memory linear with small constants). :func:`check_fit_memory` compares it with the memory
available (``MemAvailable`` of ``/proc/meminfo``, else ``os.sysconf``) and refuses a fit that cannot
fit, saying how many points the family can take on this machine. The per-pair and per-point constants
are XLA's own buffer sizes of the compiled programs (``memory_analysis()``), measured at several sizes
and recorded in ``docs/notes/fit_memory.md``.
"""

from __future__ import annotations

import os

from jturbo.errors import JturboError

#: share of the available memory a fit may plan to use (the rest: the process, its arrays, the OS)
USABLE_FRACTION = 0.8


class InsufficientMemoryError(JturboError):
    """A fit would need more memory than this machine has available."""


def available_memory_bytes() -> int | None:
    """Memory available to new allocations [bytes]: ``MemAvailable`` of ``/proc/meminfo`` (Linux), else
    free physical pages x page size (``os.sysconf``); None when neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _gb(b: float) -> str:
    return f"{b / 1e9:.3g} GB" if b >= 1e8 else f"{b / 1e6:.3g} MB"


def max_points(estimate, n_lines: int, budget: float, upper: int) -> int:
    """The largest point count ``n <= upper`` with ``estimate(n, n_lines) <= budget`` (0 if none;
    the estimate grows with n)."""
    lo, hi = 0, int(upper)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if estimate(mid, n_lines) <= budget:
            lo = mid
        else:
            hi = mid - 1
    return lo


def check_fit_memory(family, m, available: int | None = None) -> float | None:
    """Raise :class:`InsufficientMemoryError` when ``family`` would need more than
    :data:`USABLE_FRACTION` of the available memory to fit map ``m``; returns the estimate [bytes]
    (None when the family gives none, or the available memory is unknown)."""
    need = family.fit_memory_bytes(m.n_points, m.n_lines)  # a hook of every family (jturbo.family)
    if need is None:
        return None
    available = available_memory_bytes() if available is None else available
    if available is None:
        return need
    budget = USABLE_FRACTION * available
    if need > budget:
        n_max = max_points(family.fit_memory_bytes, m.n_lines, budget, m.n_points)
        raise InsufficientMemoryError(
            f"the {family.name} fit of this {m.n_points}-point map would need about {_gb(need)} of memory "
            f"({family.memory_reason}); this machine has {_gb(available)} available, enough for about "
            f"{n_max} points with this family. Thin the map (fewer points per speed line) or use a "
            f"family whose memory grows linearly with the points (e.g. canova)")
    return need
