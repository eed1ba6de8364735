"""A compressor map's surge line, kept as the metadata note ``surge_line``.

SAE text maps may end with a surge-line block (rows of flow and pressure ratio, see :mod:`jturbo.io.sae`).
jturbo keeps it in ``MapMeta.notes`` under the key ``surge_line`` so that it travels with the map
through both formats: the value is ``"q1 pr1; q2 pr2; ..."`` (flow in the map's flow column unit,
pressure ratio [-]), numbers written with ``repr`` so they read back exactly. The note is always the
last one (readers move it there; :func:`with_surge_line` puts it there).
"""

from __future__ import annotations

import numpy as np

from jturbo.errors import MapValidationError
from jturbo.io._parse import fmt, parse_number

SURGE_KEY = "surge_line"


def check_surge_points(points: np.ndarray, *, path=None, lines=None, line=None, flow_column="flow"):
    """Raise unless ``points`` (n, 2) holds >= 2 finite (flow >= 0, ratio > 0) points.

    ``lines`` (per point) or ``line`` (for all) are file lines named in the error.
    """

    def where(i):
        return dict(path=path, line=line if lines is None else int(lines[i]))

    if points.shape[0] < 2:
        raise MapValidationError(f"surge line has {points.shape[0]} point(s)", path=path, line=line,
                                 expected="at least 2 points (flow, pressure ratio)")
    for j, (col, test, expected) in enumerate([
        (flow_column, lambda a: a < 0, "a flow >= 0"),
        ("pressure_ratio", lambda a: a <= 0, "a pressure ratio > 0"),
    ]):
        bad = np.flatnonzero(test(points[:, j]))
        if bad.size:
            i = int(bad[0])
            raise MapValidationError(f"surge-line point {i + 1}: value {points[i, j]:.10g} is out of range",
                                     column=col, expected=expected, **where(i))


def parse_surge_value(value: str, *, path=None, line=None, flow_column="flow") -> np.ndarray:
    """Parse the ``surge_line`` note ``"q1 pr1; q2 pr2; ..."`` into an (n, 2) array (validated)."""
    pairs = [p.strip() for p in value.split(";")]
    pts = []
    for i, p in enumerate(pairs, start=1):
        fields = p.split()
        if len(fields) != 2:
            raise MapValidationError(f"surge_line point {i} '{p}' has {len(fields)} value(s)", path=path,
                                     line=line, expected="'flow pressure_ratio' pairs separated by ';'")
        pts.append([parse_number(f, path=path, line=line, column=f"surge_line point {i}") for f in fields])
    arr = np.array(pts, dtype=np.float64).reshape(-1, 2)
    check_surge_points(arr, path=path, line=line, flow_column=flow_column)
    return arr


def format_surge_value(points) -> str:
    return "; ".join(f"{fmt(q)} {fmt(pr)}" for q, pr in np.asarray(points, dtype=np.float64))


def surge_line(m) -> np.ndarray | None:
    """The map's surge line as an (n, 2) array of (flow, pressure ratio), or ``None``."""
    if m.kind != "compressor":
        return None
    value = m.meta.note(SURGE_KEY)
    return None if value is None else parse_surge_value(value, flow_column=m.meta.flow_column)


def with_surge_line(m, flow, ratio):
    """A copy of compressor map ``m`` whose surge line is the points (flow[i], ratio[i])."""
    if m.kind != "compressor":
        raise MapValidationError("only compressor maps have a surge line", expected="a CompressorMap")
    pts = np.column_stack([np.asarray(flow, dtype=np.float64).ravel(),
                           np.asarray(ratio, dtype=np.float64).ravel()])
    if not np.all(np.isfinite(pts)):
        raise MapValidationError("surge line has a non-finite value", expected="finite numbers")
    check_surge_points(pts, flow_column=m.meta.flow_column)
    notes = tuple(kv for kv in m.meta.notes if kv[0] != SURGE_KEY) + ((SURGE_KEY, format_surge_value(pts)),)
    return m.replace(notes=notes)
