"""First-order path (optax L-BFGS and Adam) fits a tiny MLP (an equinox Module as params pytree)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.fitting import SolverOptions, least_squares

X = np.linspace(-2.0, 2.0, 40)
Y = np.sin(1.5 * X)


def res_mlp(model, d):
    x, y = d
    return jax.vmap(model)(x) - y


@pytest.fixture(scope="module")
def mlp0():
    return eqx.nn.MLP("scalar", "scalar", width_size=8, depth=1, activation=jnp.tanh, key=jax.random.PRNGKey(0))


def _cost(model):
    r = np.asarray(res_mlp(model, (jnp.asarray(X), jnp.asarray(Y))))
    return 0.5 * float(r @ r)


def test_lbfgs_fits_a_tiny_mlp(mlp0):
    c0 = _cost(mlp0)
    r = least_squares(res_mlp, mlp0, (X, Y), options=SolverOptions(method="lbfgs", max_steps=600))
    assert r.method == "lbfgs" and r.n_params == 8 + 8 + 8 + 1
    assert isinstance(r.params, eqx.nn.MLP)
    assert r.cost == pytest.approx(_cost(r.params), rel=1e-10)  # params are the fitted network
    assert r.cost < 1e-4 * c0 and r.cost < 2e-4
    assert r.termination in ("gtol", "rtol", "max_steps")
    assert r.covariance is None  # not requested for first-order methods by default
    assert r.n_steps > 10


def test_adam_decreases_the_loss_and_says_why_it_stopped(mlp0):
    c0 = _cost(mlp0)
    r = least_squares(res_mlp, mlp0, (X, Y), options=SolverOptions(
        method="adam", max_steps=1500, method_options={"learning_rate": 2e-2}))
    assert r.cost < 1e-2 * c0
    assert r.termination == "max_steps" and not r.converged and r.n_steps == 1500
    assert "iteration cap" in r.message
