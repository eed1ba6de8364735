"""Wiebe burn laws (spec (3.1)): values, finite gradients at the start of combustion, ordering."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.combustion.wiebe import (A_DEFAULT, ONSET_WIDTH, DoubleWiebe, SingleWiebe, burn_angle, burn_rate,
                                     burned_fraction, single_from_burn_angles, stage_fractions, wiebe_fraction,
                                     wiebe_rate)
from jturbo.errors import JturboError


def sharp(theta, ts, d, n, a=A_DEFAULT):
    y = np.clip((np.asarray(theta) - ts) / d, 0, None)
    return 1 - np.exp(-a * y**n)


def test_matches_the_sharp_law_away_from_the_onset_and_a_is_ln1000():
    th = np.linspace(-20, 120, 701)
    w = SingleWiebe(5.0, 40.0, 2.2)
    x = np.asarray(burned_fraction(w, th))
    far = np.abs(th - 5.0) > 0.5
    assert np.max(np.abs(x[far] - sharp(th[far], 5.0, 40.0, 2.2))) < 1e-10
    assert float(burned_fraction(w, 45.0)) == pytest.approx(0.999, abs=1e-9)
    # onset error bound of the module docstring: x(theta_s) = 1 - exp(-a (w ln 2)^n)
    for n in (1.0, 1.5, 0.7):
        expect = 1 - np.exp(-A_DEFAULT * (ONSET_WIDTH * np.log(2)) ** n)
        assert float(wiebe_fraction(5.0, 5.0, 40.0, n)) == pytest.approx(expect, rel=1e-9)


def test_rate_is_the_derivative_and_integrates_to_the_fraction():
    th = jnp.linspace(-50.0, 150.0, 40001)
    w = DoubleWiebe(-3.0, 6.0, 9.0, 50.0, 2.5, 1.3, 0.35)
    r = np.asarray(burn_rate(w, th))
    x = np.asarray(burned_fraction(w, th))
    ad = np.asarray(jax.vmap(jax.grad(lambda t: burned_fraction(w, t)))(th))
    assert np.allclose(r, ad, rtol=1e-10, atol=1e-12)
    integral = np.concatenate([[0], np.cumsum(0.5 * (r[1:] + r[:-1]) * np.diff(np.asarray(th)))])
    assert np.max(np.abs(integral - x)) < 2e-4
    xp, xd = stage_fractions(w, th)
    assert np.allclose(np.asarray(xp + xd), x) and float(xp[-1]) == pytest.approx(0.35, abs=1e-9)


@pytest.mark.parametrize("n", [0.7, 1.0, 1.8, 3.0])
@pytest.mark.parametrize("where", [-0.5, 0.0, 1e-4, 0.3])
def test_gradients_are_finite_and_match_finite_differences_at_the_start_of_combustion(n, where):
    """d/d(theta_s, duration, n) of x and dx/dtheta at theta = theta_s + where * (onset width * duration)."""
    ts, d = 4.0, 25.0
    theta = ts + where * ONSET_WIDTH * d
    p0 = np.array([ts, d, n])
    h = 1e-6 * np.array([ONSET_WIDTH * d, d, 1.0])
    for f, grad in ((_x, _grad_x), (_r, _grad_r)):
        g = np.asarray(grad(theta, jnp.asarray(p0)))
        assert np.all(np.isfinite(g))
        fd = np.array([(float(f(theta, p0 + h[i] * np.eye(3)[i])) - float(f(theta, p0 - h[i] * np.eye(3)[i])))
                       / (2 * h[i]) for i in range(3)])
        assert np.allclose(g, fd, rtol=2e-5, atol=1e-9 * max(1.0, np.max(np.abs(fd))))


_x = jax.jit(lambda theta, p: wiebe_fraction(theta, p[0], p[1], p[2]))
_r = jax.jit(lambda theta, p: wiebe_rate(theta, p[0], p[1], p[2]))
_grad_x = jax.jit(jax.grad(_x, argnums=1))
_grad_r = jax.jit(jax.grad(_r, argnums=1))


def test_no_nan_gradient_far_before_the_onset():
    g = jax.grad(lambda ts: wiebe_fraction(-200.0, ts, 30.0, 0.8) + wiebe_rate(-200.0, ts, 30.0, 0.8))(0.0)
    assert np.isfinite(float(g)) and float(g) == 0.0


def test_double_wiebe_ordering_constraint():
    w = DoubleWiebe.from_stages(-2.0, 8.0, 2.0, 3.0, 40.0, 1.5, 0.3)
    assert (w.theta_s_d, w.duration_d) == (3.0, 40.0) and w.delay == 5.0 and w.extra == 32.0
    with pytest.raises(JturboError, match="ordering"):
        DoubleWiebe.from_stages(5.0, 8.0, 2.0, 3.0, 40.0, 1.5, 0.3)   # diffusion would start first
    with pytest.raises(JturboError, match="ordering"):
        DoubleWiebe.from_stages(-2.0, 50.0, 2.0, 3.0, 40.0, 1.5, 0.3)  # premixed would last longer


def test_single_wiebe_through_burn_angles_round_trips():
    w = SingleWiebe(-7.0, 55.0, 2.7)
    ca = [float(burn_angle(w, f)) for f in (0.1, 0.5, 0.9)]
    w2 = single_from_burn_angles(*ca)
    assert np.allclose([w2.theta_s, w2.duration, w2.n], [-7.0, 55.0, 2.7], rtol=1e-8)
    with pytest.raises(JturboError, match="must increase"):
        single_from_burn_angles(10.0, 5.0, 20.0)
