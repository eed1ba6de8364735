"""Sanity scores of Model I fits (flow from pressure ratio), issue 19: every family gets sanity rows.

An analytic Model I toy (closed form, hand values) passes every check; each defect switched on fails its
own check (a fold, crossing lines, reverse flow, unbounded flow, flow at standstill, a falling choke flow).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit
from jturbo.compressor.scales import Scales
from jturbo.lab.judge import FOLD_TOL
from jturbo.lab.sanity import CHECKS_I, DEGENERACY_CHECKS, RATIO_OVERSHOOT, line_tops, sanity_scores
from jturbo.maps import CompressorMap, MapMeta

N_TOP = 1.2e5
Q_C = 0.3
H = 2.0
SCALES = Scales(T_ref_K=298.0, p_ref_Pa=1e5, radius_m=0.038, rpm_per_unit=1.0)
GOOD = {"fold": 0.0, "cross": 0.0, "neg": 0.0, "big": 0.0, "offset": 0.0}


@dataclass(frozen=True)
class ToyI(AbstractCompressorFamily):
    """m = Q_C nu sqrt(max(1 - (Pi - 1) / (H nu^2), 0)) + defects, nu = N / N_TOP (Model I only).

    fold: + fold Q_C nu y^2 with y = (Pi - 1)/(H nu^2) (flow rises again with Pi: the line turns back);
    cross: - cross Q_C nu^3 (a higher speed passes less flow; the choke flow falls with speed);
    neg: - neg Q_C (reverse flow below the line top); big: x (1 + big) (flow beyond the bound);
    offset: + offset Q_C (flow at standstill)."""

    name: ClassVar[str] = "toy_model_i"
    directions: ClassVar[tuple[str, ...]] = ("I",)
    predicts_efficiency: ClassVar[bool] = False

    def init_params(self, m, scales):
        return {"flow": dict(GOOD), "eff": {}}

    def mass_flow(self, params, scales, speed, pressure_ratio):
        p = params["flow"]
        nu = speed / N_TOP
        y = (pressure_ratio - 1.0) / (H * nu**2)
        base = Q_C * nu * jnp.sqrt(jnp.maximum(1.0 - y, 0.0))
        return ((base + p["fold"] * Q_C * nu * y**2 - p["cross"] * Q_C * nu**3 - p["neg"] * Q_C)
                * (1.0 + p["big"]) + p["offset"] * Q_C)


SPEEDS = np.linspace(4e4, N_TOP, 5)


@pytest.fixture(scope="module")
def toy_map():
    """Points of the physical toy on 5 lines: Pi from 10 % to 80 % of each line's head (top at 80 %)."""
    s = np.repeat(SPEEDS, 5)
    nu = s / N_TOP
    frac = np.tile(np.linspace(0.1, 0.8, 5), 5)
    pr = 1.0 + frac * H * nu**2
    q = Q_C * nu * np.sqrt(1.0 - frac)
    return CompressorMap(speed=s, mass_flow=q, pressure_ratio=pr, meta=MapMeta(kind="compressor"))


def fit_of(**defects):
    params = {"flow": {k: jnp.asarray(float(v)) for k, v in {**GOOD, **defects}.items()}, "eff": {}}
    return CompressorFit(ToyI(), params, SCALES, "I")


def rows_of(fit, m):
    return {r["check"]: r for r in sanity_scores(fit, m)}


def test_a_model_i_fit_gets_every_model_i_check_and_the_physical_toy_passes(toy_map):
    rows = sanity_scores(fit_of(), toy_map)
    assert [r["check"] for r in rows] == [c for c in CHECKS_I if c != "efficiency_out_of_range"]
    failed = [r["check"] for r in rows if r["passed"] is False]
    assert not failed, [(r["check"], r["message"]) for r in rows if r["passed"] is False]
    r = {x["check"]: x for x in rows}
    q_max = float(np.max(toy_map.mass_flow))
    # grid speeds 10 % of 40 krpm .. 120 krpm; N_eps = 0.1 x 4000 rpm: m(N_eps, 1) = Q_C N_eps / N_TOP
    assert r["zero_flow_zero_speed"]["value"] == pytest.approx(Q_C * 400.0 / N_TOP / q_max, rel=1e-9)
    # largest grid flow: Pi = 1 on the top line, Q_C; the largest mapped: the top line at 10 % of its head
    assert r["flow_bounded"]["value"] == pytest.approx(1.0 / np.sqrt(0.9), rel=1e-9)
    assert r["choke_flow_monotone"]["value"] == 0.0 and r["line_fold"]["value"] == 0.0


def test_line_tops_follow_the_map_and_the_euler_head_below_it(toy_map):
    tops = line_tops(toy_map, [2e4, 4e4, 1.2e5, 1.3e5])
    top_low = 1.0 + 0.8 * H * (4e4 / N_TOP) ** 2
    # below the lowest line: 1 + (Pi_top,low - 1) (N / N_low)^2; at and above the top line its own top
    assert tops[0] == pytest.approx(1.0 + (top_low - 1.0) * 0.25, rel=1e-6)
    assert tops[1] == pytest.approx(top_low, rel=1e-6)
    assert tops[2] == pytest.approx(1.0 + 0.8 * H, rel=1e-6) and tops[3] == pytest.approx(tops[2])


@pytest.mark.parametrize("defect, value, check", [
    ("fold", 1.0, "line_fold"),
    ("cross", 1.0, "speed_line_crossings"),
    ("cross", 1.0, "choke_flow_monotone"),
    ("neg", 0.5, "flow_bounded"),
    ("big", 1.0, "flow_bounded"),
    ("offset", 0.1, "zero_flow_zero_speed"),
])
def test_each_model_i_defect_fails_its_check(toy_map, defect, value, check):
    rows = rows_of(fit_of(**{defect: value}), toy_map)
    assert rows[check]["passed"] is False, rows[check]
    assert rows["non_finite"]["passed"]


def test_the_fold_check_measures_the_rise_above_the_running_minimum(toy_map):
    """fold = 1: on each line m(y) = Q_C nu (sqrt(1 - y) + y^2), y in [0, 1.3 x 0.8] of the head, rises
    after its minimum; the rise on the top line (nu = 1) is Q_C (m(1.04) - min m) > 1 % of the mapped flow."""
    r = rows_of(fit_of(fold=1.0), toy_map)["line_fold"]
    assert r["value"] > 0 and "fold back" in r["message"]
    y = np.linspace(0.0, RATIO_OVERSHOOT * 0.8, 2001)
    m = np.sqrt(np.maximum(1.0 - y, 0.0)) + y**2
    rise = Q_C * (m[-1] - m.min())
    assert rise > FOLD_TOL * float(np.max(toy_map.mass_flow))
    # a tiny fold (invisible, below the 1 % tolerance) is not a fold
    assert rows_of(fit_of(fold=1e-4), toy_map)["line_fold"]["passed"] is True


def test_fold_and_bounds_are_degeneracy_checks():
    assert {"line_fold", "flow_bounded", "pressure_ratio_bounded"} == set(DEGENERACY_CHECKS)
