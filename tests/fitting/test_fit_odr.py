"""Orthogonal distance regression: unbiased where ordinary least squares is biased (errors in x).

Straight line y = m x + b with large input noise: OLS of y on x attenuates the slope by
var(x) / (var(x) + sx^2) (regression dilution); ODR with the right error scales is consistent. A
seeded ensemble of replicas shows the OLS bias and the ODR unbiasedness within tolerance.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.fitting import Positive, fit_batch, odr

M, B = 2.0, 1.0
SX, SY = 1.0, 0.3
N_PTS, N_REP = 80, 40


def line(p, x):
    return p["m"] * x + p["b"]


def res_line(p, d):
    return line(p, d[0]) - d[1]


def _replica(seed):
    rng = np.random.default_rng(seed)
    x_true = rng.uniform(0.0, 10.0, N_PTS)
    x = x_true + SX * rng.standard_normal(N_PTS)
    y = M * x_true + B + SY * rng.standard_normal(N_PTS)
    return x_true, x, y


@pytest.fixture(scope="module")
def ensemble():
    reps = [_replica(s) for s in range(N_REP)]
    fits = [odr(line, {"m": 1.0, "b": 0.0}, x, y, sx=SX, sy=SY) for _, x, y in reps]
    X = np.stack([r[1] for r in reps])
    Y = np.stack([r[2] for r in reps])
    ols = fit_batch(res_line, {"m": np.ones(N_REP), "b": np.zeros(N_REP)}, (X, Y))
    return reps, fits, ols


def test_odr_fits_converge_and_reuse_one_compilation(ensemble):
    _, fits, _ = ensemble
    assert all(f.converged for f in fits), [f.termination for f in fits if not f.converged]
    assert sum(not f.timings["cache_hit"] for f in fits) <= 1
    assert fits[0].method == "odr" and fits[0].dof == N_PTS - 2


def test_ols_is_biased_and_odr_is_not(ensemble):
    reps, fits, ols = ensemble
    m_odr = np.array([float(f.params["m"]) for f in fits])
    m_ols = np.asarray(ols.params["m"])
    se_odr = m_odr.std(ddof=1) / np.sqrt(N_REP)
    # expected attenuation of OLS: var(x_true) / (var(x_true) + sx^2), var(U(0, 10)) = 100/12
    atten = (100 / 12) / (100 / 12 + SX**2)
    assert np.mean(m_ols) == pytest.approx(M * atten, rel=0.02)
    assert np.mean(m_ols) < M * 0.93  # > 7 % biased low
    assert abs(np.mean(m_odr) - M) < max(3 * se_odr, 0.005 * M)  # unbiased within 0.5 % / 3 SE
    b_odr = np.array([float(f.params["b"]) for f in fits])
    assert abs(np.mean(b_odr) - B) < 3 * b_odr.std(ddof=1) / np.sqrt(N_REP) + 0.02


def test_odr_reported_std_matches_ensemble_spread(ensemble):
    _, fits, _ = ensemble
    m_odr = np.array([float(f.params["m"]) for f in fits])
    reported = np.mean([float(f.param_std["m"]) for f in fits])
    assert reported == pytest.approx(m_odr.std(ddof=1), rel=0.3)  # 40 replicas: spread known to ~11 %
    assert np.mean([f.sigma2 for f in fits]) == pytest.approx(1.0, rel=0.15)


def test_fitted_inputs_move_towards_the_truth(ensemble):
    reps, fits, _ = ensemble
    (x_true, x, _), f = reps[0], fits[0]
    x_fit = f.extra["x_fit"]
    assert x_fit.shape == x.shape
    np.testing.assert_allclose(f.extra["delta"], x_fit - x)
    assert np.sqrt(np.mean((x_fit - x_true) ** 2)) < 0.8 * np.sqrt(np.mean((x - x_true) ** 2))
    np.testing.assert_allclose(f.extra["y_fit"], float(f.params["m"]) * x_fit + float(f.params["b"]), rtol=1e-12)


def surface(p, x):
    """Two inputs, one output: y = a exp(-k x0) + c x1 (a steep curve in x0)."""
    return p["a"] * jnp.exp(-p["k"] * x[0]) + p["c"] * x[1]


def test_two_input_odr_noise_free_is_exact_and_per_axis_scales_broadcast():
    rng = np.random.default_rng(5)
    x = np.stack([rng.uniform(0, 3, 40), rng.uniform(-1, 1, 40)], axis=1)
    truth = {"a": 3.0, "k": 1.7, "c": -0.4}
    y = truth["a"] * np.exp(-truth["k"] * x[:, 0]) + truth["c"] * x[:, 1]
    f = odr(surface, {"a": 1.0, "k": 1.0, "c": 0.0}, x, y, sx=np.array([0.05, 0.02]), sy=0.01,
            transform={"k": Positive()})
    assert f.converged, f.message
    for k, v in truth.items():
        assert float(f.params[k]) == pytest.approx(v, rel=1e-8)
    assert f.extra["x_fit"].shape == (40, 2)
    np.testing.assert_allclose(f.extra["x_fit"], x, atol=1e-9)
