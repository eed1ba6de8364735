"""``SolverOptions`` (issue 28): one frozen, hashable value for the solver settings of every fitting entry point.

Checked against independent truth: the straight line y = 2 x + 1 (exact parameters), the same fit through the
deprecated keywords (bit-identical result, a DeprecationWarning naming the replacement) and the tolerance/step
semantics (max_steps=0 leaves the start untouched and reports "not converged").
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.errors import FitError, FitInputError
from jturbo.fitting import SolverOptions, fit_batch, least_squares, odr
from jturbo.fitting.options import DEFAULTS, resolve_options

X = np.linspace(0.0, 1.0, 12)
Y = 2.0 * X + 1.0
P0 = {"a": 0.0, "b": 0.0}


def line_residual(p, d):
    return p["a"] * d[0] + p["b"] - d[1]


def line_model(p, x):
    return p["a"] * x + p["b"]


def test_value_semantics_hashable_and_static_under_jit():
    a = SolverOptions(max_steps=30, method_options={"loop": "fixed", "budget": 5})
    b = SolverOptions(max_steps=30, method_options=(("budget", 5), ("loop", "fixed")))
    assert a == b and hash(a) == hash(b) and a.method_options == (("budget", 5), ("loop", "fixed"))
    assert a != SolverOptions(max_steps=31)
    traces = []

    def scaled(x, opts):
        traces.append(opts)
        return x * opts.max_steps

    f = jax.jit(scaled, static_argnums=1)
    assert float(f(jnp.asarray(2.0), a)) == 60.0
    assert float(f(jnp.asarray(3.0), b)) == 90.0  # equal options: the compiled program is reused
    assert float(f(jnp.asarray(1.0), SolverOptions(max_steps=4))) == 4.0
    assert len(traces) == 2
    with pytest.raises(Exception):
        a.max_steps = 3  # frozen


def test_resolved_defaults_and_with_defaults():
    r = SolverOptions().resolved()
    assert (r.method, r.max_steps, r.rtol, r.atol, r.gtol, r.throw, r.covariance) == (
        "lm", 200, 1e-10, 1e-12, 1e-10, False, "auto")
    stage = SolverOptions(rtol=1e-12).with_defaults(max_steps=300, rtol=1e-6)
    assert stage.max_steps == 300 and stage.rtol == 1e-12  # the caller's setting wins, the stage fills the rest
    assert SolverOptions(rtol=1e-12).keywords() == {"rtol": 1e-12}
    assert SolverOptions(method_options={"loop": "fixed"}).keywords() == {"solver_options": {"loop": "fixed"}}
    assert SolverOptions.from_keywords(max_steps=7, solver_options={"tau": 1e-3}) == SolverOptions(
        max_steps=7, method_options={"tau": 1e-3})
    assert set(DEFAULTS) == {"method", "max_steps", "rtol", "atol", "gtol", "throw", "covariance", "method_options"}


@pytest.mark.parametrize("kw, match", [
    ({"method": "newton"}, "method must be one of"),
    ({"rtol": -1.0}, "rtol must be a finite number >= 0"),
    ({"gtol": float("nan")}, "gtol must be a finite number >= 0"),
    ({"max_steps": 2.5}, "max_steps must be an integer >= 0"),
    ({"max_steps": -1}, "max_steps must be an integer >= 0"),
    ({"covariance": "sometimes"}, "covariance must be True, False or 'auto'"),
    ({"method_options": {"budget": [1, 2]}}, "hashable values"),
])
def test_bad_values_raise_at_construction(kw, match):
    with pytest.raises(FitInputError, match=match):
        SolverOptions(**kw)


def test_least_squares_with_options_recovers_the_line_and_equals_the_deprecated_keywords():
    new = least_squares(line_residual, P0, (X, Y), options=SolverOptions(max_steps=50, rtol=1e-12))
    assert new.converged
    np.testing.assert_allclose([new.params["a"], new.params["b"]], [2.0, 1.0], rtol=1e-10, atol=1e-12)
    with pytest.warns(DeprecationWarning, match=r"options=SolverOptions\(max_steps=50, rtol=1e-12\)"):
        old = least_squares(line_residual, P0, (X, Y), max_steps=50, rtol=1e-12)
    for k in P0:
        assert float(old.params[k]) == float(new.params[k])
    assert old.n_steps == new.n_steps and old.cost == new.cost


def test_max_steps_zero_and_throw():
    r = least_squares(line_residual, P0, (X, Y), options=SolverOptions(max_steps=0))
    assert not r.converged and float(r.params["a"]) == 0.0
    with pytest.raises(FitError):
        least_squares(line_residual, P0, (X, Y), options=SolverOptions(max_steps=0, throw=True))


def test_both_ways_or_unknown_keywords_raise():
    with pytest.raises(FitInputError, match="not both"):
        least_squares(line_residual, P0, (X, Y), options=SolverOptions(), max_steps=3)
    with pytest.raises(TypeError, match="unexpected keyword argument"):
        least_squares(line_residual, P0, (X, Y), max_stepz=3)
    with pytest.raises(FitInputError, match="must be a jturbo.fitting.SolverOptions"):
        least_squares(line_residual, P0, (X, Y), options={"max_steps": 3})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert resolve_options(None, {}, "x") == SolverOptions().resolved()  # no keywords: no warning


def test_batch_and_odr_take_the_same_object():
    opts = SolverOptions(max_steps=60, covariance=False)
    k = np.array([1.0, 2.0, 3.0])
    data = (np.tile(X, (3, 1)), k[:, None] * X + 1.0)
    res = fit_batch(line_residual, {"a": np.zeros(3), "b": np.zeros(3)}, data, options=opts)
    np.testing.assert_allclose(np.asarray(res.params["a"]), k, rtol=1e-10)
    fit = odr(line_model, P0, X, Y, options=SolverOptions(max_steps=60))
    np.testing.assert_allclose([fit.params["a"], fit.params["b"]], [2.0, 1.0], rtol=1e-8)
    with pytest.raises(FitInputError, match="Levenberg-Marquardt only"):
        odr(line_model, P0, X, Y, options=SolverOptions(method="gauss_newton"))
