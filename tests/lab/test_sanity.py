"""Sanity scores (spec 08 §8.3) on analytic toy models: a physical one passes every check, and each
deliberately broken one (crossing, NaN, kink, wiggle, efficiency > 1, Pi(0, 0) != 1, falling choke flow)
fails its own check."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit
from jturbo.compressor.scales import Scales
from jturbo.lab.protocols import physics_grid
from jturbo.lab.sanity import CHECKS_II, SanityWarning, THRESHOLDS, all_passed, failed_checks, sanity_scores
from jturbo.maps import CompressorMap, MapMeta, TurbineMap

N_TOP = 1.3e5
Q_C = 0.3
SCALES = Scales(T_ref_K=298.0, p_ref_Pa=1e5, radius_m=0.038, rpm_per_unit=1.0)
#: every defect off: the physical toy
GOOD = {"cross": 0.0, "kink": 0.0, "wiggle": 0.0, "nan": 0.0, "eff_high": 0.0, "zero_offset": 0.0,
        "choke_slope": 0.5}


@dataclass(frozen=True)
class Toy(AbstractCompressorFamily):
    """Pi = 1 + nu^2 (1 - x^2) + defects, x = q / q_ch(N), nu = N / N_top, q_ch = Q_C (1 + s (nu - 1)).

    The defects are parameters (one compiled prediction serves every toy):
    cross: - cross nu^3 x (a higher speed line falls below a lower one at large flow);
    kink: - kink nu^2 |x - 0.5| (slope jump at x = 0.5); wiggle: + wiggle nu^2 sin(6 pi x) (a rise right
    of the top); nan: sqrt(x - 0.5) where switched on; zero_offset: a constant added to Pi (Pi(0, 0) != 1);
    eff_high: efficiency raised above 1 at low flow; choke_slope s < 0: choke flow falling with speed.
    """

    name: ClassVar[str] = "toy"
    directions: ClassVar[tuple[str, ...]] = ("II",)

    def init_params(self, m, scales):
        return {"flow": dict(GOOD), "eff": {}}

    def _x(self, p, speed, q):
        nu = speed / N_TOP
        q_ch = Q_C * (1.0 + p["choke_slope"] * (nu - 1.0))
        return nu, q / q_ch

    def pressure_ratio(self, params, scales, speed, mass_flow):
        p = params["flow"]
        nu, x = self._x(p, speed, mass_flow)
        pi = 1.0 + p["zero_offset"] + nu**2 * (1.0 - x**2) - p["cross"] * nu**3 * x
        pi = pi - p["kink"] * nu**2 * jnp.abs(x - 0.5) + p["wiggle"] * nu**2 * jnp.sin(6.0 * jnp.pi * x)
        return jnp.where(p["nan"] > 0, pi + jnp.sqrt(x - 0.5), pi)

    def efficiency(self, params, scales, speed, mass_flow):
        p = params["flow"]
        nu, x = self._x(p, speed, mass_flow)
        return 0.4 + 0.4 * nu * (1.0 - x**2) + p["eff_high"] * (1.0 - x)

    def flow_limits(self, params, scales, speed):
        p = params["flow"]
        nu = speed / N_TOP
        return jnp.zeros_like(speed), Q_C * (1.0 + p["choke_slope"] * (nu - 1.0)) + 0.0 * speed


@dataclass(frozen=True)
class ModelIOnly(Toy):
    name: ClassVar[str] = "toy_model_i"
    directions: ClassVar[tuple[str, ...]] = ("I",)


@pytest.fixture(scope="module")
def toy_map():
    speeds = np.repeat(np.linspace(5e4, N_TOP, 5), 4)
    flows = np.tile(np.linspace(0.05, 0.25, 4), 5)
    return CompressorMap(speed=speeds, mass_flow=flows, pressure_ratio=1.0 + 2.0 * (speeds / N_TOP) ** 2,
                         meta=MapMeta(kind="compressor"))


def toy_fit(**defects):
    params = {"flow": {k: jnp.asarray(float(v)) for k, v in {**GOOD, **defects}.items()}, "eff": {}}
    return CompressorFit(Toy(), params, SCALES, "II")


def rows_of(fit, m, **kw):
    return {r["check"]: r for r in sanity_scores(fit, m, **kw)}


def test_physical_toy_passes_every_check(toy_map):
    rows = sanity_scores(toy_fit(), toy_map)
    assert [r["check"] for r in rows] == list(CHECKS_II)
    assert all_passed(rows) and not failed_checks(rows), rows
    r = {x["check"]: x for x in rows}
    # Pi(0, N) - 1 = (N / N_top)^2 at N_eps = 0.1 x 10 % of the lowest mapped speed
    assert r["zero_flow_zero_speed"]["value"] == pytest.approx((0.1 * 0.1 * 5e4 / N_TOP) ** 2, rel=1e-9)
    assert r["speed_line_crossings"]["value"] == 0 and r["non_finite"]["value"] == 0
    assert r["choke_flow_monotone"]["value"] == 0.0
    # largest grid Pi = 2 at zero flow on the top line, largest "mapped" Pi = 3
    assert r["pressure_ratio_bounded"]["value"] == pytest.approx(2.0 / 3.0, rel=1e-12)
    assert set(r["c1_slope_jump"]) == {"check", "value", "passed", "threshold", "message"}


@pytest.mark.parametrize("defect, value, check", [
    ("cross", 1.5, "speed_line_crossings"),
    ("kink", 0.5, "c1_slope_jump"),
    ("wiggle", 0.05, "stable_branch_monotone"),
    ("eff_high", 0.5, "efficiency_out_of_range"),
    ("zero_offset", 0.05, "zero_flow_zero_speed"),
    ("choke_slope", -0.3, "choke_flow_monotone"),
])
def test_each_defect_fails_its_check(toy_map, defect, value, check):
    rows = rows_of(toy_fit(**{defect: value}), toy_map)
    assert rows[check]["passed"] is False, rows[check]
    assert rows[check]["value"] > THRESHOLDS[check] or check == "c1_slope_jump"
    assert rows["non_finite"]["passed"]


def test_crossing_count_and_wiggle_fraction(toy_map):
    r = rows_of(toy_fit(cross=1.5), toy_map)
    assert r["speed_line_crossings"]["value"] >= 1 and "higher speed below lower speed" in r["speed_line_crossings"]["message"]
    w = rows_of(toy_fit(wiggle=0.05), toy_map)
    assert 0.0 < w["stable_branch_monotone"]["value"] <= 1.0


def test_nan_model_fails_loudly(toy_map):
    with pytest.warns(SanityWarning, match="non-finite"):
        rows = rows_of(toy_fit(nan=1.0), toy_map)
    assert rows["non_finite"]["passed"] is False and rows["non_finite"]["value"] > 0
    assert "pressure_ratio at speed" in rows["non_finite"]["message"]
    assert not all_passed(list(rows.values()))


def test_lab_grid_and_speed_min(toy_map):
    grid = physics_grid(toy_map)
    rows = sanity_scores(toy_fit(), toy_map, grid)
    assert all_passed(rows)
    r = rows_of(toy_fit(), toy_map, speed_min=2e4)
    assert "Pi(0, 2000)" in r["zero_flow_zero_speed"]["message"]


def test_not_applicable_cases(toy_map):
    turbine = TurbineMap(speed=[1.0, 1.0], mass_flow=[0.1, 0.2], expansion_ratio=[1.5, 2.0],
                         meta=MapMeta(kind="turbine"))
    assert sanity_scores(toy_fit(), turbine) == []


def test_fit_without_efficiency_data_gets_no_efficiency_check(toy_map):
    """A family that predicts efficiency, fitted to a map without efficiency data: the fit has no efficiency
    model, so the efficiency check is left out (not an error)."""
    fit = toy_fit()
    fit.efficiency_fitted = False
    rows = rows_of(fit, toy_map)
    assert "efficiency_out_of_range" not in rows
    assert rows["stable_branch_monotone"]["passed"] and rows["speed_line_crossings"]["passed"]
    assert "efficiency_out_of_range" in rows_of(toy_fit(), toy_map)


def test_checks_name_the_spec_items_they_measure():
    from jturbo.lab.sanity import SPEC_ITEM, checks_for_items

    from jturbo.lab.sanity import CHECKS_I

    assert set(SPEC_ITEM) == set(THRESHOLDS) == set(CHECKS_I) | set(CHECKS_II)  # every check names its §2.8 item
    assert checks_for_items(3) == ("choke_flow_monotone",)
    assert checks_for_items(1, 2, 4, 5, 6) == tuple(c for c in CHECKS_II if c != "choke_flow_monotone")
    assert checks_for_items(2, direction="I") == ("stable_branch_monotone", "line_fold")
    assert checks_for_items(7) == ()  # item 7 (restriction below Pi = 1) has no check yet
