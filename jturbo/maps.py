"""Typed map data: :class:`CompressorMap` and :class:`TurbineMap`.

A map is a set of measured points grouped in speed lines (spec 01 §1.1). Both classes are immutable
JAX pytrees: the per-point arrays are leaves (so a map can be passed through ``jax.jit``/``vmap``), the
metadata (:class:`MapMeta`) is static auxiliary data. Ragged speed lines are normal: points are stored
flat, in file order, with an integer ``line`` index per point (0 = lowest speed).

Speed-line grouping. Points of one speed line share a speed value, but measured maps (e.g. NASA HECC)
record the speed actually run, which wanders by ~0.1 % within a line. Points are therefore grouped by
clustering the sorted speeds: a new line starts where the gap to the previous distinct speed exceeds
``speed_rel_tol`` (default 1 %) of the speed. Turbine maps group per vane position first.

This module does not touch files (see :mod:`jturbo.io`).
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterator

import jax
import numpy as np

from jturbo.errors import MapValidationError

if TYPE_CHECKING:  # pandas is imported where a DataFrame is made (``import jturbo`` does not load it)
    import pandas as pd

KINDS = ("compressor", "turbine")

#: speed columns and the unit each implies
SPEED_COLUMNS = {
    "speed_corr_rpm": "rpm",
    "speed_rpm": "rpm",
    "speed_corr_rel": "rel",
    "speed_corr_pct": "pct",
    "speed_param_as_given": "as_given",
}
COMPRESSOR_SPEED_COLUMNS = ("speed_corr_rpm", "speed_corr_rel")
TURBINE_SPEED_COLUMNS = ("speed_corr_rpm", "speed_rpm", "speed_corr_pct", "speed_param_as_given")
COMPRESSOR_FLOW_COLUMNS = ("mass_flow_corr_kg_s",)
TURBINE_FLOW_COLUMNS = ("mass_flow_corr_kg_s", "mass_flow_as_given", "flow_parameter_as_given")

DEFAULT_SPEED_REL_TOL = 0.01
HIGH_EFFICIENCY_WARNING = 0.95

# ---- plausibility bounds of map values (validate_map; docs/formats.md "Validation") --------------------
#: smallest top speed of a map in an rpm column [rpm]. Turbomachinery maps run at thousands to
#: hundreds of thousands of rpm (the slowest: large industrial/marine machines, ~3000 rpm); a top
#: speed below 500 "rpm" is a speed in krpm (or a relative speed) in an rpm column.
MIN_TOP_SPEED_RPM = 500.0
#: largest top speed in an rpm column [rpm]: the fastest micro gas turbines run near 1e6 rpm.
MAX_TOP_SPEED_RPM = 5.0e6
#: largest top speed in a relative-speed column (1.0 = design; maps reach ~1.25): above, it is rpm or %.
MAX_TOP_SPEED_REL = 3.0
#: top speed range in a percent column: below 3 % it is a fraction (relative speed), above 300 % rpm.
TOP_SPEED_PCT_RANGE = (3.0, 300.0)
#: a speed (flow) below this fraction of the map's top speed (largest flow) is not a measured point of
#: the map: a speed line spans surge to choke, and whole maps span ~1:20 in flow and from ~5 % speed up
#: (windmilling); 1e-3 leaves a wide margin and rejects 0-like values (e.g. 1e-301) before any fit.
MIN_FRACTION_OF_MAP = 1.0e-3
#: smallest corrected mass flow [kg/s]: micro turbomachines pass ~1e-4 kg/s; 1e-6 kg/s = 1 mg/s.
MIN_MASS_FLOW_KG_S = 1.0e-6
#: smallest flow in an "as given" flow column (unit unknown; e.g. an SI flow parameter of a small
#: turbine is ~1e-6): guards the fits against underflow, where products of flows vanish.
MIN_FLOW_AS_GIVEN = 1.0e-12


@dataclass(frozen=True)
class MapMeta:
    """Static description of a map (hashable: it is the pytree's auxiliary data).

    Attributes:
        kind: ``"compressor"`` or ``"turbine"``.
        name, source: free text (``None`` when not stated).
        T_ref_K, p_ref_Pa: reference state of the correction, ``None`` when the source does not state it.
        diameter_m: impeller tip diameter (compressor) or rotor inlet diameter (turbine), if known.
        speed_column, flow_column: canonical column names; they carry the units (see
            ``data/maps/canonical/README.md`` in the repository).
        notes: every other ``# key: value`` metadata item, in file order.
        speed_rel_tol: relative tolerance used to group points into speed lines.
    """

    kind: str
    name: str | None = None
    source: str | None = None
    T_ref_K: float | None = None
    p_ref_Pa: float | None = None
    diameter_m: float | None = None
    speed_column: str = "speed_corr_rpm"
    flow_column: str = "mass_flow_corr_kg_s"
    notes: tuple[tuple[str, str], ...] = ()
    speed_rel_tol: float = DEFAULT_SPEED_REL_TOL

    @property
    def speed_unit(self) -> str:
        """``"rpm"``, ``"rel"`` (1.0 = design), ``"pct"`` or ``"as_given"``."""
        return SPEED_COLUMNS[self.speed_column]

    @property
    def has_reference(self) -> bool:
        return self.T_ref_K is not None and self.p_ref_Pa is not None

    @property
    def diameter_key(self) -> str:
        return "impeller_tip_diameter_m" if self.kind == "compressor" else "rotor_inlet_diameter_m"

    def note(self, key: str, default: str | None = None) -> str | None:
        for k, v in self.notes:
            if k == key:
                return v
        return default


def group_speed_lines(
    speed: np.ndarray, vane: np.ndarray | None = None, rel_tol: float = DEFAULT_SPEED_REL_TOL
) -> np.ndarray:
    """Speed-line index per point: 0 for the lowest (vane, speed) group, ascending.

    Distinct speeds are sorted; a new line starts where the relative gap to the previous distinct
    speed exceeds ``rel_tol``. With ``vane`` given, lines never span two vane positions.
    """
    speed = np.asarray(speed, dtype=float)
    n = speed.shape[0]
    line = np.zeros(n, dtype=np.int64)
    if n == 0:
        return line
    vanes = np.zeros(n) if vane is None else np.asarray(vane, dtype=float)
    next_id = 0
    for v in np.unique(vanes):
        sel = np.flatnonzero(vanes == v)
        s = speed[sel]
        distinct = np.unique(s)
        ids = np.zeros(distinct.shape[0], dtype=np.int64)
        gap = np.diff(distinct) > rel_tol * np.maximum(np.abs(distinct[1:]), 1e-300)
        ids[1:] = np.cumsum(gap)
        line[sel] = next_id + ids[np.searchsorted(distinct, s)]
        next_id += int(ids[-1]) + 1
    return line


def _as_float(a) -> np.ndarray | None:
    if a is None:
        return None
    return np.asarray(a, dtype=np.float64)


class AbstractMap(abc.ABC):
    """Common behaviour of compressor and turbine maps.

    Subclasses define the per-point fields; ``flow`` and ``ratio`` give kind-agnostic access to the
    flow and the pressure/expansion ratio so that protocols and plots serve both kinds.
    """

    kind: str
    _array_fields: tuple[str, ...]
    _optional_fields: tuple[str, ...]
    speed: np.ndarray
    mass_flow: np.ndarray
    efficiency: np.ndarray | None
    line: np.ndarray
    meta: MapMeta

    # ---- pytree protocol -------------------------------------------------------------------------
    def tree_flatten(self):
        children = tuple(getattr(self, f) for f in self._array_fields) + (self.line,)
        return children, self.meta

    @classmethod
    def tree_unflatten(cls, meta, children):
        obj = object.__new__(cls)
        for f, c in zip(cls._array_fields + ("line",), children):
            object.__setattr__(obj, f, c)
        object.__setattr__(obj, "meta", meta)
        return obj

    # ---- generic views ---------------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def ratio(self) -> np.ndarray:
        """Pressure ratio (compressor) or expansion ratio p_in/p_out (turbine)."""

    @property
    def flow(self) -> np.ndarray:
        return self.mass_flow

    @property
    def n_points(self) -> int:
        return int(np.shape(self.speed)[0])

    @property
    def n_lines(self) -> int:
        return int(np.max(self.line)) + 1 if self.n_points else 0

    @property
    def has_efficiency(self) -> bool:
        return self.efficiency is not None

    def line_points(self, i: int) -> np.ndarray:
        """Indices of the points of speed line ``i``, sorted by flow."""
        idx = np.flatnonzero(np.asarray(self.line) == i)
        return idx[np.argsort(np.asarray(self.flow)[idx], kind="stable")]

    def lines(self) -> Iterator[np.ndarray]:
        for i in range(self.n_lines):
            yield self.line_points(i)

    @property
    def line_speeds(self) -> np.ndarray:
        """Mean speed of each line (in the map's speed unit), ascending for one vane position."""
        speed, line = np.asarray(self.speed), np.asarray(self.line)
        return np.array([speed[line == i].mean() for i in range(self.n_lines)])

    @property
    def line_sizes(self) -> np.ndarray:
        return np.bincount(np.asarray(self.line), minlength=self.n_lines)

    # ---- subsets ---------------------------------------------------------------------------------
    def select(self, mask_or_index) -> "AbstractMap":
        """A new map with the chosen points (boolean mask or index array); lines are renumbered."""
        idx = np.arange(self.n_points)[np.asarray(mask_or_index)]
        kwargs = {}
        for f in self._array_fields:
            a = getattr(self, f)
            kwargs[f] = None if a is None else np.asarray(a)[idx]
        return type(self)(**kwargs, meta=self.meta)

    def drop_lines(self, lines) -> "AbstractMap":
        keep = ~np.isin(np.asarray(self.line), np.asarray(lines))
        return self.select(keep)

    def keep_lines(self, lines) -> "AbstractMap":
        return self.select(np.isin(np.asarray(self.line), np.asarray(lines)))

    def replace(self, **changes) -> "AbstractMap":
        """A copy with fields (or ``MapMeta`` fields, e.g. ``T_ref_K=...``) replaced."""
        meta_fields = {f.name for f in dataclasses.fields(MapMeta)}
        meta_changes = {k: changes.pop(k) for k in list(changes) if k in meta_fields}
        kwargs = {f: getattr(self, f) for f in self._array_fields}
        kwargs.update(changes)
        return type(self)(**kwargs, meta=dataclasses.replace(self.meta, **meta_changes))

    # ---- pandas ----------------------------------------------------------------------------------
    @classmethod
    @abc.abstractmethod
    def columns_for(cls, meta: MapMeta) -> dict[str, str]:
        """Field name -> canonical column name of every field (present or not) under ``meta``."""

    def column_names(self) -> dict[str, str]:
        """Field name -> canonical column name for the fields this map holds."""
        return {f: c for f, c in self.columns_for(self.meta).items() if getattr(self, f) is not None}

    def to_dataframe(self) -> pd.DataFrame:
        """Canonical columns plus ``line``; the metadata in ``df.attrs['meta']``."""
        import pandas as pd

        cols = {}
        for f, c in self.column_names().items():
            a = getattr(self, f)
            if a is not None:
                cols[c] = np.asarray(a)
        df = pd.DataFrame(cols)
        df["line"] = np.asarray(self.line)
        df.attrs["meta"] = self.meta
        return df

    @classmethod
    def from_dataframe(cls, df: pd.DataFrame, meta: MapMeta | None = None, **meta_fields) -> "AbstractMap":
        """Build a map from canonical columns (see the canonical README); ``line`` is recomputed."""
        meta = meta or df.attrs.get("meta") or MapMeta(kind=cls.kind)
        speed_col = next((c for c in SPEED_COLUMNS if c in df.columns), None)
        if speed_col is None:
            raise MapValidationError(
                "no speed column", expected="one of " + ", ".join(SPEED_COLUMNS)
            )
        flow_choices = COMPRESSOR_FLOW_COLUMNS if cls.kind == "compressor" else TURBINE_FLOW_COLUMNS
        flow_col = next((c for c in flow_choices if c in df.columns), None)
        if flow_col is None:
            raise MapValidationError("no flow column", expected="one of " + ", ".join(flow_choices))
        meta = dataclasses.replace(meta, speed_column=speed_col, flow_column=flow_col, **meta_fields)
        kwargs = {}
        for f, c in cls.columns_for(meta).items():
            if c in df.columns:
                kwargs[f] = df[c].to_numpy(dtype=float)
            elif f in cls._optional_fields:
                kwargs[f] = None
            else:
                raise MapValidationError(f"missing column '{c}'", column=c)
        return cls(**kwargs, meta=meta)

    # ---- checks ----------------------------------------------------------------------------------
    @property
    def warnings(self) -> list[str]:
        """Things worth telling a user that do not make the map unusable (see :func:`validate_map`)."""
        return validate_map(self)

    def summary(self) -> dict:
        """Plain-data summary (kind, sizes, ranges, reference, warnings) for reports and the CLI."""

        def rng(a):
            return None if a is None else [float(np.min(a)), float(np.max(a))]

        return {
            "kind": self.kind,
            "name": self.meta.name,
            "source": self.meta.source,
            "n_speed_lines": self.n_lines,
            "n_points": self.n_points,
            "points_per_line": [int(n) for n in self.line_sizes],
            "speed_column": self.meta.speed_column,
            "speed_range": rng(self.speed),
            "flow_column": self.meta.flow_column,
            "flow_range": rng(self.flow),
            "ratio_name": "pressure_ratio" if self.kind == "compressor" else "expansion_ratio",
            "ratio_range": rng(self.ratio),
            "efficiency_range": rng(self.efficiency),
            "T_ref_K": self.meta.T_ref_K,
            "p_ref_Pa": self.meta.p_ref_Pa,
            "diameter_m": self.meta.diameter_m,
            "warnings": self.warnings,
        }

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(name={self.meta.name!r}, {self.n_lines} speed lines, "
            f"{self.n_points} points)"
        )

    def __eq__(self, other) -> bool:
        if type(other) is not type(self) or other.meta != self.meta:
            return False
        for f in self._array_fields:
            a, b = getattr(self, f), getattr(other, f)
            if (a is None) != (b is None):
                return False
            if a is not None and not np.array_equal(np.asarray(a), np.asarray(b)):
                return False
        return True

    __hash__ = None  # mutable-looking arrays inside: not hashable


def _init_common(obj, meta: MapMeta, vane=None):
    if meta.kind != obj.kind:
        raise MapValidationError(f"MapMeta.kind is '{meta.kind}' for a {type(obj).__name__}",
                                 expected=f"kind '{obj.kind}'")
    n = obj.speed.shape[0]
    for f in obj._array_fields:
        a = getattr(obj, f)
        if a is not None and (a.ndim != 1 or a.shape[0] != n):
            raise MapValidationError(
                f"field '{f}' has shape {a.shape}", expected=f"a 1-D array of {n} values, one per point"
            )
    object.__setattr__(obj, "line", group_speed_lines(obj.speed, vane, meta.speed_rel_tol))


@jax.tree_util.register_pytree_node_class
@dataclass(frozen=True, eq=False, repr=False)
class CompressorMap(AbstractMap):
    """A compressor map (spec 01 §1.1–1.2).

    Attributes (one value per point):
        speed: corrected speed in ``meta.speed_unit`` (rpm, or relative to design).
        mass_flow: corrected mass flow [kg/s] (map units as given for gas-turbine maps).
        pressure_ratio: total-to-total pressure ratio p02/p01 [-].
        efficiency: isentropic efficiency [-] or ``None``.
        beta: beta/R-line value of gas-turbine maps, or ``None``.
        line: speed-line index (derived).
    """

    speed: np.ndarray
    mass_flow: np.ndarray
    pressure_ratio: np.ndarray
    efficiency: np.ndarray | None = None
    beta: np.ndarray | None = None
    meta: MapMeta = field(default_factory=lambda: MapMeta(kind="compressor"))
    line: np.ndarray = field(init=False)

    kind = "compressor"
    _array_fields = ("speed", "mass_flow", "pressure_ratio", "efficiency", "beta")
    _optional_fields = ("efficiency", "beta")

    def __post_init__(self):
        for f in self._array_fields:
            object.__setattr__(self, f, _as_float(getattr(self, f)))
        _init_common(self, self.meta)

    @property
    def ratio(self) -> np.ndarray:
        return self.pressure_ratio

    @classmethod
    def columns_for(cls, meta: MapMeta) -> dict[str, str]:
        return {
            "speed": meta.speed_column,
            "mass_flow": meta.flow_column,
            "pressure_ratio": "pressure_ratio",
            "efficiency": "efficiency",
            "beta": "beta",
        }


@jax.tree_util.register_pytree_node_class
@dataclass(frozen=True, eq=False, repr=False)
class TurbineMap(AbstractMap):
    """A turbine map (spec 01 §1.1, §1.3), possibly with several vane positions (VGT).

    Attributes (one value per point):
        speed: speed in ``meta.speed_unit`` (corrected rpm, rpm, percent or a speed parameter as given).
        mass_flow: flow in the unit of ``meta.flow_column`` (corrected kg/s, or a flow parameter as given).
        expansion_ratio: p_in/p_out [-] (total-to-static or total-to-total as the source states).
        efficiency: isentropic or thermo-mechanical efficiency [-] or ``None``.
        vane_position: VGT vane/rack position in [0, 1] or ``None`` (fixed geometry).
        line: speed-line index (derived; lines never span two vane positions).
    """

    speed: np.ndarray
    mass_flow: np.ndarray
    expansion_ratio: np.ndarray
    efficiency: np.ndarray | None = None
    vane_position: np.ndarray | None = None
    meta: MapMeta = field(default_factory=lambda: MapMeta(kind="turbine"))
    line: np.ndarray = field(init=False)

    kind = "turbine"
    _array_fields = ("speed", "mass_flow", "expansion_ratio", "efficiency", "vane_position")
    _optional_fields = ("efficiency", "vane_position")

    def __post_init__(self):
        for f in self._array_fields:
            object.__setattr__(self, f, _as_float(getattr(self, f)))
        _init_common(self, self.meta, self.vane_position)

    @property
    def ratio(self) -> np.ndarray:
        return self.expansion_ratio

    @property
    def vane_positions(self) -> np.ndarray:
        """Distinct vane positions (``[0.0]``-like single entry for fixed geometry)."""
        if self.vane_position is None:
            return np.zeros(1)
        return np.unique(self.vane_position)

    @property
    def line_vanes(self) -> np.ndarray:
        """Vane position of each speed line (zeros for fixed geometry)."""
        if self.vane_position is None:
            return np.zeros(self.n_lines)
        v, line = np.asarray(self.vane_position), np.asarray(self.line)
        return np.array([v[line == i][0] for i in range(self.n_lines)])

    @classmethod
    def columns_for(cls, meta: MapMeta) -> dict[str, str]:
        return {
            "speed": meta.speed_column,
            "expansion_ratio": "expansion_ratio",
            "mass_flow": meta.flow_column,
            "efficiency": "efficiency",
            "vane_position": "vane_position",
        }


def _check_scales(m: AbstractMap, cols: dict, where) -> None:
    """Unit and scale plausibility of a map with positive speeds and flows (see the bounds above)."""
    speed, flow = np.asarray(m.speed), np.asarray(m.flow)
    unit, scol, fcol = m.meta.speed_unit, cols["speed"], cols["mass_flow"]
    top = int(np.argmax(speed))
    s_max = float(speed[top])
    if unit == "rpm" and s_max < MIN_TOP_SPEED_RPM:
        likely = "a relative speed (use the column 'speed_corr_rel')" if s_max <= MAX_TOP_SPEED_REL else "krpm"
        raise MapValidationError(
            f"the top speed is {s_max!r} rpm, which looks like {likely}: turbomachinery maps run at "
            f"thousands of rpm", column=scol, **where(top),
            expected=f"speeds in rpm (top speed >= {MIN_TOP_SPEED_RPM:g} rpm; multiply krpm by 1000)")
    if unit == "rpm" and s_max > MAX_TOP_SPEED_RPM:
        raise MapValidationError(f"the top speed is {s_max!r} rpm, beyond any turbomachine", column=scol,
                                 expected=f"speeds in rpm up to {MAX_TOP_SPEED_RPM:g}", **where(top))
    if unit == "rel" and s_max > MAX_TOP_SPEED_REL:
        likely = "percent" if s_max <= TOP_SPEED_PCT_RANGE[1] else "rpm"
        raise MapValidationError(
            f"the top relative speed is {s_max!r}, which looks like {likely}", column=scol, **where(top),
            expected=f"relative speeds (1.0 = design, at most {MAX_TOP_SPEED_REL:g}); rpm go in "
                     "'speed_corr_rpm'")
    lo_pct, hi_pct = TOP_SPEED_PCT_RANGE
    if unit == "pct" and not lo_pct <= s_max <= hi_pct:
        likely = "a fraction (relative speed): multiply by 100" if s_max < lo_pct else "rpm"
        raise MapValidationError(f"the top speed is {s_max!r} %, which looks like {likely}", column=scol,
                                 expected=f"percent of design speed (top speed {lo_pct:g}...{hi_pct:g} %)",
                                 **where(top))
    low = np.flatnonzero(speed < MIN_FRACTION_OF_MAP * s_max)
    if low.size:
        i = int(low[0])
        raise MapValidationError(
            f"speed {float(speed[i])!r} is below {MIN_FRACTION_OF_MAP:g} x the top speed {s_max!r}: not a "
            "measured speed line", column=scol, **where(i),
            expected="speed lines within the map's range (check for a 0-like value or a unit mix-up)")
    q_max = float(np.max(flow))
    floor = MIN_MASS_FLOW_KG_S if fcol == "mass_flow_corr_kg_s" else MIN_FLOW_AS_GIVEN
    tiny = np.flatnonzero((flow < MIN_FRACTION_OF_MAP * q_max) | (flow < floor))
    if tiny.size:
        i = int(tiny[0])
        unit_text = " kg/s" if fcol == "mass_flow_corr_kg_s" else ""
        raise MapValidationError(
            f"flow {float(flow[i])!r} is implausibly small (largest flow of the map {q_max!r})", column=fcol,
            expected=f"a flow of at least {MIN_FRACTION_OF_MAP:g} x the largest flow and at least "
                     f"{floor:g}{unit_text}", **where(i))


def validate_map(m: AbstractMap, *, path: str | None = None, file_lines=None) -> list[str]:
    """Check a map's values; raise :class:`MapValidationError` on errors, return warnings.

    ``file_lines[i]`` (optional) is the file line number of point ``i``, so that errors from a reader
    name the line. Errors: NaN/inf; speed or flow <= 0; a compressor pressure ratio <= 0, or no
    compressor point above 1 (not a compressor map), or a turbine expansion ratio <= 1; efficiency outside (0, 1]
    (0 only at ratio 1); vane position outside [0, 1]; implausible scales (:func:`_check_scales`:
    speed units, speeds or flows below :data:`MIN_FRACTION_OF_MAP` of the map's largest, flows below
    :data:`MIN_MASS_FLOW_KG_S` / :data:`MIN_FLOW_AS_GIVEN`); a speed line with fewer than 2 points;
    duplicated points.
    Warnings: reference conditions absent, efficiency >= 0.95, compressor points with pressure ratio
    < 1 (physical in the windmilling region of gas-turbine maps, rare elsewhere), a compressor speed line whose pressure
    ratio rises with flow somewhere (a positive-slope segment, usually the surge side).
    """

    def where(i):
        return dict(path=path, row=int(i) + 1, line=None if file_lines is None else int(file_lines[i]))

    cols = m.column_names()
    for f, c in cols.items():
        a = np.asarray(getattr(m, f))
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise MapValidationError(f"value {a[bad[0]]} is not finite", column=c,
                                     expected="a finite number", **where(bad[0]))
    ratio_field = "pressure_ratio" if m.kind == "compressor" else "expansion_ratio"
    if m.kind == "compressor":
        # below 1 is physical at the high-flow end of low-speed lines of gas-turbine maps (the stage
        # throttles: windmilling), so it is a warning there; a map with no point above 1 is an error below
        ratio_check = (lambda a: a <= 0.0, "a pressure ratio p_out/p_in > 0")
    else:
        ratio_check = (lambda a: a <= 1.0, "an expansion ratio p_in/p_out > 1 (a turbine expands the gas)")
    checks = [
        ("speed", lambda a: a <= 0,
         "a speed > 0 (a speed line needs a turning rotor; a 0 or negative speed line is not a map line)"),
        ("mass_flow", lambda a: a <= 0, "a flow > 0 (every map point has through-flow)"),
        (ratio_field, *ratio_check),
        # efficiency 0 is the gas-turbine-map convention for no-work padding points at ratio 1
        # (NPSS fan/LPC maps): accepted there, with a warning; anywhere else it is an error.
        ("efficiency", lambda a: ((a <= 0) & ~((a == 0) & (np.asarray(m.ratio) <= 1.0))) | (a > 1),
         "an efficiency in (0, 1] (0 only at ratio 1)"),
        ("vane_position", lambda a: (a < 0) | (a > 1), "a vane position in [0, 1]"),
    ]
    for f, test, expected in checks:
        a = getattr(m, f, None)
        if a is None:
            continue
        bad = np.flatnonzero(test(np.asarray(a)))
        if bad.size:
            raise MapValidationError(f"value {float(np.asarray(a)[bad[0]])!r} is out of range",
                                     column=cols[f], expected=expected, **where(bad[0]))
    if m.n_points and m.kind == "compressor" and not np.any(np.asarray(m.ratio) > 1.0):
        raise MapValidationError(
            "no point has a pressure ratio above 1: this is not a compressor map (a turbine map? an "
            "expansion ratio, or a pressure difference, in the pressure-ratio column?)",
            column=cols[ratio_field], expected="compressor pressure ratios p_out/p_in > 1", **where(0))
    if m.n_points:
        _check_scales(m, cols, where)
    if m.n_points == 0:
        raise MapValidationError("the map has no data rows", path=path, expected="at least 2 points")
    for i, n in enumerate(m.line_sizes):
        if n < 2:
            j = int(np.flatnonzero(np.asarray(m.line) == i)[0])
            raise MapValidationError(
                f"speed line at {cols['speed']} = {float(np.asarray(m.speed)[j])!r} has only {n} point",
                column=cols["speed"], expected="at least 2 points per speed line", **where(j))
    table = np.column_stack([np.asarray(getattr(m, f)) for f in cols])
    _, first, counts = np.unique(table, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup_rows = [i for i in range(m.n_points) if not np.isin(i, first)]
        i = dup_rows[0]
        j = int(np.flatnonzero((table == table[i]).all(axis=1))[0])
        first_at = "" if file_lines is None else f" (line {int(file_lines[j])})"
        raise MapValidationError(f"point duplicates data row {j + 1}{first_at}",
                                 expected="distinct points", **where(i))

    warns = []
    if not m.meta.has_reference:
        warns.append("reference conditions (T_ref_K, p_ref_Pa) not stated: corrections to other inlet "
                     "states are unavailable")
    if m.efficiency is not None:
        hi = np.flatnonzero(np.asarray(m.efficiency) >= HIGH_EFFICIENCY_WARNING)
        if hi.size:
            warns.append(f"{hi.size} point(s) with efficiency >= {HIGH_EFFICIENCY_WARNING} "
                         f"(first at data row {hi[0] + 1}); check the efficiency definition")
        zero = np.flatnonzero(np.asarray(m.efficiency) == 0)
        if zero.size:
            warns.append(f"{zero.size} padding point(s) with efficiency 0 at ratio <= 1 (first at data "
                         f"row {zero[0] + 1}); efficiency fits ignore them")
    if m.kind == "compressor":
        below = np.flatnonzero(np.asarray(m.ratio) < 1.0)
        if below.size:
            warns.append(f"{below.size} point(s) with pressure ratio < 1 (first at data row {below[0] + 1}): "
                         "the stage throttles the flow there (the windmilling region of gas-turbine maps)")
        rising = []
        for i in range(m.n_lines):
            idx = m.line_points(i)
            q, pr = np.asarray(m.flow)[idx], np.asarray(m.ratio)[idx]
            dq = np.diff(q)
            if np.any((np.diff(pr) > 0) & (dq > 0)):
                rising.append(f"{m.line_speeds[i]:.6g}")
        if rising:
            warns.append("speed line(s) at speed " + ", ".join(rising) +
                         " have a positive-slope segment (pressure ratio rising with flow)")
    return warns
