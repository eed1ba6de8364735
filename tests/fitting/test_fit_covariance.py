"""Covariance s^2 (J^T J)^-1 and the delta method against a Monte Carlo estimate; batch == single;
FitResult as plain data. One batched solve of 400 noisy replicas is shared by the whole module."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.fitting import delta_method, fit_batch, least_squares

X = np.linspace(0.0, 4.0, 30)
TRUTH = {"a": 2.0, "k": 1.3, "c": 0.5}
SIGMA = 0.02
N_REP = 400
P0 = {"a": 1.0, "k": 0.5, "c": 0.0}


def decay(p, x):
    return p["a"] * jnp.exp(-p["k"] * x) + p["c"]


def res_decay(p, d):
    return decay(p, d[0]) - d[1]


def predict_at_5(p):
    """Extrapolated prediction (beyond the data range)."""
    return decay(p, jnp.array([5.0, 6.0]))


@pytest.fixture(scope="module")
def replicas():
    rng = np.random.default_rng(2024)
    y_true = np.asarray(decay({k: jnp.asarray(v) for k, v in TRUTH.items()}, jnp.asarray(X)))
    Y = y_true + SIGMA * rng.standard_normal((N_REP, X.size))
    Xb = np.broadcast_to(X, Y.shape)
    P0b = {k: np.full(N_REP, v) for k, v in P0.items()}
    result = fit_batch(res_decay, P0b, (Xb, Y))
    return Y, result


def _params_matrix(result):
    return np.stack([np.asarray(result.params[k]) for k in ("a", "c", "k")], axis=-1)  # flat order a, c, k


def test_all_replicas_converge_in_one_batch(replicas):
    _, r = replicas
    assert r.batch_shape == (N_REP,) and len(r) == N_REP
    assert r.all_converged, set(r.termination)
    assert r.flat_names == ["a", "c", "k"]
    assert r.covariance.shape == (N_REP, 3, 3)


def test_covariance_matches_monte_carlo_within_20_percent(replicas):
    _, r = replicas
    P = _params_matrix(r)
    mc = np.cov(P, rowvar=False)
    reported = np.mean(r.covariance, axis=0)
    # independent analytic reference: sigma^2 (J^T J)^-1 at the truth with the true sigma
    J = jax.jacfwd(lambda v: decay({"a": v[0], "c": v[1], "k": v[2]}, jnp.asarray(X)))(
        jnp.array([TRUTH["a"], TRUTH["c"], TRUTH["k"]]))
    analytic = SIGMA**2 * np.linalg.inv(np.asarray(J.T @ J))
    for ref in (reported, analytic):
        np.testing.assert_allclose(np.sqrt(np.diag(ref)), np.sqrt(np.diag(mc)), rtol=0.20)
        corr = lambda c: c / np.sqrt(np.outer(np.diag(c), np.diag(c)))  # noqa: E731
        np.testing.assert_allclose(corr(ref), corr(mc), atol=0.1)
    # the reported one is a good estimate of the analytic one (it uses the fitted s^2)
    np.testing.assert_allclose(np.sqrt(np.diag(reported)), np.sqrt(np.diag(analytic)), rtol=0.05)
    # param_std is the sqrt of the covariance diagonal
    np.testing.assert_allclose(np.asarray(r.param_std["k"]), np.sqrt(r.covariance[:, 2, 2]), rtol=1e-12)


def test_delta_method_prediction_std_matches_monte_carlo(replicas):
    _, r = replicas
    preds = np.asarray(jax.jit(jax.vmap(predict_at_5))({k: np.asarray(r.params[k]) for k in TRUTH}))
    mc_std = preds.std(axis=0, ddof=1)
    one = r[0]
    std = one.predict_std(predict_at_5)
    assert std.shape == (2,)
    np.testing.assert_allclose(std, mc_std, rtol=0.20)
    np.testing.assert_allclose(delta_method(predict_at_5, one), std, rtol=1e-12)
    # scalar-valued function: std of a parameter is its param_std
    assert float(one.predict_std(lambda p: p["k"])) == pytest.approx(float(one.param_std["k"]), rel=1e-10)


def test_batched_results_equal_per_problem_results(replicas):
    Y, r = replicas
    for i in (0, 1, 7):
        single = least_squares(res_decay, P0, (X, Y[i]))
        lane = r[i]
        for k in TRUTH:
            assert float(lane.params[k]) == pytest.approx(float(single.params[k]), rel=1e-10, abs=1e-13)
        assert lane.cost == pytest.approx(single.cost, rel=1e-10)
        assert lane.n_steps == single.n_steps and lane.termination == single.termination
        np.testing.assert_allclose(lane.covariance, single.covariance, rtol=1e-7)


def test_result_is_plain_serialisable_data(replicas):
    _, r = replicas
    one = r[-1]
    assert one.batch_shape == () and one.timings["batch_index"] == N_REP - 1
    d = json.loads(one.to_json())
    assert d["converged"] is True and d["termination"] == one.termination
    assert set(d["params"]) == {"a", "c", "k"}
    assert d["params"]["k"] == pytest.approx(float(one.params["k"]))
    assert np.asarray(d["covariance"]).shape == (3, 3)
    assert len(d["residuals"]) == X.size
    text = str(one)
    assert "converged" in text and "k " in text and "+/-" in text
    # batched JSON: one list entry per lane
    db = json.loads(r.to_json())
    assert len(db["cost"]) == N_REP and len(db["termination"]) == N_REP
    assert "400 converged" in str(r)
    with pytest.raises(IndexError):
        r[N_REP]
    with pytest.raises(TypeError):
        one[0]
