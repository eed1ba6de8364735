"""Errors of the optimisation layer (subclasses of :class:`jturbo.errors.JturboError`).

* :class:`OptimizeInputError` -- the arguments of a solve are malformed: bounds with ``lower > upper``,
  a start whose structure or size differs from the bounds, a start outside the bounds, non-positive
  scales, a non-finite objective or constraint at the start. The message names the component (flat
  index and pytree path) and, in a batch, the instance.
* :class:`StudySpecError` -- a declarative calibration problem (a dict, as ``tomllib`` gives from a
  STUDY.toml) is malformed: an unknown control name, a constraint on an output the model lacks,
  infeasible bounds, a missing or mistyped key. ``path`` is the file (when known) and ``column`` the
  key inside it (``controls.EGR.lower``).
"""

from __future__ import annotations

from jturbo.errors import InputValidationError, JturboError


class OptimizeInputError(JturboError, ValueError):
    """Malformed arguments of a constrained solve (bounds, start, scales, non-finite start values)."""


class StudySpecError(InputValidationError):
    """A malformed declarative calibration problem (controls, objective, constraints)."""
