"""Bad input to the solver raises OptimizeInputError naming what is wrong (nothing is compiled)."""

from __future__ import annotations

import numpy as np
import pytest

import jax.numpy as jnp

from jturbo.errors import JturboError
from jturbo.optimize import OptimizeInputError, Problem, solve, solve_batch


def f(u, p):
    return jnp.sum(u**2)


def g(u, p):
    return jnp.stack([1.0 - u[0]])


def test_lower_above_upper_names_the_component():
    prob = Problem(f, g, lower=np.array([0.0, 2.0]), upper=np.array([1.0, 1.0]))
    with pytest.raises(OptimizeInputError, match=r"infeasible bounds.*\[1\].*lower = 2\.0, upper = 1\.0"):
        solve(prob, np.array([0.5, 1.0]))


def test_start_dimension_mismatch():
    prob = Problem(f, g, lower=np.zeros(3), upper=np.ones(3))
    with pytest.raises(OptimizeInputError, match=r"lower: leaf 0 has shape \(3,\).*\(2,\)"):
        solve(prob, np.array([0.5, 0.5]))


def test_pytree_structure_mismatch():
    prob = Problem(lambda u, p: u["a"] ** 2, lower={"b": 0.0})
    with pytest.raises(OptimizeInputError, match="structure"):
        solve(prob, {"a": np.array(1.0)})


def test_start_outside_bounds():
    prob = Problem(f, g, lower=0.0, upper=2.0)
    with pytest.raises(OptimizeInputError, match=r"outside the bounds at u\[1\].*3\.0 not in \[0\.0, 2\.0\]"):
        solve(prob, np.array([1.0, 3.0]))


def test_non_finite_objective_at_start():
    prob = Problem(lambda u, p: jnp.sqrt(u[0] - 2.0), lower=0.0, upper=5.0)
    with pytest.raises(OptimizeInputError, match="objective is not finite at the start"):
        solve(prob, np.array([1.0]))


def test_non_finite_constraint_in_a_batch_names_the_instance():
    prob = Problem(f, lambda u, p: jnp.stack([jnp.log(u[0])]), lower=-1.0, upper=1.0)
    starts = np.array([[0.5, 0.0], [0.5, 0.0], [-0.5, 0.0]])
    with pytest.raises(OptimizeInputError, match="instance 2: inequality constraint row 0 is not finite"):
        solve_batch(prob, starts)


def test_bad_scales():
    with pytest.raises(OptimizeInputError, match="control_scale of u\\[0\\] is 0.0"):
        solve(Problem(f, g, control_scale=np.array([0.0, 1.0])), np.array([1.0, 1.0]))
    with pytest.raises(OptimizeInputError, match=r"inequality_scale has shape \(2,\).*1 such constraint"):
        solve(Problem(f, g, inequality_scale=np.array([1.0, 2.0])), np.array([1.0, 1.0]))


def test_errors_are_jturbo_errors():
    assert issubclass(OptimizeInputError, JturboError) and issubclass(OptimizeInputError, ValueError)
