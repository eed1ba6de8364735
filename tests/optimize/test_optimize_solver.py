"""Acceptance 1 of issue 22: the SQP solver on problems with known solutions, a vmapped batch checked
against SciPy SLSQP, scaling invariance, finite-difference checks of the multipliers, failure reports."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import jax.numpy as jnp

from hs_problems import (
    CIRCLE_NU, CIRCLE_START, CIRCLE_X, HS35_F, HS35_LAMBDA, HS35_START, HS35_X, HS71_F, HS71_START, HS71_X,
    HS76_F, HS76_LAMBDA, HS76_START, HS76_X, HS76_Z_LO, central_gradient, circle_f, circle_h, hs35_f, hs35_g,
    hs71_f, hs71_g, hs71_h, hs71_truth, hs76_f, hs76_g,
)
import jax

from jturbo.optimize import Problem, SQPOptions, make_solver, reason_text, solve, solve_batch, trimmed_history

HS71 = Problem(hs71_f, hs71_g, hs71_h, lower=1.0, upper=5.0)


@pytest.fixture(scope="module")
def hs71():
    return solve(HS71, HS71_START)


def test_hs71_solution_multipliers_active_set(hs71):
    x, lam, nu, z1 = hs71_truth()
    assert np.allclose(x, HS71_X, atol=1e-8)  # the Newton truth reproduces the published digits
    r = hs71
    assert bool(r.converged), reason_text(r)
    assert float(r.kkt_residual) <= 1e-8
    np.testing.assert_allclose(np.asarray(r.solution), x, atol=1e-6)
    assert abs(float(r.objective) - HS71_F) < 1e-6
    np.testing.assert_allclose(np.asarray(r.multipliers_inequality), [lam], atol=1e-4)
    np.testing.assert_allclose(np.asarray(r.multipliers_equality), [nu], atol=1e-4)
    np.testing.assert_allclose(np.asarray(r.multipliers_lower), [z1, 0, 0, 0], atol=1e-4)
    np.testing.assert_allclose(np.asarray(r.multipliers_upper), 0.0, atol=1e-4)
    assert np.asarray(r.active_inequality).tolist() == [True]
    assert np.asarray(r.active_lower).tolist() == [True, False, False, False]
    assert not np.asarray(r.active_upper).any()
    h = trimmed_history(r)
    assert h["objective"].size == int(r.iterations) + 1 and np.all(np.isfinite(h["objective"]))
    assert h["kkt"][-1] == pytest.approx(float(r.kkt_residual))
    assert int(r.evaluations) >= int(r.iterations) + 1


def test_hs71_multipliers_satisfy_stationarity_by_finite_differences(hs71):
    """Independent of jax.grad: grad f + lambda grad g + nu grad h - z_lo + z_hi = 0 by central FD."""
    r = hs71
    x = np.asarray(r.solution)
    gf = central_gradient(lambda v: float(hs71_f(v)), x)
    gg = central_gradient(lambda v: np.asarray(hs71_g(jnp.asarray(v))), x)
    gh = central_gradient(lambda v: np.asarray(hs71_h(jnp.asarray(v))), x)
    res = (gf + gg.T @ np.asarray(r.multipliers_inequality) + gh.T @ np.asarray(r.multipliers_equality)
           - np.asarray(r.multipliers_lower) + np.asarray(r.multipliers_upper))
    assert np.max(np.abs(res)) < 1e-6


def test_hs35_pytree_controls_bounds_and_linear_inequality():
    prob = Problem(hs35_f, hs35_g, lower={"a": 0.0, "b": np.zeros(2)})
    r = solve(prob, HS35_START)
    assert bool(r.converged), reason_text(r)
    sol = np.array([float(r.solution["a"]), *np.asarray(r.solution["b"])])
    np.testing.assert_allclose(sol, HS35_X, atol=1e-6)
    assert abs(float(r.objective) - HS35_F) < 1e-6
    np.testing.assert_allclose(np.asarray(r.multipliers_inequality), [HS35_LAMBDA], atol=1e-4)
    assert np.asarray(r.active_inequality).tolist() == [True]
    assert not bool(r.active_lower["a"]) and not np.asarray(r.active_lower["b"]).any()
    assert float(r.multipliers_lower["a"]) == pytest.approx(0.0, abs=1e-4)
    # no upper bound given: never active, multiplier 0
    assert not np.asarray(r.active_upper["b"]).any() and np.all(np.asarray(r.multipliers_upper["b"]) == 0.0)


def test_hs76_active_and_inactive_inequalities_and_active_bound():
    r = solve(Problem(hs76_f, hs76_g, lower=0.0), HS76_START)
    assert bool(r.converged), reason_text(r)
    np.testing.assert_allclose(np.asarray(r.solution), HS76_X, atol=1e-6)
    assert abs(float(r.objective) - HS76_F) < 1e-6
    np.testing.assert_allclose(np.asarray(r.multipliers_inequality), HS76_LAMBDA, atol=1e-4)
    np.testing.assert_allclose(np.asarray(r.multipliers_lower), HS76_Z_LO, atol=1e-4)
    assert np.asarray(r.active_inequality).tolist() == [True, False, False]
    assert np.asarray(r.active_lower).tolist() == [False, False, True, False]


def test_nonlinear_equality_circle():
    r = solve(Problem(circle_f, equality=circle_h, lower=-5.0, upper=5.0), CIRCLE_START)
    assert bool(r.converged), reason_text(r)
    np.testing.assert_allclose(np.asarray(r.solution), CIRCLE_X, atol=1e-6)
    np.testing.assert_allclose(np.asarray(r.multipliers_equality), [CIRCLE_NU], atol=1e-4)
    assert np.asarray(r.multipliers_inequality).shape == (0,)
    assert not np.asarray(r.active_lower).any() and not np.asarray(r.active_upper).any()


def test_make_solver_is_a_pure_function_to_jit_and_vmap():
    """The kernel composes with the caller's own jax.jit(jax.vmap(...)); each lane converges on its own."""
    prob = Problem(circle_f, equality=circle_h, lower=-5.0, upper=5.0)
    run = jax.jit(jax.vmap(make_solver(prob, CIRCLE_START), in_axes=(0, None)))
    starts = np.array([[1.0, 0.5], [-2.0, 0.3], [0.2, -1.5]])
    r = run(starts, None)
    assert np.all(np.asarray(r.converged))
    np.testing.assert_allclose(np.asarray(r.solution), np.tile(CIRCLE_X, (3, 1)), atol=1e-6)
    assert len(set(np.asarray(r.iterations).tolist())) > 1  # lanes stop at their own iteration counts


def test_scaling_leaves_the_physical_answer_unchanged(hs71):
    """Scaled controls, objective and constraints (typical magnitudes): same solution, same physical
    multipliers (these are converted back from scaled units)."""
    scaled = Problem(hs71_f, hs71_g, hs71_h, lower=1.0, upper=5.0, control_scale=np.array([1.0, 5.0, 4.0, 1.5]),
                     objective_scale=17.0, inequality_scale=25.0, equality_scale=np.array([40.0]))
    r = solve(scaled, HS71_START)
    assert bool(r.converged), reason_text(r)
    np.testing.assert_allclose(np.asarray(r.solution), np.asarray(hs71.solution), atol=1e-6)
    np.testing.assert_allclose(np.asarray(r.multipliers_inequality), np.asarray(hs71.multipliers_inequality), atol=1e-4)
    np.testing.assert_allclose(np.asarray(r.multipliers_equality), np.asarray(hs71.multipliers_equality), atol=1e-4)
    np.testing.assert_allclose(np.asarray(r.multipliers_lower), np.asarray(hs71.multipliers_lower), atol=1e-4)


def _slsqp_hs71(x0, a, b):
    """SciPy SLSQP with hand-written gradients (independent of jax), tight tolerance."""
    def jac_f(x):
        return np.array([x[3] * (2 * x[0] + x[1] + x[2]), x[0] * x[3], x[0] * x[3] + 1.0, x[0] * (x[0] + x[1] + x[2])])

    res = minimize(
        lambda x: x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2], x0, jac=jac_f, method="SLSQP", bounds=[(1, 5)] * 4,
        constraints=[{"type": "ineq", "fun": lambda x: np.prod(x) - a, "jac": lambda x: np.prod(x) / x},
                     {"type": "eq", "fun": lambda x: np.sum(x**2) - b, "jac": lambda x: 2 * x}],
        options={"ftol": 1e-12, "maxiter": 500},
    )
    # at ftol 1e-12 SLSQP often stops with status 8 ("positive directional derivative") once no further
    # digit can be gained; accept that only at a feasible point
    assert res.status in (0, 8), res.message
    assert np.prod(res.x) >= a - 1e-8 and abs(np.sum(res.x**2) - b) <= 1e-8, res
    return res.x, res.fun


def test_batch_of_32_perturbed_hs71_in_one_vmapped_call_matches_slsqp():
    rng = np.random.default_rng(22)
    nb = 32
    params = np.stack([25.0 * (1 + 0.05 * rng.uniform(-1, 1, nb)), 40.0 * (1 + 0.05 * rng.uniform(-1, 1, nb))], axis=1)
    starts = np.clip(HS71_START + rng.normal(0, 0.3, (nb, 4)), 1.0, 5.0)
    r = solve_batch(HS71, starts, params)
    assert np.asarray(r.converged).shape == (nb,)
    assert np.all(np.asarray(r.converged)), reason_text(r)
    assert np.all(np.asarray(r.kkt_residual) <= 1e-8)
    for i in range(nb):
        x_ref, f_ref = _slsqp_hs71(starts[i], *params[i])
        np.testing.assert_allclose(np.asarray(r.solution)[i], x_ref, atol=1e-5, err_msg=f"instance {i}")
        assert abs(float(np.asarray(r.objective)[i]) - f_ref) <= 1e-7 * abs(f_ref), i
    # the constraints hold at each optimum
    assert np.all(np.asarray(r.inequality) <= 1e-8) and np.all(np.abs(np.asarray(r.equality)) <= 1e-8)


def test_infeasible_problem_is_reported_not_converged():
    """x <= -1 and x >= 1 cannot both hold: the solve stops, says it did not converge and why."""
    prob = Problem(lambda u, p: u[0] ** 2, lambda u, p: jnp.stack([u[0] + 1.0, 1.0 - u[0]]), lower=-3.0, upper=3.0)
    r = solve(prob, np.array([0.0]), options=SQPOptions(max_iter=30))
    assert not bool(r.converged)
    assert float(r.feasibility) >= 0.99  # at best one of the two is violated by 1
    assert reason_text(r).startswith("not converged")
    assert np.all(np.isfinite(np.asarray(r.solution)))
