"""Surge, zero-slope and choke lines: extraction rules, polynomial fits, order degradation, evaluation."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from jturbo.compressor.lines import (BoundaryError, BoundaryOrderWarning, choke_points, evaluate_line,
                                     fit_boundary, fit_choke_line, fit_surge_line, fit_zero_slope_line,
                                     line_curve, surge_points, zero_slope_points)
from jturbo.io import read_map
from jturbo.maps import CompressorMap, MapMeta


def synthetic_map(speeds, surge_pr, choke_pr, top_shift=0.0, n=7):
    """Speed lines with known end points; each line is a parabola in flow with its top at ``top_shift``
    of the way from the surge end (0: monotone lines, top at the surge point)."""
    sp, fl, pr = [], [], []
    for i, (N, p0, p1) in enumerate(zip(speeds, surge_pr, choke_pr)):
        q = np.linspace(0.05 + 0.01 * i, 0.15 + 0.03 * i, n)
        qt = q[0] + top_shift * (q[-1] - q[0])
        a = (p1 - p0) / ((q[-1] - qt) ** 2 - (q[0] - qt) ** 2)
        top = p0 - a * (q[0] - qt) ** 2
        sp += [N] * n
        fl += list(q)
        pr += list(top + a * (q - qt) ** 2)
    return CompressorMap(speed=sp, mass_flow=fl, pressure_ratio=pr, meta=MapMeta(kind="compressor"))


def test_surge_and_choke_points_are_the_line_ends():
    m = synthetic_map([5e4, 8e4, 1.1e5], [1.3, 1.8, 2.6], [1.1, 1.4, 1.9])
    s, c = surge_points(m), choke_points(m)
    np.testing.assert_allclose(s.speed, [5e4, 8e4, 1.1e5])
    np.testing.assert_allclose(s.mass_flow, [0.05, 0.06, 0.07])
    np.testing.assert_allclose(s.pressure_ratio, [1.3, 1.8, 2.6])
    np.testing.assert_allclose(c.mass_flow, [0.15, 0.18, 0.21])
    np.testing.assert_allclose(c.pressure_ratio, [1.1, 1.4, 1.9])
    # monotone lines: the zero-slope point is the surge point
    z = zero_slope_points(m)
    np.testing.assert_allclose(z.mass_flow, s.mass_flow)


def test_zero_slope_point_is_the_parabola_vertex():
    # 9 points per line, vertex a quarter of the way along: the refined zero-slope point is exact
    m = synthetic_map([5e4, 8e4], [1.3, 1.8], [1.1, 1.4], top_shift=0.3, n=9)
    z = zero_slope_points(m, refine=True)
    for i, ix in enumerate(m.lines()):
        q = m.mass_flow[ix]
        qt = q[0] + 0.3 * (q[-1] - q[0])
        assert z.mass_flow[i] == pytest.approx(qt, rel=1e-10)
        assert z.pressure_ratio[i] > np.max(m.pressure_ratio[ix])  # the vertex lies above the measured points
    z0 = zero_slope_points(m, refine=False)
    assert np.all(z0.pressure_ratio <= z.pressure_ratio)
    assert surge_points(m, rule="zero_slope").mass_flow == pytest.approx(z.mass_flow)


def test_surge_line_recovers_a_known_quadratic():
    flows = np.array([0.05, 0.07, 0.09, 0.11, 0.13])
    truth = lambda q: 0.9 + 12.0 * q + 40.0 * q**2  # noqa: E731
    m = CompressorMap(speed=np.repeat([5e4, 6e4, 7e4, 8e4, 9e4], 2),
                      mass_flow=np.ravel(np.column_stack([flows, flows + 0.05])),
                      pressure_ratio=np.ravel(np.column_stack([truth(flows), truth(flows) - 0.1])),
                      meta=MapMeta(kind="compressor"))
    line = fit_surge_line(m)
    assert line.order == 2 and line.kind == "surge"
    q = np.linspace(0.05, 0.13, 11)
    np.testing.assert_allclose(np.asarray(evaluate_line(line, q)), truth(q), rtol=1e-12)
    # jittable, pure evaluation
    np.testing.assert_allclose(np.asarray(jax.jit(lambda x: evaluate_line(line, x))(q)), truth(q), rtol=1e-12)
    xs, ys = line_curve(line, 5)
    assert xs[0] == pytest.approx(0.05) and xs[-1] == pytest.approx(0.13)
    np.testing.assert_allclose(ys, truth(xs), rtol=1e-12)


def test_choke_line_fourth_order_and_speed_axis():
    speeds = np.linspace(4e4, 1.2e5, 6)
    flow = lambda n: 0.02 + 1e-6 * n + 3e-12 * n**2 - 1e-17 * n**3 + 2e-23 * n**4  # noqa: E731
    m = CompressorMap(speed=np.repeat(speeds, 2),
                      mass_flow=np.ravel(np.column_stack([0.5 * flow(speeds), flow(speeds)])),
                      pressure_ratio=np.ravel(np.column_stack([np.full(6, 2.0), np.full(6, 1.5)])),
                      meta=MapMeta(kind="compressor"))
    line = fit_choke_line(m, x="speed", y="mass_flow")
    assert line.order == 4
    n = np.linspace(4e4, 1.2e5, 9)
    np.testing.assert_allclose(np.asarray(evaluate_line(line, n)), flow(n), rtol=1e-9)


def test_order_degrades_with_a_warning_when_lines_are_few():
    m = synthetic_map([5e4, 8e4, 1.1e5], [1.3, 1.8, 2.6], [1.1, 1.4, 1.9])
    with pytest.warns(BoundaryOrderWarning, match="order 4 needs at least 5"):
        line = fit_choke_line(m)
    assert (line.order, line.requested_order) == (2, 4)
    # three points, order 2: interpolates them exactly
    c = choke_points(m)
    np.testing.assert_allclose(np.asarray(evaluate_line(line, c.mass_flow)), c.pressure_ratio, rtol=1e-12)
    one = synthetic_map([5e4], [1.3], [1.1])
    with pytest.warns(BoundaryOrderWarning):
        flat = fit_surge_line(one)
    assert flat.order == 0 and float(evaluate_line(flat, 0.3)) == pytest.approx(1.3)


def test_bad_arguments_raise_specific_errors():
    m = synthetic_map([5e4, 8e4, 1.1e5], [1.3, 1.8, 2.6], [1.1, 1.4, 1.9])
    with pytest.raises(BoundaryError, match="unknown map variable 'flow'"):
        fit_surge_line(m, x="flow")
    with pytest.raises(BoundaryError, match="both 'mass_flow'"):
        fit_boundary(surge_points(m), 2, "mass_flow", "mass_flow")
    with pytest.raises(BoundaryError, match="negative"):
        fit_boundary(surge_points(m), -1)
    with pytest.raises(BoundaryError, match="unknown surge rule"):
        surge_points(m, rule="leftmost")


def test_gt35v_lines(gt35v_path):
    m = read_map(gt35v_path)
    s, c = surge_points(m), choke_points(m)
    assert s.speed.shape == (7,)
    # first and last rows of the 50 krpm line and of the 133 krpm line in the file
    assert (s.mass_flow[0], s.pressure_ratio[0]) == (0.0435, 1.3167)
    assert (c.mass_flow[-1], c.pressure_ratio[-1]) == (0.3787, 2.2873)
    surge = fit_surge_line(m)
    choke = fit_choke_line(m)
    assert (surge.order, choke.order) == (2, 4)
    # the least-squares polynomials in the raw flow (numpy's independent polyfit) give the same line
    q = np.linspace(0.04, 0.38, 9)
    np.testing.assert_allclose(np.asarray(evaluate_line(surge, q)),
                               np.polyval(np.polyfit(s.mass_flow, s.pressure_ratio, 2), q), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(evaluate_line(choke, q)),
                               np.polyval(np.polyfit(c.mass_flow, c.pressure_ratio, 4), q), rtol=1e-8)
    # and the surge line passes within 4 % of every surge point
    np.testing.assert_allclose(np.asarray(evaluate_line(surge, s.mass_flow)), s.pressure_ratio, rtol=0.04)
    zsl = fit_zero_slope_line(m)
    assert zsl.kind == "zero_slope"
