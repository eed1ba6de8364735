"""The lab's batched refits: all protocol splits of a family's fit as one vmapped solve.

A family declares whether it can (``batched_refit``, :mod:`jturbo.family`); such a family's
``fit_masked_batch(problems, direction)`` fits every ``(map, fit_mask)`` problem at once with the result
of fitting ``map.select(fit_mask)`` one after the other (for the families on the default joint fit:
:mod:`jturbo.compressor.joint_batch`). None of the registered families declares it today: each has its
own staged, internal-coordinate or multistart procedure; the quadratic baseline of
``docs/example_family.md`` does. ``jturbo compare --no-batch`` / ``compare(batch=False)`` fits one split
after the other instead.
"""

from __future__ import annotations

from jturbo.compressor.joint_batch import fit_joint_batch  # noqa: F401  (the benchmark's batched solve)
from jturbo.family import AbstractFamily, FamilyError


def batch_mode(family) -> str | None:
    """``"joint"`` for a family that declares ``batched_refit``, else ``None`` (fitted one by one)."""
    return "joint" if isinstance(family, AbstractFamily) and family.batched_refit else None


def fit_masked(family, problems, direction: str = "II") -> list:
    """Batched fits of ``(map, fit_mask)`` problems (``batched_refit`` families only)."""
    if batch_mode(family) is None:
        raise FamilyError(f"family '{family.name}' does not declare batched_refit: it cannot be batched")
    return list(family.fit_masked_batch(problems, direction))
