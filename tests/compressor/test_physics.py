"""Physics-informed extrapolation penalties (jturbo.compressor.physics, spec 02 §2.8).

Truth: hand-computed line ends, analytic maps whose penalties are known in closed form, central finite
differences of the penalty gradient, bit-identity of physics_weight = 0, and the sanity scores of
jturbo.lab.sanity after the polish.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from testpaths import CANONICAL

import jturbo
from jturbo.api import in_map_metrics
from jturbo.compressor import physics
from jturbo.compressor.base import AbstractCompressorFamily, FamilyError
from jturbo.lab.sanity import checks_for_items, failed_checks, sanity_scores
from jturbo.maps import CompressorMap

GT35V = CANONICAL / "gt35v_compressor.csv"
#: the §2.8 items the acceptance names (1, 2, 4, 5, 6)
ITEMS = checks_for_items(1, 2, 4, 5, 6)  # spec 02 §2.8 items 1, 2, 4, 5, 6


def small_map() -> CompressorMap:
    df = pd.DataFrame({"speed_corr_rpm": np.repeat([50000.0, 100000.0], 3),
                       "mass_flow_corr_kg_s": [0.05, 0.10, 0.15, 0.10, 0.15, 0.20],
                       "pressure_ratio": [1.30, 1.25, 1.10, 2.00, 1.90, 1.50],
                       "efficiency": [0.60, 0.70, 0.60, 0.65, 0.75, 0.60]})
    return CompressorMap.from_dataframe(df, name="two lines")


@pytest.fixture(scope="module")
def gt35v():
    return jturbo.read_map(GT35V)


def test_line_end_rule_by_hand():
    m = small_map()
    # line 1: slope (1.10 - 1.25)/0.05 = -3, extension 0.10/3; line 2: slope -8, extension 0.5/8
    q1 = np.array([0.15 + 0.1 / 3.0, 0.20 + 0.0625])
    c1 = (q1[1] - q1[0]) / 50000.0
    c0 = q1[0] - c1 * 50000.0
    got = physics.line_end_coefficients(m)
    np.testing.assert_allclose(got, (c0, c1), rtol=1e-12)
    g = physics.virtual_grid(m, None, n_speeds=5, n_flow=6)
    np.testing.assert_allclose(np.asarray(g["speeds"]), [500.0, 5000.0, 28750.0, 52500.0, 76250.0, 100000.0])
    np.testing.assert_allclose(np.asarray(g["line_end"]), c0 + c1 * np.asarray(g["speeds"]), rtol=1e-12)
    assert c0 > physics.CHOKE_FLOOR * q1.min()  # the floor is not active here
    assert float(g["pr_max"]) == 2.0 and float(g["flow_max"]) == 0.20 and g["frac"].shape == (6,)


def test_line_end_floor_and_flat_lines():
    # a map whose extrapolated ends would pass through zero at standstill: c0 is held at 25 % of the smallest end
    df = pd.DataFrame({"speed_corr_rpm": np.repeat([50000.0, 100000.0], 2),
                       "mass_flow_corr_kg_s": [0.01, 0.02, 0.10, 0.30], "pressure_ratio": [1.2, 1.2, 2.0, 1.6]})
    m = CompressorMap.from_dataframe(df, name="flat")
    c0, c1 = physics.line_end_coefficients(m)
    q1 = np.array([0.02 * 1.5, 0.30 + min(0.6 / 2.0, 0.15)])  # flat first line: capped 50 % extension
    assert c0 == pytest.approx(0.25 * q1.min())
    assert c1 == pytest.approx(np.sum((q1 - c0) * [5e4, 1e5]) / np.sum(np.square([5e4, 1e5])))


def _split(pen, grid):
    S, F = grid["speeds"].shape[0], grid["frac"].shape[0]
    sizes = {"zero": 1, "floor": S, "mono": S * (F - 1), "cross": (S - 1) * F, "high": S * F, "low": S * F,
             "smooth": S * (F - 2)}
    out, i = {}, 0
    for k, n in sizes.items():
        out[k] = np.asarray(pen[i:i + n])
        i += n
    assert i == pen.shape[0]
    return out


def test_penalties_vanish_for_a_physical_analytic_map_and_smoothness_is_exact(gt35v):
    g = physics.virtual_grid(gt35v, None)
    a, b = 1.5e-10, 2.0  # Pi = 1 + a N^2 - b q^2: Pi(0, 0) = 1, falling in q, rising in N
    pen = physics.penalty_residuals(lambda s, q: 1.0 + a * s**2 - b * q**2, lambda s, q: 0.6 + 0.0 * s, g)
    S, F = g["speeds"].shape[0], g["frac"].shape[0]
    parts = _split(pen[: pen.shape[0] - S * F], g)
    assert parts["zero"][0] == pytest.approx(a * float(g["speed_eps"]) ** 2, rel=1e-9)
    for k in ("floor", "mono", "cross", "high", "low"):
        assert np.all(parts[k] == 0.0), k
    # the crossing margin: neighbours closer than 10 % of their zero-flow gap somewhere are penalised

    def close(s, q):  # Pi = 1 + a N^2 (1 - 0.95 q / q_end(N_top)): near q_end(N_top) the gap shrinks to ~5 %
        return 1.0 + a * s**2 * (1.0 - 0.95 * q / float(g["line_end"][-1]))

    pc = _split(physics.pressure_ratio_penalties(close, g), g)["cross"].reshape(S - 1, F)
    assert pc[-1, -1] > 0 and pc[:, 0].max() == 0.0
    assert np.all(np.asarray(pen[-S * F:]) == 0.0)  # efficiency 0.6 inside (delta, 1 - delta)
    # second difference of a quadratic is exact: SMOOTHNESS * (-2 b end^2 / pr_max) * sqrt(h / S)
    h = 1.0 / (F - 1)
    want = physics.SMOOTHNESS * (-2.0 * b * np.asarray(g["line_end"]) ** 2 / float(g["pr_max"])) * np.sqrt(h / S)
    np.testing.assert_allclose(parts["smooth"].reshape(S, F - 2), np.repeat(want[:, None], F - 2, 1), rtol=1e-8)


@pytest.mark.parametrize("n_flow", [24, 96])
def test_monotone_penalty_cost_of_a_smooth_rise_is_independent_of_the_grid(gt35v, n_flow):
    """Every line Pi = 2 - a x + b x^2 (x = q / q_end): top at zero flow, a minimum at x0 = a/(2b), a rise
    to the line end. The monotone penalty's cost per line tends to the integral of (dPi/dx / Pi)^2 over
    [x0, 1] on any grid (the sqrt(F - 1) factor); without it the cost fell as 1/(F - 1)."""
    from scipy.integrate import quad

    a, b = 0.2, 0.15
    g = physics.virtual_grid(gt35v, None, n_speeds=4, n_flow=n_flow)
    c0, c1 = (float(v) for v in g["choke"])

    def pr(s, q):
        x = q / (c0 + c1 * s)
        return 2.0 - a * x + b * x * x

    S, F = g["speeds"].shape[0], n_flow
    mono = _split(physics.pressure_ratio_penalties(pr, g), g)["mono"].reshape(S, F - 1)
    want, _ = quad(lambda x: ((-a + 2.0 * b * x) / (2.0 - a * x + b * x * x)) ** 2, a / (2.0 * b), 1.0)
    # measured 0.6 % and 0.07 % off the integral
    np.testing.assert_allclose(np.sum(mono**2, axis=1), want, rtol=0.02 if F < 50 else 0.005)


def test_penalties_positive_for_unphysical_maps(gt35v):
    g = physics.virtual_grid(gt35v, None)
    n_top = float(np.max(gt35v.line_speeds))
    # falling with speed (crossing), rising with flow (unstable everywhere), efficiency above 1
    pen = physics.penalty_residuals(lambda s, q: 3.0 - s / n_top + q, lambda s, q: 1.2 + 0.0 * q, g)
    S, F = g["speeds"].shape[0], g["frac"].shape[0]
    parts = _split(pen[: pen.shape[0] - S * F], g)
    assert parts["zero"][0] == pytest.approx(2.0 - float(g["speed_eps"]) / n_top, rel=1e-12)
    # every interval of every line rises and the maximum is the last point: the whole line is "left of the
    # top", so the unimodal rule (surge branch rising) holds and the stable-branch rule sees nothing
    assert np.all(parts["mono"] == 0.0)
    speeds, q = (np.asarray(x) for x in physics.grid_flows(g))
    p = 3.0 - speeds[:, None] / n_top + q
    p_next = 3.0 - speeds[1:, None] / n_top + q[:-1]
    gap = np.maximum(p[1:, :1] - p[:-1, :1], 0.0)  # 0 here: the zero-flow Pi falls with speed
    want = np.maximum(p[:-1] + physics.CROSS_MARGIN * gap - p_next, 0.0) / np.maximum(p[:-1], 1.0)
    np.testing.assert_allclose(parts["cross"].reshape(S - 1, F), want, rtol=1e-12)
    assert np.all(want > 0)
    np.testing.assert_allclose(np.asarray(pen[-S * F:]), 1.2 - (1 - physics.EFF_MARGIN), rtol=1e-12)
    # lines falling from zero flow to a dip at q = 0.125, then rising again: penalised right of the top (line
    # ends below 0.25, the top at zero flow) or, as a dip left of the top, by the unimodal rule
    pen2 = _split(physics.pressure_ratio_penalties(lambda s, q: 2.0 - 5.0 * q + 20.0 * q**2, g), g)
    S, F = g["speeds"].shape[0], g["frac"].shape[0]
    reach = np.asarray(g["line_end"]) > 0.15  # lines long enough to reach the rise after the dip
    assert reach.sum() >= 10
    assert np.all(pen2["mono"].reshape(S, F - 1).max(axis=1)[reach] > 0)


def test_penalty_gradient_matches_finite_differences(gt35v):
    g = physics.virtual_grid(gt35v, None, n_speeds=6, n_flow=8)

    def cost(x):
        pr = lambda s, q: 1.0 + x[0] * (s / 1e5) ** 2 - x[1] * q + x[2] * q**2 * (s / 1e5)  # noqa: E731
        eta = lambda s, q: x[3] + x[4] * q  # noqa: E731
        return 0.5 * jnp.sum(physics.penalty_residuals(pr, eta, g) ** 2)

    cost = jax.jit(cost)
    x = jnp.array([1.2, -0.8, -6.0, 0.995, 0.4])  # several penalties active (rising lines, eta > 1 - delta)
    grad = np.asarray(jax.grad(cost)(x))
    fd = np.array([(cost(x + 1e-6 * e) - cost(x - 1e-6 * e)) / 2e-6 for e in np.eye(5)])
    assert np.linalg.norm(grad) > 1e-3
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9)


def test_an_empty_valid_range_collapses_the_grid_line_to_zero_flow(gt35v):
    """The family's flow limit caps each grid line; a limit of 0 or below (no valid range: the head is below
    Pi = 1 already at zero flow) puts the whole line at q = 0 (it used to run to the nominal line end, far
    beyond the model's range); a non-finite limit leaves the nominal end."""
    g = physics.virtual_grid(gt35v, None, n_speeds=4, n_flow=5)
    speeds, end = np.asarray(g["speeds"]), np.asarray(g["line_end"])
    limits = jnp.asarray([0.0, -1.0, 0.5 * end[2], np.inf, np.nan])  # one per grid speed

    def limit(speed):
        return limits[jnp.argmin(jnp.abs(jnp.asarray(speeds) - speed))]

    _, q = physics.grid_flows(g, limit)
    q, frac = np.asarray(q), np.linspace(0.0, 1.0, 5)
    np.testing.assert_array_equal(q[:2], 0.0)
    np.testing.assert_allclose(q[2], 0.5 * end[2] * frac, rtol=1e-12)
    np.testing.assert_allclose(q[3:], end[3:, None] * frac[None, :], rtol=1e-12)


@pytest.mark.parametrize("family", ["canova", "mls"])
def test_physics_keeps_the_standstill_limit_where_low_lines_have_no_valid_range(family):
    """NASA HECC TD00 (lowest line at 75 % of the top speed): the Canova lines below ~14 % speed have a
    negative zero-flow head (no valid range). Before the empty-range rule of the grid, the penalised fits
    moved the Canova pole below zero flow at standstill and Pi(N_eps, 0) fell to the ratio floor 0.3 (item 1
    failed by 0.7); now item 1 holds and the pole stays right of zero flow."""
    m = jturbo.read_map(CANONICAL / "nasa_hecc_vaneless_transition_duct_TD00_12mil.csv")
    fit = jturbo.fit(m, family=family, physics_weight=physics.DEFAULT_WEIGHT)
    rows = {r["check"]: r for r in sanity_scores(fit, m)}
    assert rows["zero_flow_zero_speed"]["passed"], rows["zero_flow_zero_speed"]["message"]
    k3 = fit.params["flow"]["k3"] if family == "canova" else fit.params["flow"]["trend"]["canova"]["k3"]
    assert k3[0] > 0.0  # k3 at Ma = 0
    assert fit.converged


@pytest.fixture(scope="module")
def jk_plain(gt35v):
    return jturbo.fit(gt35v, family="jensen_kristensen")


def test_weight_zero_is_bit_identical(gt35v, jk_plain):
    again = jturbo.fit(gt35v, family="jensen_kristensen", physics_weight=0.0)
    for a, b in zip(jax.tree_util.tree_leaves(jk_plain.params), jax.tree_util.tree_leaves(again.params)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert physics.refine_with_physics(jk_plain, gt35v, 0.0) is jk_plain
    assert jk_plain.notes == again.notes


def test_polish_keeps_in_map_error_and_passes_sanity(gt35v, jk_plain):
    fit = jturbo.fit(gt35v, family="jensen_kristensen", physics_weight=physics.DEFAULT_WEIGHT)
    assert fit.converged and any(f"physics_weight = {physics.DEFAULT_WEIGHT:g}" in n for n in fit.notes)
    before = {r["output"]: r["rms_pct"] for r in in_map_metrics(jk_plain, gt35v)}
    after = {r["output"]: r["rms_pct"] for r in in_map_metrics(fit, gt35v)}
    for k in before:
        assert after[k] <= before[k] + 0.3, k
    rows = sanity_scores(fit, gt35v, speed_min=20000.0)
    assert not set(failed_checks(rows)) & set(ITEMS), failed_checks(rows)


@dataclass(frozen=True)
class _FlowOnly(AbstractCompressorFamily):
    """A Model-I-only family (flow = a (N/1e5) / Pi), to test the dispatch's refusal."""

    name: ClassVar[str] = "flow_only_test"
    directions: ClassVar[tuple[str, ...]] = ("I",)
    predicts_efficiency: ClassVar[bool] = False

    def init_params(self, m, scales):
        return {"flow": {"a": np.asarray(0.2)}, "eff": {}}

    def mass_flow(self, params, scales, speed, pressure_ratio):
        return params["flow"]["a"] * speed / 1e5 / pressure_ratio


def test_model_i_only_family_refuses_physics_weight(gt35v):
    fam = _FlowOnly()
    with pytest.raises(FamilyError, match="no Model II"):
        fam.fit(gt35v, "I", physics_weight=1.0)
    with pytest.raises(FamilyError, match="physics_weight"):
        fam.fit(gt35v, "I", physics_weight=-1.0)
    plain = fam.fit(gt35v, "I", physics_weight=0.0)
    assert plain.direction == "I" and np.isfinite(plain.params["flow"]["a"])


def test_physics_residual_concatenates_data_and_weighted_penalties(gt35v):
    g = physics.virtual_grid(gt35v, None, n_speeds=4, n_flow=5)

    def data_res(p, d):
        return p["a"] * d["x"] - d["y"]

    def pr_of(p):
        return lambda s, q: 1.0 + p["a"] * (s / 1e5) ** 2 - 3.0 * q  # noqa: E731

    res = physics.physics_residual(data_res, pr_of)
    p = {"a": jnp.asarray(0.7)}
    d = {"x": jnp.arange(3.0), "y": jnp.ones(3)}
    got = np.asarray(res(p, {"data": d, "grid": g, "weight": jnp.asarray(2.5)}))
    want = np.concatenate([np.asarray(data_res(p, d)), 2.5 * np.asarray(physics.penalty_residuals(pr_of(p), None, g))])
    np.testing.assert_array_equal(got, want)
    assert want[3] == pytest.approx(2.5 * 0.7 * (float(g["speed_eps"]) / 1e5) ** 2)  # Pi(N_eps, 0) - 1, weighted
