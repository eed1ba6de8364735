"""Transforms, parameter flattening, free masks and input validation (no solver compiles here)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.fitting import FitInputError, Identity, Interval, Positive
from jturbo.fitting.problem import build_param_space
from jturbo.fitting.transforms import FlatTransform, logit, sigmoid, softplus, softplus_inv


def test_softplus_and_sigmoid_inverses_round_trip_over_many_decades():
    t = np.array([1e-12, 1e-6, 1e-2, 0.5, 3.0, 40.0, 1e3, 1e6])
    np.testing.assert_allclose(np.asarray(jax.jit(lambda v: softplus(softplus_inv(v)))(t)), t, rtol=1e-12)
    q = np.array([1e-9, 1e-3, 0.2, 0.5, 0.9, 1 - 1e-6])
    np.testing.assert_allclose(np.asarray(jax.jit(lambda v: sigmoid(logit(v)))(q)), q, rtol=1e-9)
    # analytic values
    assert float(softplus(0.0)) == pytest.approx(np.log(2.0), rel=1e-15)
    assert float(sigmoid(0.0)) == 0.5


def test_flat_transform_forward_inverse_and_domain():
    ft = FlatTransform(4, pos_idx=(1,), int_idx=(2, 3))
    bounds = (jnp.array([2.0]), jnp.array([-1.0, 0.0]), jnp.array([1.0, 10.0]))
    forward, inverse = jax.jit(ft.forward), jax.jit(ft.inverse)  # one compilation each
    x = jnp.array([-7.0, 2.5, 0.3, 9.99])
    u = inverse(x, bounds)
    assert float(u[0]) == -7.0  # identity element untouched
    np.testing.assert_allclose(np.asarray(forward(u, bounds)), np.asarray(x), rtol=1e-12)
    # unconstrained values map inside the domains (strictly, up to the rounding of lo + tiny)
    y = np.asarray(forward(jnp.array([1e3, -30.0, -30.0, 30.0]), bounds))
    assert y[1] > 2.0 and -1.0 < y[2] < 1.0 and 0.0 < y[3] < 10.0
    y = np.asarray(forward(jnp.array([0.0, 1e4, 1e4, -1e4]), bounds))
    assert y[1] == pytest.approx(2.0 + 1e4) and y[2] == 1.0 and y[3] == 0.0


class Pair(NamedTuple):
    a: jnp.ndarray
    b: float


def test_param_space_names_free_mask_and_transforms_leafwise():
    params = {"k": np.array([1.0, 2.0, 3.0]), "pair": Pair(np.array([[1.0, 2.0], [3.0, 4.0]]), 5.0), "s": 0.5}
    space = build_param_space(
        params,
        transform={"s": Positive(), "pair": Pair(Identity(), Interval(0.0, 10.0))},
        free={"k": np.array([True, False, True]), "s": True},
    )
    assert space.names == ("k[0]", "k[1]", "k[2]", "pair.a[0,0]", "pair.a[0,1]", "pair.a[1,0]", "pair.a[1,1]", "pair.b", "s")
    assert space.free_names == ["k[0]", "k[2]", "pair.a[0,0]", "pair.a[0,1]", "pair.a[1,0]", "pair.a[1,1]", "pair.b", "s"]
    assert space.n_free == 8 and space.n_total == 9
    # free-vector positions: pair.b is free element 6 (Interval), s is 7 (Positive)
    assert space.transform.int_idx == (6,) and space.transform.pos_idx == (7,)
    p = space.flatten_np(params)
    np.testing.assert_array_equal(p, [1, 2, 3, 1, 2, 3, 4, 5, 0.5])

    @jax.jit
    def round_trip(p, bounds):
        """unflatten/flatten and z <-> p, traced once"""
        back = space.unflatten(p)
        z = space.z_from_p(space.flatten(back), bounds)
        return back, space.p_from_z(z, p, bounds)

    back, p2 = round_trip(p, tuple(np.asarray(b) for b in space.bounds))
    assert isinstance(back["pair"], Pair)
    np.testing.assert_array_equal(np.asarray(back["pair"].a), params["pair"].a)
    # the z <-> p round trip keeps fixed elements exactly
    np.testing.assert_allclose(np.asarray(p2), p, rtol=1e-13)
    assert float(p2[1]) == 2.0


def test_initial_guess_outside_transform_domain_is_a_clear_error():
    space = build_param_space({"a": 1.0, "b": -0.1}, transform={"b": Positive()})
    with pytest.raises(FitInputError, match=r"'b' = -0.1 .*expected > 0.0"):
        space.check_domain(np.asarray(space.flatten({"a": 1.0, "b": -0.1})))
    space = build_param_space({"a": 1.0}, transform=Interval(0.0, 1.0))
    with pytest.raises(FitInputError, match="strictly inside"):
        space.check_domain(np.array([1.0]))


def test_bad_masks_and_transforms_are_rejected():
    with pytest.raises(FitInputError, match="every parameter is held fixed"):
        build_param_space({"a": 1.0}, free=False)
    with pytest.raises(FitInputError, match="does not broadcast"):
        build_param_space({"a": np.ones(3)}, free={"a": np.array([True, False])})
    with pytest.raises(FitInputError, match="params0 does not have"):
        build_param_space({"a": 1.0}, transform={"zz": Positive()})
    with pytest.raises(FitInputError, match="expected Identity"):
        build_param_space({"a": 1.0}, transform={"a": "positive"})
    with pytest.raises(ValueError, match="lo < hi"):
        Interval(2.0, 1.0)
