"""Protocol bookkeeping (spec 08 §8.1): which points are fitted and which judged, and "not applicable"."""

from __future__ import annotations

import numpy as np
import pytest
from testpaths import CANONICAL, TURBINE_MAPS

from jturbo.io import read_map
from jturbo.lab.protocols import (
    POINT_PROTOCOLS,
    PROTOCOLS,
    ProtocolError,
    line_groups,
    physics_grid,
    plan,
    plans,
    resolve_protocols,
)
from jturbo.maps import CompressorMap, MapMeta, TurbineMap


@pytest.fixture(scope="module")
def gt35v():
    return read_map(CANONICAL / "gt35v_compressor.csv")


def small_map(n_lines: int) -> CompressorMap:
    speeds = np.repeat(50000.0 + 20000.0 * np.arange(n_lines), 3)
    q = np.tile([0.05, 0.1, 0.15], n_lines) + 0.01 * np.repeat(np.arange(n_lines), 3)
    pr = 1.2 + 0.3 * np.repeat(np.arange(n_lines), 3) - np.tile([0.0, 0.02, 0.05], n_lines)
    return CompressorMap(speeds, q, pr, meta=MapMeta(kind="compressor", name="tiny"))


def vgt_map(lines_per_vane=(3, 3)) -> TurbineMap:
    S, Q, R, V = [], [], [], []
    for v, n in zip((0.2, 0.8), lines_per_vane):
        for k in range(n):
            er = np.array([1.3, 1.8, 2.4])
            S.append(np.full(3, 1000.0 * (3 + 2 * k)))
            Q.append(0.1 * (1 + v) * np.sqrt(1 - er**-2))
            R.append(er)
            V.append(np.full(3, v))
    cat = np.concatenate
    return TurbineMap(cat(S), cat(Q), cat(R), vane_position=cat(V), meta=MapMeta(kind="turbine", name="vgt"))


def test_resolve_protocols():
    assert resolve_protocols("all") == PROTOCOLS
    assert resolve_protocols(None) == PROTOCOLS
    assert resolve_protocols("loso, in_map,loso") == ("loso", "in_map")
    assert resolve_protocols(["physics"]) == ("physics",)
    with pytest.raises(ProtocolError, match="unknown protocol.*'drop_lowst'"):
        resolve_protocols("in_map,drop_lowst")
    with pytest.raises(ProtocolError, match="no protocol"):
        resolve_protocols(" , ")


def test_in_map_fits_and_judges_everything(gt35v):
    (s,) = plan(gt35v, "in_map").splits
    assert s.fit.all() and s.judge.all() and s.fit.size == gt35v.n_points == 51


@pytest.mark.parametrize("protocol, held", [("drop_lowest", [0]), ("drop_two_lowest", [0, 1]),
                                            ("drop_highest", [6])])
def test_drop_protocols_judge_exactly_the_dropped_lines(gt35v, protocol, held):
    pl = plan(gt35v, protocol)
    assert pl.applicable and len(pl.splits) == 1
    s = pl.splits[0]
    line = np.asarray(gt35v.line)
    speeds = gt35v.line_speeds
    # the held-out lines are the lowest/highest by speed, whatever their index
    order = np.argsort(speeds)
    expect = sorted(order[:len(held)] if protocol != "drop_highest" else order[-1:])
    assert list(s.held_out) == expect == held
    assert np.array_equal(s.judge, np.isin(line, held))
    assert not np.any(s.fit & s.judge) and np.all(s.fit | s.judge)
    assert s.judge.sum() == sum(int(gt35v.line_sizes[i]) for i in held)
    fitted_speeds = np.unique(np.asarray(gt35v.speed)[s.fit])
    assert not np.any(np.isin(np.asarray(gt35v.speed)[s.judge], fitted_speeds))


def test_loso_judges_every_point_exactly_once_and_never_fits_it(gt35v):
    pl = plan(gt35v, "loso")
    assert pl.applicable and len(pl.splits) == gt35v.n_lines == 7
    judged = np.zeros(gt35v.n_points, int)
    for i, s in enumerate(pl.splits):
        assert s.held_out == (i,) and s.label == f"line {i}"
        assert not np.any(s.fit & s.judge)
        assert np.array_equal(s.judge, np.asarray(gt35v.line) == i)
        assert s.fit.sum() == gt35v.n_points - gt35v.line_sizes[i]
        judged += s.judge
    assert np.all(judged == 1)


def test_physics_grid_reaches_ten_percent_speed_and_zero_flow(gt35v):
    pl = plan(gt35v, "physics")
    g = pl.grid
    assert pl.applicable and pl.splits[0].fit.all() and not pl.splits[0].judge.any()
    low, top = gt35v.line_speeds.min(), gt35v.line_speeds.max()
    assert g.speeds.min() == pytest.approx(0.1 * low) and g.speeds.max() == pytest.approx(top)
    assert np.all(np.diff(g.speeds) > 0)
    assert np.all(np.isin(gt35v.line_speeds, g.speeds))  # the mapped speeds are on the grid too
    assert g.flow_fractions[0] == 0.0 and g.flow_fractions[-1] == 1.0
    assert g.flow_cap == pytest.approx(1.5 * np.max(gt35v.mass_flow))
    g2 = physics_grid(gt35v, speed_fraction=0.25, n_speeds=5, n_flow=9)
    assert g2.speeds.min() == pytest.approx(0.25 * low) and g2.flow_fractions.size == 9
    with pytest.raises(ProtocolError):
        physics_grid(gt35v, speed_fraction=0.0)


@pytest.mark.parametrize("n_lines, applicable", [
    (1, {"in_map"}),
    (2, {"in_map", "physics"}),
    (3, {"in_map", "physics", "drop_lowest", "drop_highest", "loso"}),
    (4, set(PROTOCOLS)),
])
def test_small_maps_get_not_applicable_plans_with_a_reason(n_lines, applicable):
    m = small_map(n_lines)
    got = plans(m)
    assert {p for p, pl in got.items() if pl.applicable} == applicable
    for p, pl in got.items():
        if not pl.applicable:
            assert pl.splits == () and f"the map has {n_lines}" in pl.reason and p in pl.reason
            rec = pl.record()
            assert rec["applicable"] is False and rec["reason"] == pl.reason and rec["n_fits"] == 0


def test_min_fit_lines_option():
    m = small_map(3)
    assert not plan(m, "drop_lowest", min_fit_lines=3).applicable
    assert plan(m, "drop_two_lowest", min_fit_lines=1).applicable
    with pytest.raises(ProtocolError):
        plan(m, "in_map", min_fit_lines=0)


def test_vgt_turbine_drops_the_lowest_line_of_every_vane_position():
    m = vgt_map((3, 3))
    groups = line_groups(m)
    assert len(groups) == 2
    s = plan(m, "drop_lowest").splits[0]
    vanes = np.asarray(m.vane_position)
    speed = np.asarray(m.speed)
    for v in (0.2, 0.8):
        judged = s.judge & (vanes == v)
        assert np.all(speed[judged] == speed[vanes == v].min())
    s = plan(m, "drop_highest").splits[0]
    assert np.all(speed[s.judge] == 7000.0) and s.judge.sum() == 6
    g = plan(m, "physics").grid
    assert set(np.unique(g.vanes)) == {0.2, 0.8} and g.ratios[0] == pytest.approx(1.05)
    uneven = plans(vgt_map((3, 2)))
    assert not uneven["drop_lowest"].applicable and "per vane position" in uneven["drop_lowest"].reason
    assert uneven["loso"].applicable is False and uneven["in_map"].applicable


@pytest.mark.parametrize("path", TURBINE_MAPS[:2], ids=lambda p: p.name)
def test_real_turbine_maps_plan_every_protocol(path):
    m = read_map(path)
    for p, pl in plans(m).items():
        if pl.applicable and p in POINT_PROTOCOLS and p != "in_map":
            judged = np.zeros(m.n_points, int)
            for s in pl.splits:
                assert not np.any(s.fit & s.judge) and s.fit.any() and s.judge.any()
                judged += s.judge
            assert judged.max() == 1  # no point is judged twice
