"""Comparison protocols of the extrapolation lab (spec 08 §8.1): which points are fitted, which judged.

A protocol is a pure description. :func:`plan` turns a protocol name and a map into a :class:`Plan`: a
tuple of :class:`Split` s (one per fit: a boolean ``fit`` mask and a boolean ``judge`` mask over the
map's points) or, for ``physics``, a :class:`PhysicsGrid` outside the map. Nothing here fits or
predicts; :mod:`jturbo.lab.compare` executes plans.

=================  ====================================  ===============================  ==============
protocol           fitted on                             judged on                        measures
=================  ====================================  ===============================  ==============
``in_map``         all points                            all points                       representation
``drop_lowest``    all but the lowest speed line         the lowest line                  extrapolation down
``drop_two_lowest`` all but the two lowest lines         those two                        harder, down
``drop_highest``   all but the highest line              the highest line                 extrapolation up
``loso``           all lines but one, each in turn       the line left out (n folds)      interpolation
``physics``        all points                            a grid outside the map           sanity (§8.3)
=================  ====================================  ===============================  ==============

Speed lines are ranked by speed *within each vane position* (turbine VGT maps; a compressor or
fixed-geometry turbine has one group), so ``drop_lowest`` on a VGT map drops the lowest line of every
vane position. A protocol needs every group to keep at least ``min_fit_lines`` (default 2: the speed
dependence of a family is undetermined by one line) lines after dropping; a map too small gets a plan
with ``applicable=False`` and the reason, never an exception.

Physics grid (spec 08 §8.1, spec 02 §2.8, spec 03 §3.6). Compressor: ``n_speeds`` corrected speeds
from ``speed_fraction`` (10 %) of the lowest mapped speed to the top mapped speed, and on each of them
``n_flow`` flow positions from 0 to the end of the fitted speed line (the family's flow limit, i.e.
where the line reaches pressure ratio 1 or its pole guard, capped at ``flow_cap`` x the largest
mapped flow): ``flow_fractions`` in [0, 1] place the points along ``[0, flow_end(N)]``. Where the
family supports Pi < 1 (its flow limit lies beyond Pi = 1) the grid reaches it. Turbine: the same
speeds per vane position, expansion ratios from ``ratio_floor`` (1.05) to the largest mapped one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jturbo.errors import JturboError
from jturbo.maps import AbstractMap, TurbineMap

PROTOCOLS = ("in_map", "drop_lowest", "drop_two_lowest", "drop_highest", "loso", "physics")
#: protocols judged on measured points (all but ``physics``)
POINT_PROTOCOLS = PROTOCOLS[:-1]
#: what each protocol measures (for reports)
DESCRIPTIONS = {
    "in_map": "fit on all points, judged on all points (representation accuracy)",
    "drop_lowest": "fit without the lowest speed line, judged on it (extrapolation to lower speed)",
    "drop_two_lowest": "fit without the two lowest speed lines, judged on them (harder low-speed extrapolation)",
    "drop_highest": "fit without the highest speed line, judged on it (extrapolation upward)",
    "loso": "leave one speed line out, each in turn, judged on the line left out (interpolation between speeds)",
    "physics": "fit on all points, judged on a grid outside the map (sanity scores, spec 08 §8.3)",
}
MIN_FIT_LINES = 2
SPEED_FRACTION = 0.10
N_GRID_SPEEDS = 12
N_GRID_FLOWS = 41
FLOW_CAP = 1.5
TURBINE_RATIO_FLOOR = 1.05


class ProtocolError(JturboError, ValueError):
    """An unknown protocol name or an invalid protocol option."""


@dataclass(frozen=True, eq=False)
class Split:
    """One fit of a protocol.

    Attributes:
        protocol: the protocol name.
        label: fold label (``"all"``; ``"line 3"`` for the ``loso`` fold leaving line 3 out).
        fit: boolean mask over the map's points: the points the family is fitted on.
        judge: boolean mask: the points its predictions are judged on (never fitted, except ``in_map``).
        held_out: speed-line indices left out of the fit (empty for ``in_map`` and ``physics``).
    """

    protocol: str
    label: str
    fit: np.ndarray
    judge: np.ndarray
    held_out: tuple[int, ...] = ()

    @property
    def fit_index(self) -> np.ndarray:
        return np.flatnonzero(self.fit)

    @property
    def judge_index(self) -> np.ndarray:
        return np.flatnonzero(self.judge)


@dataclass(frozen=True, eq=False)
class PhysicsGrid:
    """Where the physics protocol evaluates a fitted model (see the module docstring).

    Attributes:
        kind: map kind.
        speeds: grid speeds [map speed unit], ascending, from ``speed_fraction`` x the lowest mapped speed
            to the top mapped speed (per vane position for turbines: ``vanes`` gives the vane position).
        vanes: vane position of each speed (zeros for compressors and fixed-geometry turbines).
        vgt: whether the map has vane positions (then predictions take ``vanes``).
        flow_fractions: compressor: positions in [0, 1] along [0, flow_end(N)] of each grid speed line.
        ratios: turbine: expansion ratios from ``ratio_floor`` to the largest mapped one.
        flow_cap: compressor grid lines end at most at ``flow_cap`` [map flow unit] (1.5 x max mapped flow).
        lowest_mapped_speed, top_speed: of the map [map speed unit].
    """

    kind: str
    speeds: np.ndarray
    vanes: np.ndarray
    flow_fractions: np.ndarray
    ratios: np.ndarray
    flow_cap: float
    lowest_mapped_speed: float
    top_speed: float
    speed_fraction: float
    vgt: bool = False


@dataclass(frozen=True, eq=False)
class Plan:
    """A protocol applied to one map: its splits (or grid), or why it is not applicable."""

    protocol: str
    applicable: bool
    reason: str = ""
    splits: tuple[Split, ...] = ()
    grid: PhysicsGrid | None = None
    description: str = field(default="")

    @property
    def judged_on(self) -> str:
        return "grid" if self.protocol == "physics" else "points"

    def record(self) -> dict:
        """Plain-data summary (for reports and ``--json``)."""
        return {
            "protocol": self.protocol,
            "applicable": self.applicable,
            "reason": self.reason,
            "n_fits": len(self.splits),
            "judged_on": self.judged_on,
            "description": self.description or DESCRIPTIONS[self.protocol],
        }


def resolve_protocols(spec="all") -> tuple[str, ...]:
    """Protocol names from ``"all"``, a comma-separated string or a sequence (order kept, no repeats)."""
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "all"):
        return PROTOCOLS
    names = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else [str(s) for s in spec]
    names = [n for n in names if n]
    if not names:
        raise ProtocolError("no protocol named (expected 'all' or a comma-separated list of: "
                            + ", ".join(PROTOCOLS) + ")")
    unknown = [n for n in names if n not in PROTOCOLS]
    if unknown:
        raise ProtocolError(f"unknown protocol(s) {', '.join(repr(u) for u in unknown)} "
                            f"(expected 'all' or some of: {', '.join(PROTOCOLS)})")
    return tuple(dict.fromkeys(names))


def line_groups(m: AbstractMap) -> list[np.ndarray]:
    """Speed-line indices per vane position (one group for compressors), each ascending in speed."""
    speeds = np.asarray(m.line_speeds)
    if isinstance(m, TurbineMap):
        vanes = np.asarray(m.line_vanes)
        groups = [np.flatnonzero(vanes == v) for v in np.unique(vanes)]
    else:
        groups = [np.arange(m.n_lines)]
    return [g[np.argsort(speeds[g], kind="stable")] for g in groups]


def _mask(m: AbstractMap, lines) -> np.ndarray:
    return np.isin(np.asarray(m.line), np.asarray(list(lines), dtype=int))


def _drop_split(m: AbstractMap, protocol: str, held: list[int]) -> Split:
    judge = _mask(m, held)
    return Split(protocol, "all", ~judge, judge, tuple(int(i) for i in sorted(held)))


def _too_small(protocol: str, m: AbstractMap, groups, need: int, min_fit_lines: int) -> str:
    sizes = [len(g) for g in groups]
    where = "" if len(groups) == 1 else " per vane position"
    return (f"{protocol} needs >= {need} speed lines{where} (>= {min_fit_lines} left to fit), "
            f"the map has {', '.join(str(s) for s in sizes)}")


def physics_grid(m: AbstractMap, *, speed_fraction: float = SPEED_FRACTION, n_speeds: int = N_GRID_SPEEDS,
                 n_flow: int = N_GRID_FLOWS, flow_cap: float = FLOW_CAP,
                 ratio_floor: float = TURBINE_RATIO_FLOOR) -> PhysicsGrid:
    """The physics-protocol grid of a map (see the module docstring)."""
    if not 0.0 < speed_fraction <= 1.0:
        raise ProtocolError(f"speed_fraction must be in (0, 1], got {speed_fraction!r}")
    if n_speeds < 2 or n_flow < 3:
        raise ProtocolError(f"the physics grid needs >= 2 speeds and >= 3 flows, got {n_speeds}, {n_flow}")
    speeds_all, vanes_all = [], []
    lows, tops = [], []
    line_speeds = np.asarray(m.line_speeds, float)
    for g in line_groups(m):
        lo, top = float(line_speeds[g].min()), float(line_speeds[g].max())
        lows.append(lo)
        tops.append(top)
        s = np.unique(np.concatenate([np.linspace(speed_fraction * lo, top, n_speeds), line_speeds[g]]))
        speeds_all.append(s)
        vane = float(np.asarray(m.line_vanes)[g[0]]) if isinstance(m, TurbineMap) else 0.0
        vanes_all.append(np.full(s.size, vane))
    ratio = np.asarray(m.ratio, float)
    ratios = (np.linspace(ratio_floor, max(float(ratio.max()), ratio_floor * 1.01), n_flow)
              if isinstance(m, TurbineMap) else np.zeros(0))
    return PhysicsGrid(kind=m.kind, speeds=np.concatenate(speeds_all), vanes=np.concatenate(vanes_all),
                       flow_fractions=np.linspace(0.0, 1.0, n_flow), ratios=ratios,
                       flow_cap=float(flow_cap * np.max(np.asarray(m.flow, float))),
                       lowest_mapped_speed=float(min(lows)), top_speed=float(max(tops)),
                       speed_fraction=float(speed_fraction),
                       vgt=isinstance(m, TurbineMap) and m.vane_position is not None)


def plan(m: AbstractMap, protocol: str, *, min_fit_lines: int = MIN_FIT_LINES, **grid_options) -> Plan:
    """The :class:`Plan` of ``protocol`` on map ``m`` (``applicable=False`` with a reason if too small)."""
    (protocol,) = resolve_protocols([protocol])
    if min_fit_lines < 1:
        raise ProtocolError(f"min_fit_lines must be >= 1, got {min_fit_lines!r}")
    desc = DESCRIPTIONS[protocol]
    n = m.n_points
    groups = line_groups(m)
    smallest = min(len(g) for g in groups) if groups else 0
    if n == 0:
        return Plan(protocol, False, "the map has no points", description=desc)
    if protocol == "in_map":
        everything = np.ones(n, bool)
        return Plan(protocol, True, splits=(Split(protocol, "all", everything, everything.copy()),),
                    description=desc)
    if protocol == "physics":
        if smallest < min_fit_lines:
            return Plan(protocol, False, _too_small(protocol, m, groups, min_fit_lines, min_fit_lines),
                        description=desc)
        everything = np.ones(n, bool)
        return Plan(protocol, True, splits=(Split(protocol, "all", everything, np.zeros(n, bool)),),
                    grid=physics_grid(m, **grid_options), description=desc)
    drop = {"drop_lowest": 1, "drop_two_lowest": 2, "drop_highest": 1, "loso": 1}[protocol]
    need = min_fit_lines + drop
    if smallest < need:
        return Plan(protocol, False, _too_small(protocol, m, groups, need, min_fit_lines), description=desc)
    if protocol == "drop_lowest":
        splits = (_drop_split(m, protocol, [int(g[0]) for g in groups]),)
    elif protocol == "drop_two_lowest":
        splits = (_drop_split(m, protocol, [int(i) for g in groups for i in g[:2]]),)
    elif protocol == "drop_highest":
        splits = (_drop_split(m, protocol, [int(g[-1]) for g in groups]),)
    else:  # loso
        splits = tuple(
            Split(protocol, f"line {i}", ~_mask(m, [i]), _mask(m, [i]), (int(i),))
            for i in range(m.n_lines)
        )
    return Plan(protocol, True, splits=splits, description=desc)


def plans(m: AbstractMap, protocols="all", **options) -> dict[str, Plan]:
    """``{name: plan(m, name)}`` for the protocols named (see :func:`resolve_protocols`)."""
    return {p: plan(m, p, **options) for p in resolve_protocols(protocols)}
