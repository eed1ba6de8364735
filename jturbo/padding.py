"""Padding and bucketing of batch and point sizes: the one place that decides how large an array becomes.

Every distinct input shape is a new XLA compilation (seconds), while a padded entry costs next to nothing.
So fits and predictions pad their per-point (or per-problem) arrays to one of a few *bucket* sizes: maps
with 40 and 200 points share the program compiled for 256. Padding entries are copies of a real entry
(the last by default; finite wherever the real ones are) and are masked out by zero weights
(:func:`point_mask`) or dropped from the output, so padding never changes a fitted number.

- :func:`bucket_size`: the smallest bucket >= n; beyond the largest bucket either an error
  (``beyond="raise"``), the next multiple of the largest (``"multiple"``) or n itself (``"exact"``).
- :func:`pad_to`: an array padded along axis 0 to a size (copies of the last or first entry, or a value).
- :func:`point_mask`: 1 for the n real entries, 0 for the padding.
- :func:`pad_tree`: every leaf of a pytree padded (repeating its last point), with the mask.
- :func:`chunked_size`: the size of a prediction call that runs in chunks (a multiple of the chunk up to
  ``chunk * n_chunks`` points, then the next bucket).

The bucket tables stay with their users (each documents why its sizes), the rule lives here.
"""

from __future__ import annotations

from typing import Sequence

import jax
import numpy as np

from jturbo.errors import FitInputError

#: buckets of :func:`jturbo.fitting.fit_ragged` (dataset sizes)
DEFAULT_BUCKETS = (16, 32, 64, 128, 256, 512, 1024, 2048, 4096)

BEYOND = ("raise", "multiple", "exact")


def bucket_size(n: int, buckets: Sequence[int] = DEFAULT_BUCKETS, *, beyond: str = "raise") -> int:
    """Smallest of ``buckets`` >= ``n``; above the largest: ``beyond="raise"`` raises
    :class:`jturbo.errors.FitInputError`, ``"multiple"`` gives the next multiple of the largest bucket,
    ``"exact"`` gives ``n`` (a shape of its own)."""
    if beyond not in BEYOND:
        raise FitInputError(f"beyond must be one of {BEYOND}, got {beyond!r}")
    n = int(n)
    ordered = sorted(int(b) for b in buckets)
    for b in ordered:
        if b >= n:
            return b
    if beyond == "multiple":
        step = ordered[-1]
        return int(-(-n // step) * step)
    if beyond == "exact":
        return n
    raise FitInputError(f"{n} points exceed the largest bucket {ordered[-1]}; pass larger buckets")


def chunked_size(n: int, chunk: int, n_chunks: int, buckets: Sequence[int]) -> int:
    """Padded size of a call of ``n`` points evaluated in chunks of ``chunk``: 0 for no points, a multiple
    of ``chunk`` up to ``chunk * n_chunks``, then :func:`bucket_size` over ``buckets`` (n itself above)."""
    if n <= 0:
        return 0
    if n <= chunk * n_chunks:
        return -(-n // chunk) * chunk
    return bucket_size(n, buckets, beyond="exact")


def pad_to(a, size: int, fill="last") -> np.ndarray:
    """``a`` (numpy, leading axis = entries) padded along axis 0 to ``size`` entries: copies of its last
    entry (``fill="last"``), of its first (``"first"``), or the number ``fill``. ``size`` below the length
    of ``a`` raises :class:`jturbo.errors.FitInputError`; an empty ``a`` can be padded with a number only."""
    a = np.asarray(a)
    n = a.shape[0]
    if size < n:
        raise FitInputError(f"cannot pad {n} entries to {size}")
    if size == n:
        return a
    if isinstance(fill, str):
        if fill not in ("last", "first"):
            raise FitInputError(f"fill must be 'last', 'first' or a number, got {fill!r}")
        if n == 0:
            raise FitInputError(f"nothing to repeat: an empty array can only be padded with a number (fill={fill!r})")
        extra = np.repeat(a[-1:] if fill == "last" else a[:1], size - n, axis=0)
    else:
        extra = np.full((size - n,) + a.shape[1:], fill, dtype=np.result_type(a, np.asarray(fill)))
    return np.concatenate([a, extra], axis=0)


def point_mask(n: int, size: int) -> np.ndarray:
    """1.0 for the ``n`` real entries, 0.0 for the ``size - n`` padding entries."""
    return np.concatenate([np.ones(int(n)), np.zeros(int(size) - int(n))])


def leading_size(tree, what: str) -> int:
    """The common leading-axis length of every leaf of ``tree`` (a scalar leaf or two lengths raise)."""
    leaves = jax.tree_util.tree_leaves(tree)
    sizes = {int(np.shape(x)[0]) for x in leaves if np.ndim(x) >= 1}
    scalars = [x for x in leaves if np.ndim(x) == 0]
    if scalars or len(sizes) != 1:
        raise FitInputError(f"{what}: every leaf needs the same leading batch axis, got sizes {sorted(sizes)}"
                            + (" and scalars" if scalars else ""))
    return sizes.pop()


def pad_tree(dataset, size: int):
    """Every leaf of ``dataset`` (leading axis = points) padded to ``size`` by repeating the last point.

    Returns ``(padded dataset, mask)`` with mask[i] = 1 for real points, 0 for padding."""
    n = leading_size(dataset, "dataset")
    if n > size:
        raise FitInputError(f"dataset has {n} points, more than the bucket size {size}")
    if n == 0:
        raise FitInputError("dataset has no points")
    return jax.tree_util.tree_map(lambda x: pad_to(x, size), dataset), point_mask(n, size)
