"""Parameter transforms: the solver works in an unconstrained space u, the model sees physical x = T(u).

Constraints are expressed as smooth bijections instead of clipping (ARCHITECTURE "A model family"):

* :class:`Identity`   x = u                                   (no constraint)
* :class:`Positive`   x = lo + softplus(u) = lo + log(1 + e^u) (x > lo, default lo = 0)
* :class:`Interval`   x = lo + (hi - lo) * sigmoid(u)          (lo < x < hi)

The inverse maps an initial guess in physical units to u:

* softplus^-1(t) = t + log(-expm1(-t))   (t = x - lo > 0; stable for tiny and huge t)
* sigmoid^-1(q)  = log(q) - log1p(-q)    (q = (x - lo)/(hi - lo) in (0, 1))

Transforms are plain, hashable Python objects (leaves of a "transform pytree" shaped like the
parameters, or a single transform for every leaf). Internally they are applied element-wise to the
flat parameter vector through static index groups (:class:`FlatTransform`), so a problem without
constraints pays nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

IDENTITY, POSITIVE, INTERVAL = 0, 1, 2


class Transform:
    """Base class of a leaf-wise bijection between unconstrained u and physical x."""

    code: int = IDENTITY

    def bounds(self) -> tuple[Any, Any]:
        """(lo, hi) broadcastable to the leaf; ``nan`` where a side is unbounded."""
        return np.nan, np.nan

    def describe(self) -> str:
        return type(self).__name__ + "()"


@dataclass(frozen=True)
class Identity(Transform):
    """x = u: no constraint."""

    code = IDENTITY


def _key(*values) -> tuple:
    return tuple((np.shape(v), np.asarray(v, float).tobytes()) for v in values)


@dataclass(frozen=True, eq=False)
class Positive(Transform):
    """x = lo + softplus(u), so x > lo (default lo = 0; ``lo`` may be an array like the leaf)."""

    lo: Any = 0.0
    code = POSITIVE

    def __post_init__(self):
        if not np.all(np.isfinite(np.asarray(self.lo, float))):
            raise ValueError(f"Positive(lo={self.lo!r}): expected a finite lower bound")

    def __hash__(self):
        return hash(("Positive",) + _key(self.lo))

    def __eq__(self, other):
        return isinstance(other, Positive) and _key(self.lo) == _key(other.lo)

    def bounds(self):
        return self.lo, np.nan

    def describe(self) -> str:
        return f"Positive(lo={self.lo!r})"


@dataclass(frozen=True, eq=False)
class Interval(Transform):
    """x = lo + (hi - lo) * sigmoid(u), so lo < x < hi (``lo``/``hi`` may be arrays like the leaf)."""

    lo: Any
    hi: Any
    code = INTERVAL

    def __post_init__(self):
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if not np.all(np.isfinite(lo)) or not np.all(np.isfinite(hi)) or not np.all(hi > lo):
            raise ValueError(f"Interval(lo={self.lo!r}, hi={self.hi!r}): expected finite lo < hi")

    def __hash__(self):
        return hash(("Interval",) + _key(self.lo, self.hi))

    def __eq__(self, other):
        return isinstance(other, Interval) and _key(self.lo, self.hi) == _key(other.lo, other.hi)

    def bounds(self):
        return self.lo, self.hi

    def describe(self) -> str:
        return f"Interval(lo={self.lo!r}, hi={self.hi!r})"


def is_transform(obj) -> bool:
    return isinstance(obj, Transform)


# ----------------------------------------------------------------------------- element-wise kernels


def softplus(u):
    """log(1 + e^u), overflow-safe."""
    return jnp.logaddexp(u, 0.0)


def softplus_inv(t):
    """Inverse of softplus for t > 0: t + log(-expm1(-t))."""
    return t + jnp.log(-jnp.expm1(-t))


def sigmoid(u):
    """1 / (1 + e^-u) (``lax.logistic``: full relative precision for very negative u)."""
    return jax.nn.sigmoid(u)


def logit(q):
    return jnp.log(q) - jnp.log1p(-q)


@dataclass(frozen=True)
class FlatTransform:
    """Transforms of a flat vector, grouped by kind with static indices.

    ``pos_idx``/``int_idx`` index the flat vector; the bounds (``lo``/``hi`` arrays of the matching
    lengths) are *dynamic* arguments, so changing a bound value does not recompile.
    """

    n: int
    pos_idx: tuple[int, ...] = ()
    int_idx: tuple[int, ...] = ()

    @property
    def is_identity(self) -> bool:
        return not self.pos_idx and not self.int_idx

    def forward(self, u, bounds):
        """Physical x from unconstrained u. ``bounds = (pos_lo, int_lo, int_hi)``."""
        if self.is_identity:
            return u
        pos_lo, int_lo, int_hi = bounds
        x = u
        if self.pos_idx:
            i = np.asarray(self.pos_idx)
            x = x.at[i].set(pos_lo + softplus(u[i]))
        if self.int_idx:
            i = np.asarray(self.int_idx)
            x = x.at[i].set(int_lo + (int_hi - int_lo) * sigmoid(u[i]))
        return x

    def inverse(self, x, bounds):
        """Unconstrained u from physical x (x must lie strictly inside the domain)."""
        if self.is_identity:
            return x
        pos_lo, int_lo, int_hi = bounds
        u = x
        if self.pos_idx:
            i = np.asarray(self.pos_idx)
            u = u.at[i].set(softplus_inv(x[i] - pos_lo))
        if self.int_idx:
            i = np.asarray(self.int_idx)
            u = u.at[i].set(logit((x[i] - int_lo) / (int_hi - int_lo)))
        return u
