"""least_squares recovers known parameters of nonlinear models (synthetic data, known truth).

Acceptance (issue 3): noise-free data -> 1e-8 relative; noisy data -> within 3 standard errors.
Models: the rational model with a pole of spec 02 (2.40) psi = (k1 + k2 phi)/(k3 - phi) (data kept left of
the pole), an exponential decay and Michaelis-Menten. Residual functions live at module level so that
each (function, shapes) pair compiles once for the whole file.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.fitting import Positive, SolverOptions, least_squares
from jturbo.fitting.levenberg_marquardt import LMOptions, lm_solve


def rational(p, x):
    return (p["k1"] + p["k2"] * x) / (p["k3"] - x)


def decay(p, x):
    return p["a"] * jnp.exp(-p["k"] * x) + p["c"]


def michaelis_menten(p, x):
    return p["vmax"] * x / (p["km"] + x)


def res_rational(p, d):
    return rational(p, d[0]) - d[1]


def res_decay(p, d):
    return decay(p, d[0]) - d[1]


def res_mm(p, d):
    return michaelis_menten(p, d[0]) - d[1]


CASES = {
    # name: (residual, model, x, truth, start, noise sigma)
    "rational_pole": (res_rational, rational, np.linspace(0.0, 0.9, 40), {"k1": 0.5, "k2": -0.3, "k3": 1.2},
                      {"k1": 0.3, "k2": 0.0, "k3": 1.6}, 0.005),
    "exp_decay": (res_decay, decay, np.linspace(0.0, 4.0, 40), {"a": 2.0, "k": 1.3, "c": 0.5},
                  {"a": 1.0, "k": 0.5, "c": 0.0}, 0.01),
    "michaelis_menten": (res_mm, michaelis_menten, np.geomspace(0.05, 5.0, 40), {"vmax": 3.2, "km": 0.7},
                         {"vmax": 1.0, "km": 1.0}, 0.02),
}


def _data(name, noisy: bool, seed: int = 0):
    _, model, x, truth, _, sigma = CASES[name]
    y = np.asarray(model({k: jnp.asarray(v) for k, v in truth.items()}, jnp.asarray(x)))
    if noisy:
        y = y + sigma * np.random.default_rng(seed).standard_normal(x.size)
    return x, y


@pytest.mark.parametrize("name", list(CASES))
def test_noise_free_recovery_to_1e8_relative(name):
    res, _, _, truth, start, _ = CASES[name]
    r = least_squares(res, start, _data(name, noisy=False))
    assert r.converged, r.message
    assert r.termination in ("gtol", "rtol", "step")
    for k, v in truth.items():
        assert abs(float(r.params[k]) - v) <= 1e-8 * abs(v), (k, float(r.params[k]), v)
    assert r.cost < 1e-20
    assert r.n_params == len(truth) and r.n_residuals == 40 and r.dof == 40 - len(truth)


@pytest.mark.parametrize("name", list(CASES))
def test_noisy_recovery_within_three_standard_errors(name):
    res, _, _, truth, start, sigma = CASES[name]
    r = least_squares(res, start, _data(name, noisy=True, seed=1))
    assert r.converged, r.message
    assert r.timings["cache_hit"], "same residual and shapes as the noise-free test: no recompilation"
    # the fitted noise level is the true one (chi^2 with 37-38 dof: +/- 25 % is > 3 sigma)
    assert np.sqrt(r.sigma2) == pytest.approx(sigma, rel=0.25)
    for k, v in truth.items():
        se = float(r.param_std[k])
        assert 0 < se < 0.2 * abs(v)
        assert abs(float(r.params[k]) - v) <= 3 * se, (k, float(r.params[k]), v, se)


def test_pole_model_fit_stays_left_of_the_pole():
    r = least_squares(res_rational, CASES["rational_pole"][4], _data("rational_pole", noisy=True, seed=2))
    assert r.converged
    assert float(r.params["k3"]) > 0.9  # pole beyond the largest x: the physical branch (spec 02 §2.2)


def test_transform_and_free_mask_recover_the_rest():
    """k constrained positive (softplus), c held fixed at its true value: a and k recovered exactly."""
    x, y = _data("exp_decay", noisy=False)
    r = least_squares(res_decay, {"a": 1.0, "k": 0.5, "c": 0.5}, (x, y), transform={"k": Positive()}, free={"c": False})
    assert r.converged, r.message
    assert r.n_params == 2 and r.flat_names == ["a", "k"]
    assert float(r.params["c"]) == 0.5 and float(r.param_std["c"]) == 0.0
    assert float(r.params["a"]) == pytest.approx(2.0, rel=1e-8)
    assert float(r.params["k"]) == pytest.approx(1.3, rel=1e-8)
    assert r.covariance.shape == (2, 2)


def test_transformed_covariance_is_in_physical_units():
    """The covariance reported with a Positive transform equals the untransformed one (same optimum)."""
    x, y = _data("exp_decay", noisy=True, seed=3)
    plain = least_squares(res_decay, CASES["exp_decay"][4], (x, y))
    tr = least_squares(res_decay, CASES["exp_decay"][4], (x, y), transform={"k": Positive(), "a": Positive()})
    np.testing.assert_allclose(float(tr.params["k"]), float(plain.params["k"]), rtol=1e-7)
    np.testing.assert_allclose(tr.covariance, plain.covariance, rtol=1e-5)


def test_gauss_newton_recovers_noise_free_parameters():
    x, y = _data("exp_decay", noisy=False)
    r = least_squares(res_decay, CASES["exp_decay"][4], (x, y), options=SolverOptions(method="gauss_newton"))
    assert r.converged, r.message
    for k, v in CASES["exp_decay"][3].items():
        assert float(r.params[k]) == pytest.approx(v, rel=1e-8)


def test_qr_linear_solver_matches_cholesky():
    d = _data("rational_pole", noisy=True, seed=4)
    a = least_squares(res_rational, CASES["rational_pole"][4], d)
    b = least_squares(res_rational, CASES["rational_pole"][4], d,
                      options=SolverOptions(method_options={"linear_solver": "qr"}))
    assert b.converged
    for k in a.params:
        assert float(b.params[k]) == pytest.approx(float(a.params[k]), rel=1e-7)


def _flat_rational(z, d):
    x, y = d
    return (z[0] + z[1] * x) / (z[2] - x) - y


def test_pure_lm_solve_vmaps_and_fixed_budget_equals_while_loop():
    """lm_solve on flat vectors under jit(vmap): four different true parameter sets; the fixed
    iteration budget with convergence masks gives the same lanes as the while loop."""
    x = jnp.linspace(0.0, 0.9, 40)
    truths = np.array([[0.5, -0.3, 1.2], [0.2, 0.4, 1.5], [1.0, -0.8, 1.1], [0.7, 0.1, 2.0]])
    Y = jnp.asarray([(t[0] + t[1] * x) / (t[2] - x) for t in truths])
    x0 = jnp.array([0.3, 0.0, 1.6])

    def solve(opts):
        return jax.jit(jax.vmap(lambda y: lm_solve(_flat_rational, x0, (x, y), opts)))(Y)

    w = solve(LMOptions())
    f = solve(LMOptions(loop="fixed", budget=60))
    np.testing.assert_allclose(np.asarray(w.x), truths, rtol=1e-8)
    assert np.all(np.asarray(w.converged))
    np.testing.assert_array_equal(np.asarray(f.n_steps), np.asarray(w.n_steps))
    np.testing.assert_array_equal(np.asarray(f.termination_code), np.asarray(w.termination_code))
    np.testing.assert_allclose(np.asarray(f.x), np.asarray(w.x), rtol=1e-14)
