"""Typed cylinder-pressure data: :class:`PressureTrace`, :class:`EngineGeometry`, :class:`OperatingPoint`.

A trace is a sampled in-cylinder pressure ``p(theta)`` (spec 04 §4.2): crank angle [deg] with 0 = firing
TDC, pressure [Pa, absolute if pegged], an optional cycle index for multi-cycle records, the engine
geometry and the operating point. :class:`PressureTrace` and :class:`EngineGeometry` are immutable JAX
pytrees (arrays and geometry numbers are leaves, so traces and geometries can be stacked and vmapped);
the operating point, name and source are static metadata.

This module does not touch files (readers: :mod:`jturbo.io.traces`). Arrays are validated by
:func:`validate_trace_arrays` (called by :meth:`PressureTrace.from_arrays`), which raises
:class:`~jturbo.errors.TraceValidationError` naming the data row and column.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import jax
import numpy as np

from jturbo.errors import TraceValidationError

#: a sample spacing larger than this multiple of the median spacing is a gap
GAP_FACTOR = 1.5
#: relative spread of the spacing tolerated on a "uniform" grid
UNIFORM_TOL = 0.02
#: plausible range of the peak of an absolute cylinder pressure [Pa] (0.1 bar ... 600 bar)
PEAK_PRESSURE_RANGE_PA = (1.0e4, 6.0e7)


@dataclass(frozen=True)
class EngineGeometry:
    """Slider-crank geometry of one cylinder (spec 04 §4.2).

    Attributes (SI): ``bore_m`` B, ``stroke_m`` S (crank radius a_c = S/2), ``conrod_m`` l,
    ``compression_ratio`` CR = (V_d + V_c)/V_c. Leaves may be floats or JAX arrays (batched geometries).
    """

    bore_m: float
    stroke_m: float
    conrod_m: float
    compression_ratio: float

    @property
    def crank_radius_m(self):
        return self.stroke_m / 2.0

    @property
    def piston_area_m2(self):
        return np.pi * self.bore_m**2 / 4.0

    @property
    def displacement_m3(self):
        """V_d = pi B^2 S / 4 [m^3]."""
        return self.piston_area_m2 * self.stroke_m

    @property
    def clearance_volume_m3(self):
        """V_c = V_d / (CR - 1) [m^3]."""
        return self.displacement_m3 / (self.compression_ratio - 1.0)

    @property
    def rod_ratio(self):
        """lambda = a_c / l (the thesis' crank-radius to rod-length ratio)."""
        return self.crank_radius_m / self.conrod_m

    def replace(self, **changes) -> EngineGeometry:
        return dataclasses.replace(self, **changes)


jax.tree_util.register_dataclass(
    EngineGeometry, data_fields=["bore_m", "stroke_m", "conrod_m", "compression_ratio"], meta_fields=[]
)


#: plausible ranges (SI) of engine quantities, checked at the boundary (engine files, geometries):
#: reciprocating engines from model engines (~10 mm bore, ~30000 rpm) to the largest marine
#: two-strokes (0.98 m bore, 3.5 m stroke, ~60 rpm); fuels from ammonia/methanol (~19 MJ/kg) to
#: hydrogen (120 MJ/kg). A value outside is a unit mix-up (bore 86 "m"), not an engine.
ENGINE_RANGES = {
    "bore": (0.01, 1.0, "m"),
    "stroke": (0.01, 3.5, "m"),
    "conrod_length": (0.02, 10.0, "m"),
    "compression_ratio": (3.0, 40.0, "-"),
    "engine_speed": (20.0, 40000.0, "rpm"),
    "intake_pressure": (1.0e4, 1.0e7, "Pa"),
    "intake_temperature": (150.0, 1000.0, "K"),
    "wall_temperature": (200.0, 1500.0, "K"),
    "initial_gas_temperature": (150.0, 2000.0, "K"),
    "fuel_lhv": (1.0e7, 1.5e8, "J/kg"),
    "fuel_mass_per_cycle_per_cylinder": (1.0e-8, 0.5, "kg"),
}
#: longest connecting rod, in crank radii (real engines: l / a_c = 3...5)
MAX_ROD_TO_CRANK = 10.0
#: unit a metre value may really be in, with the factor to metres (for "looks like mm" hints)
_LENGTH_UNITS = (("mm", 1e-3), ("cm", 1e-2))


def _length_hint(value_m: float, lo: float, hi: float) -> str:
    for unit, factor in _LENGTH_UNITS:
        if lo <= value_m * factor <= hi:
            return f"; looks like {unit} ({value_m:g} {unit} = {value_m * factor:g} m)"
    return ""


def validate_geometry(g: EngineGeometry, *, path=None) -> EngineGeometry:
    """Check a geometry made of plain numbers (SI): sizes and CR within :data:`ENGINE_RANGES`,
    a_c < l <= :data:`MAX_ROD_TO_CRANK` a_c. Lengths that look like mm or cm in metres say so."""
    fields = (("bore", g.bore_m), ("stroke", g.stroke_m), ("conrod_length", g.conrod_m),
              ("compression_ratio", g.compression_ratio))
    for name, value in fields:
        lo, hi, unit = ENGINE_RANGES[name]
        v = np.ravel(np.asarray(value, dtype=float))
        bad = v[~((v >= lo) & (v <= hi))]
        if bad.size:
            x = float(bad[0])
            hint = _length_hint(x, lo, hi) if unit == "m" else ""
            raise TraceValidationError(f"invalid engine geometry: {name} {x:g} {unit} is outside "
                                       f"{lo:g}...{hi:g} {unit}{hint}", path=path, column=name,
                                       expected=f"a {name.replace('_', ' ')} in {lo:g}...{hi:g} {unit}")
    a_c = np.asarray(g.stroke_m) / 2.0
    checks = (
        ("conrod_length", np.asarray(g.conrod_m) > a_c, "a connecting rod longer than the crank radius S/2"),
        ("conrod_length", np.asarray(g.conrod_m) <= MAX_ROD_TO_CRANK * a_c,
         f"a connecting rod at most {MAX_ROD_TO_CRANK:g} crank radii S/2 long (engines: 3...5)"),
    )
    for name, ok, expected in checks:
        if not bool(np.all(ok)):
            raise TraceValidationError(f"invalid engine geometry: {name}", path=path, column=name,
                                       expected=expected)
    return g


@dataclass(frozen=True)
class OperatingPoint:
    """Static description of the operating point of a trace (all SI; ``None`` when not stated).

    ``fuel_mass_kg`` is per cycle and cylinder. ``extras`` holds every further quantity of the engine
    file as ``(name, value, unit)`` with the value converted to SI where the unit is known.
    """

    speed_rpm: float | None = None
    intake_pressure_Pa: float | None = None
    intake_temperature_K: float | None = None
    fuel_mass_kg: float | None = None
    fuel_lhv_J_kg: float | None = None
    ivc_deg: float | None = None
    evo_deg: float | None = None
    n_cylinders: int | None = None
    wall_temperature_K: float | None = None
    initial_temperature_K: float | None = None
    extras: tuple[tuple[str, float, str], ...] = ()

    @property
    def fuel_energy_J(self) -> float | None:
        """m_f * LHV [J per cycle and cylinder], ``None`` when either is missing."""
        if self.fuel_mass_kg is None or self.fuel_lhv_J_kg is None:
            return None
        return self.fuel_mass_kg * self.fuel_lhv_J_kg

    @property
    def omega_rad_s(self) -> float | None:
        return None if self.speed_rpm is None else self.speed_rpm * 2.0 * np.pi / 60.0

    def extra(self, name: str, default=None):
        for k, v, _unit in self.extras:
            if k == name:
                return v
        return default


@dataclass(frozen=True)
class PressureTrace:
    """A cylinder-pressure record (pytree: ``crank_angle_deg``, ``pressure_Pa``, ``cycle``, ``geometry``
    are leaves; ``operating``, ``name``, ``source``, ``pressure_reference`` are static).

    Attributes:
        crank_angle_deg: (n,) crank angle [deg], 0 = firing TDC, increasing within each cycle.
        pressure_Pa: (n,) cylinder pressure [Pa].
        cycle: (n,) int cycle index for multi-cycle records, or ``None`` (one cycle / an average).
        geometry: :class:`EngineGeometry` or ``None``.
        operating: :class:`OperatingPoint` (static).
        pressure_reference: ``"as_measured"`` or a note on the pegging applied (static).
    """

    crank_angle_deg: jax.Array
    pressure_Pa: jax.Array
    cycle: jax.Array | None = None
    geometry: EngineGeometry | None = None
    operating: OperatingPoint = field(default_factory=OperatingPoint)
    name: str | None = None
    source: str | None = None
    pressure_reference: str = "as_measured"

    # --- construction -------------------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, crank_angle_deg, pressure_Pa, *, cycle=None, geometry=None,
                    operating: OperatingPoint | None = None, name=None, source=None,
                    check_units: bool = True) -> PressureTrace:
        """Validated trace from arrays (see :func:`validate_trace_arrays`); float64 numpy leaves."""
        theta, p, cyc = validate_trace_arrays(crank_angle_deg, pressure_Pa, cycle, path=source,
                                              check_units=check_units)
        if geometry is not None:
            validate_geometry(geometry, path=source)
        return cls(theta, p, cyc, geometry, operating or OperatingPoint(), name, source)

    def replace(self, **changes) -> PressureTrace:
        return dataclasses.replace(self, **changes)

    # --- views --------------------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        return int(np.shape(self.crank_angle_deg)[0])

    @property
    def n_cycles(self) -> int:
        return 1 if self.cycle is None else int(np.unique(np.asarray(self.cycle)).size)

    @property
    def step_deg(self) -> float:
        """Median sample spacing [deg]."""
        d = np.diff(np.asarray(self.crank_angle_deg))
        return float(np.median(d[d > 0]))

    @property
    def pressure_bar(self) -> np.ndarray:
        return np.asarray(self.pressure_Pa) / 1e5

    def with_offset(self, offset_Pa: float, note: str) -> PressureTrace:
        """The trace with ``offset_Pa`` added to every pressure (pegging); ``note`` says how it was found."""
        return self.replace(pressure_Pa=np.asarray(self.pressure_Pa) + float(offset_Pa),
                            pressure_reference=note)

    def select_cycle(self, k: int) -> PressureTrace:
        if self.cycle is None:
            if k != 0:
                raise IndexError(f"trace has one cycle; cycle {k} requested")
            return self
        m = np.asarray(self.cycle) == k
        if not m.any():
            raise IndexError(f"no cycle {k} in trace (cycles: {sorted(set(np.asarray(self.cycle).tolist()))})")
        return self.replace(crank_angle_deg=np.asarray(self.crank_angle_deg)[m],
                            pressure_Pa=np.asarray(self.pressure_Pa)[m], cycle=None)

    def mean_cycle(self) -> PressureTrace:
        """Ensemble average over cycles (all cycles must share one crank-angle grid)."""
        if self.cycle is None:
            return self
        cyc = np.asarray(self.cycle)
        ids = np.unique(cyc)
        grids = [np.asarray(self.crank_angle_deg)[cyc == k] for k in ids]
        if any(g.shape != grids[0].shape or not np.allclose(g, grids[0]) for g in grids):
            raise TraceValidationError("cycles do not share one crank-angle grid; cannot average",
                                       path=self.source, column="crank_angle",
                                       expected="the same angles in every cycle")
        p = np.mean([np.asarray(self.pressure_Pa)[cyc == k] for k in ids], axis=0)
        return self.replace(crank_angle_deg=grids[0], pressure_Pa=p, cycle=None,
                            name=(self.name or "trace") + f" (mean of {ids.size} cycles)")

    def window(self, deg0: float, deg1: float) -> PressureTrace:
        """Samples with deg0 <= theta <= deg1 (single-cycle traces)."""
        if self.cycle is not None:
            raise TraceValidationError("window() needs a single cycle; use mean_cycle() or select_cycle()",
                                       path=self.source)
        th = np.asarray(self.crank_angle_deg)
        m = (th >= deg0) & (th <= deg1)
        if m.sum() < 5:
            raise TraceValidationError(
                f"the window {deg0}...{deg1} deg holds {int(m.sum())} samples", path=self.source,
                column="crank_angle", expected=f"at least 5 samples; the trace covers {th[0]}...{th[-1]} deg")
        return self.replace(crank_angle_deg=th[m], pressure_Pa=np.asarray(self.pressure_Pa)[m])

    def require_geometry(self) -> EngineGeometry:
        if self.geometry is None:
            raise TraceValidationError("the trace has no engine geometry", path=self.source,
                                       expected="an engine file (bore, stroke, conrod_length, compression_ratio)")
        return self.geometry


jax.tree_util.register_dataclass(
    PressureTrace,
    data_fields=["crank_angle_deg", "pressure_Pa", "cycle", "geometry"],
    meta_fields=["operating", "name", "source", "pressure_reference"],
)


def validate_trace_arrays(crank_angle_deg, pressure_Pa, cycle=None, *, path=None, first_line=None,
                          check_units: bool = True):
    """Validate and convert trace arrays; returns ``(theta_deg, p_Pa, cycle)`` as numpy arrays.

    Checks: 1-D equal lengths (>= 5 samples), finite values (a NaN names its data row), crank angle
    strictly increasing within each cycle, uniform spacing without gaps (a step > ``GAP_FACTOR`` x the
    median step is a gap), at most 720 deg per cycle, and - with ``check_units`` - that the angle does
    not look like radians and the peak pressure lies in ``PEAK_PRESSURE_RANGE_PA``.
    ``first_line``: file line of data row 1 (readers pass it so errors name the file line).
    """
    th = np.asarray(crank_angle_deg, dtype=np.float64)
    p = np.asarray(pressure_Pa, dtype=np.float64)

    def line_of(i):
        return None if first_line is None else first_line + i

    if th.ndim != 1 or p.ndim != 1 or th.shape != p.shape:
        raise TraceValidationError(f"crank angle {th.shape} and pressure {p.shape} arrays differ in shape",
                                   path=path, expected="two 1-D arrays of equal length")
    if th.size < 5:
        raise TraceValidationError(f"only {th.size} samples", path=path, expected="at least 5 samples")
    for name, a in (("crank_angle", th), ("pressure", p)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            i = int(bad[0])
            raise TraceValidationError(f"value {a[i]} is not finite ({bad.size} such value(s))", path=path,
                                       line=line_of(i), row=i + 1, column=name, expected="finite numbers")
    if cycle is not None:
        cyc = np.asarray(cycle)
        if cyc.shape != th.shape:
            raise TraceValidationError("cycle index and crank angle differ in length", path=path,
                                       column="cycle", expected="one cycle index per sample")
        if not np.all(np.isfinite(cyc.astype(float))) or np.any(cyc.astype(float) != np.round(cyc.astype(float))):
            raise TraceValidationError("cycle index must hold whole numbers", path=path, column="cycle",
                                       expected="integers")
        cyc = cyc.astype(np.int64)
        starts = np.flatnonzero(np.diff(cyc) != 0) + 1
        if np.any(np.diff(cyc) < 0):
            i = int(np.flatnonzero(np.diff(cyc) < 0)[0]) + 1
            raise TraceValidationError("cycle index decreases", path=path, line=line_of(i), row=i + 1,
                                       column="cycle", expected="cycles stored one after the other")
    else:
        cyc = None
        starts = np.array([], dtype=int)
    bounds = [0, *starts.tolist(), th.size]
    steps = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        d = np.diff(th[a:b])
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = a + int(bad[0]) + 1
            hint = "" if cyc is not None else " (a file with several cycles needs a 'cycle' column)"
            raise TraceValidationError(
                f"crank angle {th[i]} does not increase after {th[i - 1]}{hint}", path=path,
                line=line_of(i), row=i + 1, column="crank_angle", expected="strictly increasing angles")
        if th[b - 1] - th[a] > 720.0 + 1e-9:
            raise TraceValidationError(
                f"one cycle spans {th[b - 1] - th[a]:.6g} deg", path=path, line=line_of(b - 1), row=b,
                column="crank_angle", expected="at most 720 deg per cycle (multi-cycle data needs a 'cycle' column)")
        steps.append(d)
    d_all = np.concatenate(steps) if steps else np.array([])
    if d_all.size:
        med = float(np.median(d_all))
        for a, b, d in zip(bounds[:-1], bounds[1:], steps):
            big = np.flatnonzero(d > GAP_FACTOR * med)
            if big.size:
                i = a + int(big[0]) + 1
                raise TraceValidationError(
                    f"gap in crank angle: {th[i - 1]} -> {th[i]} deg ({d[big[0]]:.6g} deg, median step {med:.6g})",
                    path=path, line=line_of(i), row=i + 1, column="crank_angle",
                    expected="a uniform angle grid without missing samples")
            small = np.flatnonzero(d < (1.0 - UNIFORM_TOL) * med / GAP_FACTOR)
            if small.size:
                i = a + int(small[0]) + 1
                raise TraceValidationError(
                    f"irregular crank-angle step {d[small[0]]:.6g} deg (median {med:.6g})", path=path,
                    line=line_of(i), row=i + 1, column="crank_angle", expected="a uniform angle grid")
    if check_units:
        span = float(th.max() - th.min())
        if span <= 2 * np.pi + 1e-9 and np.max(np.abs(th)) <= 2 * np.pi + 1e-9:
            raise TraceValidationError(
                f"crank angle spans only {span:.4g} deg within +-2 pi", path=path, column="crank_angle",
                expected="degrees (the values look like radians: use a '_rad' column or angle_unit='rad')")
        peak = float(np.max(p))
        lo, hi = PEAK_PRESSURE_RANGE_PA
        if not lo <= peak <= hi:
            raise TraceValidationError(
                f"peak pressure {peak:.6g} Pa is outside {lo:.0e}...{hi:.0e} Pa", path=path, column="pressure",
                expected="a cylinder pressure; check the pressure unit (bar, kPa, MPa, Pa)")
    return th, p, cyc
