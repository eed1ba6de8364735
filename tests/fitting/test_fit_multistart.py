"""Multistart: deterministic starts from a seed, solved as one vmapped batch; best + spread."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.fitting import Positive, multistart
from jturbo.fitting.multistart import make_starts
from jturbo.fitting.problem import build_param_space

X = np.linspace(0.0, 10.0, 60)
TRUTH = {"amp": 2.0, "mu": 7.0, "width": 0.5}
SIGMA = 0.01
Y = TRUTH["amp"] * np.exp(-0.5 * ((X - TRUTH["mu"]) / TRUTH["width"]) ** 2)
Y = Y + SIGMA * np.random.default_rng(11).standard_normal(X.size)
P0 = {"amp": 0.5, "mu": 3.0, "width": 0.3}  # narrow peak far from the data's: LM alone is trapped
BOUNDS = ({"amp": 0.5, "mu": 0.0, "width": 0.2}, {"amp": 3.0, "mu": 10.0, "width": 2.0})


def res_gauss(p, d):
    x, y = d
    return p["amp"] * jnp.exp(-0.5 * ((x - p["mu"]) / p["width"]) ** 2) - y


@pytest.fixture(scope="module")
def run():
    return multistart(res_gauss, P0, (X, Y), n_starts=24, seed=3, bounds=BOUNDS)


def test_single_start_is_trapped_and_multistart_finds_the_peak(run):
    best, summary = run
    # start 0 is params0 itself: it does not find the peak
    assert summary.costs[0] > 100 * best.cost
    assert best.converged
    assert np.sqrt(best.sigma2) == pytest.approx(SIGMA, rel=0.3)
    for k, v in TRUTH.items():
        assert abs(float(best.params[k]) - v) <= 3 * float(best.param_std[k])
    assert 0.0 < summary.success_fraction < 1.0
    assert summary.best_index == int(np.argmin(np.where(summary.converged, summary.costs, np.inf)))
    assert summary.spread["min"] == pytest.approx(best.cost)
    assert summary.spread["max"] > summary.spread["min"]
    assert best.extra["multistart"]["n_starts"] == 24
    assert summary.batch.batch_shape == (24,)
    assert "24 starts" in str(summary)


def test_same_seed_is_deterministic_and_reuses_the_compiled_batch(run):
    _, s1 = run
    _, s2 = multistart(res_gauss, P0, (X, Y), n_starts=24, seed=3, bounds=BOUNDS)
    np.testing.assert_array_equal(s2.costs, s1.costs)
    assert s2.batch.timings["cache_hit"]
    _, s3 = multistart(res_gauss, P0, (X, Y), n_starts=24, seed=4, bounds=BOUNDS)
    assert not np.array_equal(s3.costs, s1.costs)


def test_perturbation_starts_respect_transforms_and_are_seeded():
    params = {"a": 1.0, "b": np.array([0.5, 2.0]), "c": 0.0}
    space = build_param_space(params, transform={"b": Positive()}, free={"c": False})
    p0 = np.asarray(space.flatten(params))
    s1 = make_starts(space, p0, 50, seed=1, scale=0.5, bounds=None)
    s2 = make_starts(space, p0, 50, seed=1, scale=0.5, bounds=None)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(s1[0], p0)
    assert np.all(s1[:, 1:3] > 0)  # Positive elements stay positive
    assert np.all(s1[:, 3] == 0.0)  # fixed element untouched
    # multiplicative log-normal spread for the positive elements, relative for the identity one
    assert np.std(np.log(s1[1:, 1] / 0.5)) == pytest.approx(0.5, rel=0.3)
    assert np.std(s1[1:, 0]) == pytest.approx(0.5, rel=0.3)
