"""Orifice flow function (spec (4.1)-(4.4)), its regularisation, and the polytropic orifice (2.48)-(2.52)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo import thermo

K = 1.4
PC = 0.5282817877171742  # (2/2.4)**3.5
DELTA = thermo.DEFAULT_DELTA

_N = 512  # every evaluation is padded to one shape so each function compiles once


def _fixed_shape(fn):
    jf = jax.jit(fn)

    def call(x, *args):
        x = np.atleast_1d(np.asarray(x, dtype=float))
        assert x.size <= _N
        padded = np.full(_N, 0.5)
        padded[: x.size] = x
        out = np.asarray(jf(jnp.asarray(padded), *[jnp.asarray(a, dtype=float) for a in args]))[: x.size]
        return out if x.size > 1 else out[0]

    return call


psi = _fixed_shape(thermo.flow_function)
psi_reg = _fixed_shape(thermo.flow_function_regularized)
dpsi = _fixed_shape(jax.vmap(jax.grad(thermo.flow_function), in_axes=(0, None)))
dpsi_reg = _fixed_shape(jax.vmap(jax.grad(thermo.flow_function_regularized), in_axes=(0, None, None)))


def fd_slopes(f, x0, h):
    """One-sided finite-difference slopes left and right of x0."""
    v = np.asarray(f(np.array([x0 - h, x0, x0 + h])))
    return (v[1] - v[0]) / h, (v[2] - v[1]) / h


def test_hand_values():
    # Pi_crit = (2/2.4)**3.5 = 0.5282818; Psi* = sqrt(1.4 * (2/2.4)**6) = 0.6847315
    assert float(thermo.critical_pressure_ratio(K)) == pytest.approx(PC, rel=1e-14)
    assert float(thermo.choked_flow_function(K)) == pytest.approx(0.6847315, rel=1e-7)
    # Pi = 0.8: 0.8**(2/1.4) = 0.7270380, 0.8**(2.4/1.4) = 0.6821322, Psi = sqrt(7 * 0.0449058) = 0.5606610
    assert float(psi(0.8, K)) == pytest.approx(0.5606610, rel=1e-6)
    # choked orifice: Cd A p_u / sqrt(R T_u) = 0.8 * 1e-4 * 2e5 / sqrt(287.05 * 300) = 0.0545231 kg/s; * Psi*
    m = jax.jit(thermo.orifice_mass_flow)(2.0e5, 300.0, 1.0e5, 0.8, 1e-4, thermo.Gas.from_k(287.05, 1.4))
    assert float(m) == pytest.approx(0.0545231 * 0.6847315, rel=1e-6)


def test_choked_is_maximum_and_zero_at_one():
    Pi = np.linspace(0.0, 1.0, 501)
    v = np.asarray(psi(Pi, K))
    choked = float(thermo.choked_flow_function(K))
    assert v.max() == pytest.approx(choked, rel=1e-14)
    sub = Pi > PC
    np.testing.assert_array_equal(v[~sub], choked)  # flat (choked) up to Pi_crit
    assert np.all(v[sub] < choked) and np.all(np.diff(v[sub]) < 0)  # strictly decreasing beyond it
    assert float(psi(1.0, K)) == 0.0 and float(psi_reg(1.0, K, DELTA)) == 0.0
    # subsonic formula evaluated at Pi_crit equals the choked constant (continuity)
    sub = np.sqrt(2 * K / (K - 1) * (PC ** (2 / K) - PC ** ((K + 1) / K)))
    assert sub == pytest.approx(float(thermo.choked_flow_function(K)), rel=1e-13)


def test_c1_at_critical_ratio_by_finite_differences():
    for h in (1e-3, 1e-4):
        left, right = fd_slopes(lambda x: psi(x, K), PC, h)
        assert left == 0.0
        # right slope is O(h) (Psi'' finite): derivative -> 0 on both sides, i.e. C1
        assert abs(right) < 2.0 * h
    g = dpsi(np.array([PC - 1e-9, PC, PC + 1e-9]), K)
    np.testing.assert_allclose(g, 0.0, atol=1e-7)


def test_regularised_equals_exact_outside_band_and_is_c1():
    Pi = np.linspace(0.05, 1.0 - DELTA, 400)
    np.testing.assert_allclose(psi_reg(Pi, K, DELTA), psi(Pi, K), rtol=1e-14)
    x0 = 1.0 - DELTA
    for h in (1e-5, 1e-6):
        left, right = fd_slopes(lambda x: psi_reg(x, K, DELTA), x0, h)
        assert right == pytest.approx(left, rel=2e3 * h)
    # inside the band: monotone, below the exact value by at most 18 % of the band-edge value
    # (max of sqrt(t) - 1.5 t + 0.5 t^2 over t in [0, 1] is 0.174, from Psi ~ sqrt(2 (1 - Pi)))
    band = np.linspace(1.0 - DELTA, 1.0, 101)
    r, e = psi_reg(band, K, DELTA), psi(band, K)
    edge = e[0]
    assert np.all(np.diff(r) < 0) and np.all(r <= e + 1e-15) and np.all(r >= e - 0.18 * edge)
    assert np.max(e - r) > 0.15 * edge  # the bound is tight: the blend does differ inside the band


def test_regularised_gradient_finite_at_one_and_c1_across():
    # independent slope at Pi = 1: a = (2P - S delta) / delta, P and S of the exact function at 1 - delta
    x0 = 1.0 - DELTA
    P = float(psi(x0, K))
    h = 1e-7
    S = -(float(psi(x0 + h, K)) - float(psi(x0 - h, K))) / (2 * h)
    a = (2 * P - S * DELTA) / DELTA
    g = dpsi_reg(np.array([1.0 - 1e-9, 1.0, 1.0 + 1e-9]), K, DELTA)
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, -a, rtol=1e-6)
    assert a == pytest.approx(1.5 * np.sqrt(2 / DELTA), rel=0.02)  # near-1 asymptotics Psi ~ sqrt(2(1-Pi))
    left, right = fd_slopes(lambda x: psi_reg(x, K, DELTA), 1.0, 1e-6)
    assert right == pytest.approx(left, rel=1e-3)
    # the exact function has no finite slope there; its autodiff value at exactly 1 is a documented 0
    assert fd_slopes(lambda x: psi(x, K), 1.0, 1e-8)[0] < -1e3


def test_reverse_extension():
    # Pi > 1: -Pi * Psi(1/Pi)
    assert float(psi(1.25, K)) == pytest.approx(-1.25 * 0.5606610, rel=1e-6)
    assert float(psi_reg(1.0 / 0.5, K, DELTA)) == pytest.approx(-2.0 * 0.6847315, rel=1e-6)


def test_bidirectional_orifice():
    f = jax.jit(thermo.orifice_mass_flow_bidirectional)
    m12 = f(2.0e5, 350.0, 1.5e5, 350.0, 0.7, 2e-4, thermo.AIR, DELTA)
    m21 = f(1.5e5, 350.0, 2.0e5, 350.0, 0.7, 2e-4, thermo.AIR, DELTA)
    assert float(m12) > 0 and float(m21) == pytest.approx(-float(m12), rel=1e-15)
    ref = jax.jit(thermo.orifice_mass_flow_regularized)(2.0e5, 350.0, 1.5e5, 0.7, 2e-4, thermo.AIR, DELTA)
    assert float(m12) == pytest.approx(float(ref), rel=1e-14)
    # Pi = 0.75 lies outside the band: the exact (4.3) value, by hand via the flow function
    by_hand = 0.7 * 2e-4 * 2.0e5 / np.sqrt(287.05 * 350.0) * float(psi(0.75, thermo.AIR.k))
    assert float(m12) == pytest.approx(by_hand, rel=1e-13)
    # each direction uses its own upstream temperature
    m_hot = f(1.5e5, 350.0, 2.0e5, 700.0, 0.7, 2e-4, thermo.AIR, DELTA)
    assert float(m_hot) == pytest.approx(float(m21) * np.sqrt(350.0 / 700.0), rel=1e-14)
    # zero flow and finite gradient at equal pressures
    val, grads = jax.jit(jax.value_and_grad(thermo.orifice_mass_flow_bidirectional, argnums=(0, 2)))(
        1.2e5, 300.0, 1.2e5, 300.0, 0.7, 2e-4
    )
    assert float(val) == 0.0
    assert all(np.isfinite(float(g)) for g in grads) and float(grads[0]) == pytest.approx(-float(grads[1]))


def test_polytropic_orifice_matches_spec_formula():
    n = float(thermo.polytropic_exponent(0.7, 1.34))
    # n = 1 / (1 - 0.7 * 0.34 / 1.34) = 1.2159710
    assert n == pytest.approx(1.2159710, rel=1e-7)
    assert float(thermo.polytropic_exponent(1.0, 1.34)) == pytest.approx(1.34, rel=1e-14)
    beta = np.array([1.05, 1.3, 1.6, 1.8, 2.5, 5.0, 20.0])
    crit = (2 / (n + 1)) ** (n / (n - 1))
    ib = 1 / beta
    spec = np.where(
        ib > crit,
        np.sqrt(2 * n / (n - 1) * np.clip(ib ** (2 / n) - ib ** ((n + 1) / n), 0, None)),
        (2 / (n + 1)) ** (1 / (n - 1)) * np.sqrt(2 * n / (n + 1)),
    )  # (2.49) written independently
    f = jax.jit(thermo.polytropic_flow_function)(jnp.asarray(beta), n)
    np.testing.assert_allclose(f, spec, rtol=1e-13)
    # (2.48): reduced flow = Cd Omega / sqrt(R) f
    red = thermo.polytropic_reduced_mass_flow(2.5, 0.9, 3e-4, n, 288.0)
    assert float(red) == pytest.approx(0.9 * 3e-4 / np.sqrt(288.0) * spec[4], rel=1e-13)
    # regularised variant: finite gradient at beta = 1
    g = jax.jit(jax.grad(thermo.polytropic_flow_function), static_argnums=2)(1.0, n, DELTA)
    assert np.isfinite(float(g)) and float(g) > 0


def test_zero_flow_expansion_ratio():
    exh = thermo.Gas.from_k(288.0, 4.0 / 3.0)
    # omega = pi*1e5/30 = 10471.976; 1 + omega^2 (0.025^2 - 0.015^2) / (2*1152*900) = 1.0211540; ^4 = 1.0873390
    b0 = thermo.zero_flow_expansion_ratio(1e5, 0.025, 0.015, 900.0, exh)
    assert float(b0) == pytest.approx(1.0873390, rel=1e-7)
    assert float(thermo.zero_flow_expansion_ratio(0.0, 0.025, 0.015, 900.0, exh)) == 1.0
    assert float(thermo.effective_expansion_ratio(2.0, b0)) == pytest.approx(2.0 - 1.0873390 + 1.0, rel=1e-7)


def test_vmap_jit_and_k_gradient():
    Pi = jnp.linspace(0.2, 1.2, 11)
    ks = jnp.full(11, 1.35)
    out = jax.jit(jax.vmap(thermo.flow_function_regularized, in_axes=(0, 0, None)))(Pi, ks, DELTA)
    np.testing.assert_allclose(out, psi_reg(Pi, 1.35, DELTA), rtol=1e-14)
    dk = jax.grad(thermo.flow_function_regularized, argnums=1)
    gk = jax.jit(jax.vmap(dk, in_axes=(0, None, None)))(Pi, 1.35, DELTA)
    assert np.all(np.isfinite(gk))


def test_bad_regularisation_band_raises():
    with pytest.raises(thermo.ThermoInputError, match="delta"):
        thermo.flow_function_regularized(0.9, 1.4, 0.6)
    with pytest.raises(thermo.ThermoInputError, match="delta"):
        thermo.flow_function_regularized(0.9, 1.4, 0.0)
