"""The lab's ranking rule on toy families with a known extrapolation error (issue 25).

Four families share one fit (the ``Quadratic`` least-squares fit of tests/lab/lab_families.py, exact on
the noise-free synthetic map) and differ only in how they predict away from it, each by a known factor
on the head ``Pi - 1``:

- ``exact_test``: the fitted model itself (exact everywhere);
- ``drift_test``: ``Pi - 1`` times ``1 + K d(N)``, ``d = max(0, N/N_top - 1) + max(0, 1 - N/N_bottom)``
  with ``N_bottom, N_top`` the lowest and highest *fitted* speed: exact inside the fitted speed range, a
  known error outside it (the worse extrapolator);
- ``in_map_bias_test``: ``Pi - 1`` times ``1 + D`` on the fitted speed lines only, exact on every other
  speed: the same extrapolation as ``exact_test``, a worse in-map error (the tie-breaker);
- ``nan_grid_test``: the exact model, NaN below 55 krpm (below the map, on the physics grid only): the
  best score, but a failed family.

Expected (spec 08, :func:`jturbo.lab.compare.ranking_table`): ``exact_test`` first, ``in_map_bias_test``
second (same score, ties broken by the in-map distance), ``drift_test`` third (larger score), and the
failed family last whatever its score; every extrapolation error of ``drift_test`` is the analytic one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
import pytest
from lab_families import M0, Quadratic, head, synthetic_map

from jturbo.compressor import scales as sc
from jturbo.compressor.base import CompressorFit
from jturbo.lab.compare import EXTRAPOLATION_PROTOCOLS, compare

K = 0.3  # drift_test: relative head error per unit of relative speed outside the fitted range
D = 0.05  # in_map_bias_test: relative head error on the fitted lines
NAN_BELOW = 55000.0  # nan_grid_test [rpm]: the map's lowest line is 60 krpm


@dataclass(frozen=True)
class Scaled(Quadratic):
    """The fitted ``Quadratic`` with ``Pi - 1`` scaled by ``factor(N)`` (exactly the fit where it is 1)."""

    batched_refit: ClassVar[bool] = False
    fitted_speeds: tuple = ()

    def factor(self, speed):
        return jnp.ones_like(speed)

    def fit_procedure(self, m, direction="II", **options):
        f = Quadratic().fit(m, direction, **options)
        speeds = tuple(float(s) for s in np.unique(np.asarray(m.speed, float)))
        return CompressorFit(type(self)(fitted_speeds=speeds), f.params, f.scales, f.direction, f.results)

    def pressure_ratio(self, params, scales, speed, mass_flow):
        base = super().pressure_ratio(params, scales, speed, mass_flow)
        g = self.factor(speed)
        return jnp.where(g != 1.0, 1.0 + g * (base - 1.0), base)

    def mass_flow(self, params, scales, speed, pressure_ratio):
        g = self.factor(speed)
        f = params["flow"]
        h = head(f, sc.mach(scales, speed))
        scaled = M0 * ((h - (pressure_ratio - 1.0) / g) / f["b"]) ** (1.0 / self.power)
        return jnp.where(g != 1.0, scaled, super().mass_flow(params, scales, speed, pressure_ratio))


@dataclass(frozen=True)
class Exact(Scaled):
    name: ClassVar[str] = "exact_test"


@dataclass(frozen=True)
class Drift(Scaled):
    name: ClassVar[str] = "drift_test"

    def factor(self, speed):
        lo, hi = min(self.fitted_speeds), max(self.fitted_speeds)
        return 1.0 + K * (jnp.maximum(0.0, speed / hi - 1.0) + jnp.maximum(0.0, 1.0 - speed / lo))


@dataclass(frozen=True)
class InMapBias(Scaled):
    name: ClassVar[str] = "in_map_bias_test"

    def factor(self, speed):
        on = jnp.zeros(jnp.shape(speed), bool)
        for s in self.fitted_speeds:
            on = on | (jnp.abs(speed - s) <= 1e-9 * s)
        return jnp.where(on, 1.0 + D, 1.0)


@dataclass(frozen=True)
class NanGrid(Scaled):
    name: ClassVar[str] = "nan_grid_test"

    def pressure_ratio(self, params, scales, speed, mass_flow):
        pr = super().pressure_ratio(params, scales, speed, mass_flow)
        return jnp.where(speed < NAN_BELOW, jnp.nan, pr)


@pytest.fixture(scope="module")
def synth():
    return synthetic_map()


@pytest.fixture(scope="module")
def ranked(synth):
    # listed worst-first: the order of the ranking comes from the rule, not from the list
    c = compare(synth, families=[NanGrid(), Drift(), InMapBias(), Exact()], bands=False, curves=False)
    return c, c.ranking()


def row(c, family, protocol, output):
    mt = c.metrics
    r = mt[(mt.family == family) & (mt.protocol == protocol) & (mt.output == output)]
    assert len(r) == 1, (family, protocol, output)
    return r.iloc[0]


def test_the_better_extrapolator_ranks_first_ties_by_in_map_failures_last(ranked):
    c, rk = ranked
    assert list(rk.family) == ["exact_test", "in_map_bias_test", "drift_test", "nan_grid_test"]
    assert list(rk.status) == ["ok", "ok", "ok", "FAILED"] and rk["rank"].tolist() == [1, 2, 3, 4]
    by = rk.set_index("family")
    # the tie: the same predictions on every line left out, bit for bit; the in-map distance decides
    assert by.score["exact_test"] == by.score["in_map_bias_test"]
    assert by["in_map dist"]["exact_test"] < 1e-3 < by["in_map dist"]["in_map_bias_test"]
    # the failed family has the best score (exact on the map) and still ranks last, saying why
    assert by.score["nan_grid_test"] == by.score["exact_test"] < by.score["drift_test"]
    assert "non_finite" in by.reason["nan_grid_test"] or "grid_finite" in by.reason["nan_grid_test"]
    # the score is the mean over the extrapolation protocols of the RMS orthogonal distance
    for fam in ("exact_test", "drift_test"):
        od = [row(c, fam, p, "orthogonal_distance").rms_pct for p in EXTRAPOLATION_PROTOCOLS]
        assert by.score[fam] == pytest.approx(np.mean(od), rel=1e-12)


def test_the_worse_extrapolator_is_worse_under_every_extrapolation_protocol(ranked):
    c, _ = ranked
    for p in EXTRAPOLATION_PROTOCOLS:
        exact, drift = row(c, "exact_test", p, "orthogonal_distance"), row(c, "drift_test", p, "orthogonal_distance")
        assert exact.status == drift.status == "ok"
        assert drift.rms_pct > 10 * exact.rms_pct + 0.1, p  # exact: the chord error of the sampled line only
    for fam in ("exact_test", "drift_test"):  # inside the fitted range both are the fit: exact
        assert row(c, fam, "in_map", "pressure_ratio").max_pct < 1e-8


def test_the_extrapolation_errors_are_the_analytic_ones(synth, ranked):
    """``drift_test``'s pressure-ratio error is ``100 K d (Pi - 1) / Pi`` at each judged point (d: how far
    the point's speed lies outside the speeds its fit saw); ``in_map_bias_test``'s in-map error is
    ``100 D (Pi - 1) / Pi``; both have none elsewhere."""
    c, _ = ranked
    speed, pr = np.asarray(synth.speed), np.asarray(synth.pressure_ratio)
    lines = np.unique(speed)  # 60, 80, 100, 120, 140 krpm

    def expected_rms(judged, d):
        e = 100.0 * K * d * (pr[judged] - 1.0) / pr[judged]
        return float(np.sqrt(np.mean(e**2)))

    low, low2, top = speed == lines[0], speed == lines[1], speed == lines[-1]
    d_low = np.where(low, 1 - lines[0] / lines[1], 0.0)  # fitted from 80 krpm up
    d_two = np.where(low, 1 - lines[0] / lines[2], np.where(low2, 1 - lines[1] / lines[2], 0.0))  # from 100
    d_top = np.where(top, lines[-1] / lines[-2] - 1, 0.0)  # fitted up to 120 krpm
    cases = {"drop_lowest": (low, d_low[low]), "drop_two_lowest": (low | low2, d_two[low | low2]),
             "drop_highest": (top, d_top[top]),
             # loso: only the folds of the end lines extrapolate; every other line is inside its fold's range
             "loso": (np.ones_like(low), np.where(low, d_low, 0.0) + d_top)}
    for p, (judged, d) in cases.items():
        r = row(c, "drift_test", p, "pressure_ratio")
        assert r.n == judged.sum()
        assert r.rms_pct == pytest.approx(expected_rms(judged, d), rel=1e-7), p
        assert row(c, "exact_test", p, "pressure_ratio").max_pct < 1e-8
        assert row(c, "in_map_bias_test", p, "pressure_ratio").max_pct < 1e-8  # off its fitted lines: exact
    bias = row(c, "in_map_bias_test", "in_map", "pressure_ratio")
    e = 100.0 * D * (pr - 1.0) / pr
    assert bias.rms_pct == pytest.approx(float(np.sqrt(np.mean(e**2))), rel=1e-7)
