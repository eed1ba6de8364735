"""Failure is explicit: non-finite residuals, singular Jacobians, non-convergence, bad input."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.errors import FitError, JturboError
from jturbo.fitting import FitInputError, SolverOptions, fit_batch, least_squares

X = np.linspace(0.0, 4.0, 30)
Y = 2.0 * np.exp(-1.3 * X) + 0.5
P0 = {"a": 1.0, "k": 0.5, "c": 0.0}


def res_decay(p, d):
    return p["a"] * jnp.exp(-p["k"] * d[0]) + p["c"] - d[1]


def res_unused_param(p, d):
    """'c' never enters the model: its Jacobian column is identically zero."""
    return p["a"] * jnp.exp(-p["k"] * d[0]) + 0.0 * p["c"] - d[1]


def res_log(p, d):
    """log of a negative argument for k > 1: NaN in a region of parameter space."""
    return p["a"] * jnp.log1p(-p["k"] * d[0] / 5.0) + p["c"] - d[1]


def test_nan_in_data_terminates_nonfinite():
    y = Y.copy()
    y[7] = np.nan
    r = least_squares(res_decay, P0, (X, y))
    assert r.termination == "nonfinite" and not r.converged
    assert r.n_steps == 0
    assert "NaN" in r.message
    with pytest.raises(FitError, match="nonfinite"):
        least_squares(res_decay, P0, (X, y), options=SolverOptions(throw=True))


def test_inf_residual_at_start_terminates_nonfinite():
    y = Y.copy()
    y[0] = np.inf
    r = least_squares(res_decay, P0, (X, y))
    assert r.termination == "nonfinite" and not r.converged
    with pytest.raises(FitError):
        r.raise_if_failed()


def test_masked_nan_point_is_ignored():
    """A weight of 0 removes a point, even a NaN one (padding/masking semantics)."""
    y = Y.copy()
    y[7] = np.nan
    w = np.ones_like(X)
    w[7] = 0.0
    r = least_squares(res_decay, P0, (X, y), weights=w)
    assert r.converged and r.n_residuals == 29 and r.dof == 26
    assert float(r.params["k"]) == pytest.approx(1.3, rel=1e-8)


def test_steps_into_nan_region_are_rejected_not_propagated():
    """Residual is NaN for k*x/5 >= 1; the solver must reject such trial steps and still converge."""
    truth = {"a": 1.5, "k": 0.9, "c": 0.2}
    y = truth["a"] * np.log1p(-truth["k"] * X / 5.0) + truth["c"]
    r = least_squares(res_log, {"a": 0.2, "k": 0.3, "c": 0.0}, (X, y))
    assert r.converged, r.message
    assert np.isfinite(r.cost)
    assert float(r.params["k"]) == pytest.approx(0.9, rel=1e-7)


def test_singular_jacobian_is_flagged_with_no_covariance():
    y = 2.0 * np.exp(-1.3 * X)  # the model has no offset
    r = least_squares(res_unused_param, P0, (X, y))
    assert r.termination == "singular" and not r.converged
    assert r.rank == 2 and r.n_params == 3
    assert r.covariance is None
    assert np.isnan(float(r.param_std["c"]))
    assert "c" in r.message and "rank 2 < 3" in r.message
    # the identifiable parameters are still fitted
    assert float(r.params["k"]) == pytest.approx(1.3, rel=1e-8)
    with pytest.raises(FitError, match="singular"):
        least_squares(res_unused_param, P0, (X, y), options=SolverOptions(throw=True))
    with pytest.raises(FitError, match="no covariance"):
        r.predict_std(lambda p: p["a"])
    # holding the unidentifiable parameter fixed cures it
    ok = least_squares(res_unused_param, P0, (X, y), free={"c": False})
    assert ok.converged and ok.covariance is not None


def test_iteration_cap_gives_not_converged():
    r = least_squares(res_decay, P0, (X, Y), options=SolverOptions(max_steps=2))
    assert not r.converged and r.termination == "max_steps" and r.n_steps == 2
    assert r.timings["cache_hit"] or r.timings["compile_s"] > 0
    with pytest.raises(FitError, match="max_steps"):
        least_squares(res_decay, P0, (X, Y), options=SolverOptions(max_steps=2, throw=True))
    # FitError is part of the package hierarchy
    assert issubclass(FitError, JturboError)


def test_batched_failures_are_per_lane():
    y = np.stack([Y, Y, Y])
    y[1, 3] = np.nan
    P = {k: np.full(3, v) for k, v in P0.items()}
    r = fit_batch(res_decay, P, (np.stack([X] * 3), y))
    assert list(r.converged) == [True, False, True]
    assert r.termination[1] == "nonfinite"
    assert r[1].termination == "nonfinite" and r[0].converged
    with pytest.raises(FitError, match="1 of 3 fits failed; first: lane 1"):
        r.raise_if_failed()


def test_bad_inputs_raise_specific_errors():
    with pytest.raises(FitInputError, match="method must be one of"):
        least_squares(res_decay, P0, (X, Y), options=SolverOptions(method="newton"))
    with pytest.raises(FitInputError, match="weights have shape"):
        least_squares(res_decay, P0, (X, Y), weights=np.ones(5))
    with pytest.raises(FitInputError, match="1-D array"):
        least_squares(lambda p, d: jnp.zeros((3, 2)) * p["a"], P0, None)
    with pytest.raises(FitInputError, match="max_steps"):
        least_squares(res_decay, P0, (X, Y), options=SolverOptions(max_steps=-1))
    with pytest.raises(FitInputError, match="rtol"):
        least_squares(res_decay, P0, (X, Y), options=SolverOptions(rtol=float("nan")))
    with pytest.raises(FitInputError, match="unknown option"):
        least_squares(res_decay, P0, (X, Y), options=SolverOptions(method_options={"dampnig": 1.0}))
    with pytest.raises(FitInputError, match="not finite"):
        least_squares(res_decay, {"a": np.nan, "k": 0.5, "c": 0.0}, (X, Y))
    with pytest.raises(FitInputError, match="weights must be finite"):
        least_squares(res_decay, P0, (X, Y), weights=np.full(30, np.inf))
