"""Surge, zero-slope and choke lines of a compressor map: extraction from the speed lines, polynomial fits.

Extraction rules (one point per measured speed line, lines in ascending speed):

- **surge point** (``rule="min_flow"``, default): the lowest-flow measured point of the line — the last
  stable point the supplier measured before surge.
- **zero-slope point** (``rule="zero_slope"``): the point where dPi/dm = 0 (the top of the speed line,
  spec 02 §2.5). It is the highest-pressure-ratio point of the line; with ``refine=True`` and an
  interior maximum, the vertex of the parabola through the maximum and its two neighbours (kept only if
  it lies between those neighbours). A line whose pressure ratio falls monotonically with flow (no
  positive-slope segment was measured) has its top at the lowest-flow point, so there the zero-slope
  point equals the surge point.
- **choke point**: the highest-flow measured point of the line.

Line fits (thesis §2.4.1: surge line 2nd order, choke line 4th order): a polynomial ``y = p(x)`` through
the per-line points, by least squares. ``x`` and ``y`` are any two of ``"speed"``, ``"mass_flow"``,
``"pressure_ratio"`` (default: pressure ratio as a function of corrected flow, the map plane). The
polynomial is held in the centred, scaled variable ``xi = (x - x_center) / x_scale`` (``xi`` in
[-1, 1] over the fitted points), which keeps the normal equations well conditioned whatever the flow
unit; ``coef`` are the coefficients of ``xi`` in ascending order. A map with fewer lines than
``order + 1`` cannot determine the requested order: the order is reduced to ``n_lines - 1`` and a
:class:`BoundaryOrderWarning` says so (``BoundaryLine.order`` records what was fitted,
``requested_order`` what was asked).

All fits are plain numpy (they run once per map); :func:`evaluate_polynomial` and
:func:`evaluate_line` are pure ``jax.numpy`` and can be used inside jitted models.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jturbo.errors import JturboError
from jturbo.maps import CompressorMap

VARIABLES = ("speed", "mass_flow", "pressure_ratio")
SURGE_RULES = ("min_flow", "zero_slope")
SURGE_ORDER = 2
CHOKE_ORDER = 4


class BoundaryError(JturboError, ValueError):
    """A boundary line cannot be extracted or fitted (bad variable name, empty map, ...)."""


class BoundaryOrderWarning(UserWarning):
    """The requested polynomial order was reduced because the map has too few speed lines."""


class LinePoints(NamedTuple):
    """One point per speed line (ascending speed): map units of speed, corrected flow, pressure ratio."""

    speed: np.ndarray
    mass_flow: np.ndarray
    pressure_ratio: np.ndarray
    line: np.ndarray  # speed-line index of the map

    def get(self, name: str) -> np.ndarray:
        _check_variable(name)
        return getattr(self, name)


class BoundaryLine(NamedTuple):
    """A fitted boundary polynomial ``y = sum_i coef[i] * xi**i``, ``xi = (x - x_center) / x_scale``."""

    coef: np.ndarray
    x_center: float
    x_scale: float
    x: str
    y: str
    order: int
    requested_order: int
    x_range: tuple[float, float]
    kind: str  # "surge", "zero_slope", "choke" or "custom"


def _check_variable(name: str) -> None:
    if name not in VARIABLES:
        raise BoundaryError(f"unknown map variable '{name}' (expected one of {', '.join(VARIABLES)})")


def _line_order(m: CompressorMap):
    if m.n_points == 0:
        raise BoundaryError("the map has no points: no boundary lines can be extracted")
    speeds = m.line_speeds
    return np.argsort(speeds, kind="stable")


def _points(m: CompressorMap, pick) -> LinePoints:
    s, q, r, idx = [], [], [], []
    speed, flow, pr = (np.asarray(a, float) for a in (m.speed, m.mass_flow, m.pressure_ratio))
    for i in _line_order(m):
        ix = m.line_points(int(i))  # sorted by flow
        qq, rr = pick(flow[ix], pr[ix])
        s.append(float(np.mean(speed[ix])))
        q.append(qq)
        r.append(rr)
        idx.append(int(i))
    return LinePoints(np.array(s), np.array(q), np.array(r), np.array(idx, dtype=np.int64))


def surge_points(m: CompressorMap, rule: str = "min_flow", refine: bool = True) -> LinePoints:
    """Surge point of each speed line: its lowest-flow point (``"min_flow"``) or its zero-slope point."""
    if rule == "min_flow":
        return _points(m, lambda q, r: (float(q[0]), float(r[0])))
    if rule == "zero_slope":
        return zero_slope_points(m, refine=refine)
    raise BoundaryError(f"unknown surge rule '{rule}' (expected one of {', '.join(SURGE_RULES)})")


def choke_points(m: CompressorMap) -> LinePoints:
    """Choke point of each speed line: its highest-flow measured point."""
    return _points(m, lambda q, r: (float(q[-1]), float(r[-1])))


def _top(q: np.ndarray, r: np.ndarray, refine: bool):
    j = int(np.argmax(r))
    if not refine or j == 0 or j == len(r) - 1:
        return float(q[j]), float(r[j])
    # parabola through (q[j-1], r[j-1]), (q[j], r[j]), (q[j+1], r[j+1]); its vertex is the zero-slope point
    c2, c1, c0 = np.polyfit(q[j - 1:j + 2], r[j - 1:j + 2], 2)
    if c2 >= 0:
        return float(q[j]), float(r[j])
    qv = -c1 / (2.0 * c2)
    if not (q[j - 1] < qv < q[j + 1]):
        return float(q[j]), float(r[j])
    return float(qv), float(np.polyval([c2, c1, c0], qv))


def zero_slope_points(m: CompressorMap, refine: bool = True) -> LinePoints:
    """Zero-slope (top) point of each speed line (see module docstring for the rule)."""
    return _points(m, lambda q, r: _top(q, r, refine))


def fit_boundary(points: LinePoints, order: int, x: str = "mass_flow", y: str = "pressure_ratio",
                 kind: str = "custom") -> BoundaryLine:
    """Least-squares polynomial ``y = p(x)`` of ``order`` through the per-line ``points``.

    The order is reduced (with a :class:`BoundaryOrderWarning`) to ``len(points) - 1`` when there are too
    few lines. Raises :class:`BoundaryError` for unknown variables, ``x == y``, a negative order or no
    points.
    """
    _check_variable(x)
    _check_variable(y)
    if x == y:
        raise BoundaryError(f"x and y are both '{x}': a boundary line needs two different variables")
    order = int(order)
    if order < 0:
        raise BoundaryError(f"polynomial order {order} is negative")
    xs = np.asarray(points.get(x), float)
    ys = np.asarray(points.get(y), float)
    n = xs.shape[0]
    if n == 0:
        raise BoundaryError("no points to fit a boundary line through")
    n_distinct = np.unique(xs).shape[0]
    fitted = min(order, n_distinct - 1)
    if fitted < order:
        warnings.warn(
            f"{kind} line: order {order} needs at least {order + 1} speed lines with distinct {x}, "
            f"the map has {n_distinct}: fitted order {fitted} instead",
            BoundaryOrderWarning, stacklevel=2)
    lo, hi = float(np.min(xs)), float(np.max(xs))
    center = 0.5 * (lo + hi)
    scale = 0.5 * (hi - lo) if hi > lo else max(abs(center), 1.0)
    xi = (xs - center) / scale
    vander = np.vander(xi, fitted + 1, increasing=True)
    coef, *_ = np.linalg.lstsq(vander, ys, rcond=None)
    return BoundaryLine(coef, center, scale, x, y, fitted, order, (lo, hi), kind)


def fit_surge_line(m: CompressorMap, order: int = SURGE_ORDER, *, rule: str = "min_flow",
                   x: str = "mass_flow", y: str = "pressure_ratio") -> BoundaryLine:
    """Surge line (default 2nd order, thesis §2.4.1) through the surge points of ``m``."""
    kind = "surge" if rule == "min_flow" else "zero_slope"
    return fit_boundary(surge_points(m, rule), order, x, y, kind=kind)


def fit_zero_slope_line(m: CompressorMap, order: int = SURGE_ORDER, *, x: str = "mass_flow",
                        y: str = "pressure_ratio", refine: bool = True) -> BoundaryLine:
    """Zero-slope line (default 2nd order) through the tops of the speed lines of ``m``."""
    return fit_boundary(zero_slope_points(m, refine), order, x, y, kind="zero_slope")


def fit_choke_line(m: CompressorMap, order: int = CHOKE_ORDER, *, x: str = "mass_flow",
                   y: str = "pressure_ratio") -> BoundaryLine:
    """Choke line (default 4th order, thesis §2.4.1) through the highest-flow points of ``m``."""
    return fit_boundary(choke_points(m), order, x, y, kind="choke")


def evaluate_polynomial(coef, x_center, x_scale, x):
    """``sum_i coef[i] * ((x - x_center) / x_scale)**i`` (pure jax.numpy, Horner's scheme)."""
    coef = jnp.asarray(coef)
    xi = (jnp.asarray(x) - x_center) / x_scale
    out = jnp.zeros_like(xi) + coef[-1]
    for i in range(coef.shape[0] - 2, -1, -1):
        out = out * xi + coef[i]
    return out


def evaluate_line(line: BoundaryLine, x):
    """Value of the boundary polynomial at ``x`` (the line's ``x`` variable, map units)."""
    return evaluate_polynomial(line.coef, line.x_center, line.x_scale, x)


def line_curve(line: BoundaryLine, n: int = 50, x_range: tuple[float, float] | None = None):
    """``(x, y)`` numpy arrays of the line over its fitted x range (or ``x_range``), for plots."""
    lo, hi = line.x_range if x_range is None else x_range
    xs = np.linspace(lo, hi, int(n))
    return xs, np.asarray(evaluate_line(line, xs))
