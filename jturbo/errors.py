"""Exceptions shared by the whole package.

Every error raised for bad user input names *where* (file, line/row, column) and *what was expected*,
so that a user can fix the file without reading a traceback.
"""

from __future__ import annotations


class JturboError(Exception):
    """Base class of all errors jturbo raises on purpose."""


class InputValidationError(JturboError, ValueError):
    """Malformed user input (a file or arrays): the message names where and what was expected.

    ``path``, ``line`` (file line number), ``row`` (1-based data row), ``column`` and ``expected`` are kept
    as attributes so that programs can act on them.
    """

    def __init__(
        self,
        problem: str,
        *,
        path: str | None = None,
        line: int | None = None,
        row: int | None = None,
        column: str | None = None,
        expected: str | None = None,
    ):
        self.problem = problem
        self.path = path
        self.line = line
        self.row = row
        self.column = column
        self.expected = expected
        where = []
        if path is not None:
            where.append(str(path))
        if line is not None:
            where.append(f"line {line}")
        if row is not None:
            where.append(f"data row {row}")
        if column is not None:
            where.append(f"column '{column}'")
        msg = problem
        if expected:
            msg += f" (expected {expected})"
        if where:
            msg = ", ".join(where) + ": " + msg
        super().__init__(msg)


class MapValidationError(InputValidationError):
    """A map (file or arrays) is malformed."""


class TimeSeriesValidationError(InputValidationError):
    """A time series (file or arrays) is malformed: names the file, line, data row and channel."""


class TraceValidationError(InputValidationError):
    """A cylinder-pressure trace or engine-description file (or arrays) is malformed."""


class FitError(JturboError, RuntimeError):
    """A fit failed (NaN residuals, singular problem, no convergence) and the caller asked to be told."""


class FitInputError(JturboError, ValueError):
    """The arguments of a fit are malformed (shapes, masks, transforms, initial guess outside bounds)."""
