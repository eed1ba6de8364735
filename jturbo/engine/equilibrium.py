"""Burned-gas chemical equilibrium at given T, p and element amounts (C-H-O-N-Ar), differentiable, pure JAX.

Species: the first 12 of :data:`jturbo.engine.species.SPECIES` (N2, O2, CO2, H2O, CO, H2, OH, H, O, NO, N,
Ar); ideal gas. Minimising the Gibbs energy with the element constraints gives, with element potentials
lambda_j and total moles N (element-potential method; Reynolds, STANJAN, 1986; Gordon & McBride, NASA
RP-1311, 1994)::

    ln n_k = ln N - g0_k/(R_u T) - ln(p/p0) + sum_j a_kj lambda_j            (p0 = 1 bar)
    sum_k a_kj n_k = b_j   (j = C, H, O, N, Ar),      sum_k n_k = N

The 6 unknowns y = (lambda_1..5, ln N) solve the 6 equations written in logarithms
(``ln sum_k a_kj n_k - ln b_j = 0``, ``ln sum_k n_k - ln N = 0``), so trace elements are as well scaled as
major ones. Newton's method with the step capped at 4 (log units) per iteration, started from the
complete-combustion products (or a warm start ``y0``), a fixed iteration count (vmap/jit friendly).
Derivatives with respect to T, p and b follow from the implicit function theorem,
``dy = -J_y^-1 (dr/dT dT + dr/dp dp + dr/db db)`` (``jax.custom_jvp``), never through the iterations; the
rule is linear in the tangents, so reverse mode (grad) works too.
Elements absent from a mixture are floored at 1e-14 of the atoms (their species come out at ~1e-14).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from jturbo.engine.species import ELEMENTS_MATRIX, I_AR, I_CO2, I_H2O, I_N2, I_O2, species_g0_RT

N_EQ = 12
A_EQ = ELEMENTS_MATRIX[:N_EQ]  # (12, 5)
P0 = 1.0e5
ELEMENT_FLOOR = 1e-14
DEFAULT_ITERATIONS = 40


def _ln_n(y, T, p):
    lam, lnN = y[:-1], y[-1]
    return lnN - species_g0_RT(T)[:N_EQ] - jnp.log(p / P0) + jnp.asarray(A_EQ) @ lam


def _residual(y, T, p, b):
    n = jnp.exp(_ln_n(y, T, p))
    r_el = jnp.log(jnp.asarray(A_EQ).T @ n) - jnp.log(b)
    return jnp.concatenate([r_el, jnp.log(jnp.sum(n))[None] - y[-1:]])


def _floored(b):
    b = jnp.asarray(b, dtype=float)
    return jnp.maximum(b, ELEMENT_FLOOR * jnp.sum(b))


def initial_guess(T, p, b):
    """Element potentials fitting the complete-combustion products (weighted least squares in ln n)."""
    C, H, O, N, Ar = b[0], b[1], b[2], b[3], b[4]
    h2o = jnp.minimum(H / 2.0, O)
    co2 = jnp.minimum(C, jnp.maximum(O - h2o, 0.0) / 2.0)
    o2 = jnp.maximum(O - h2o - 2.0 * co2, 0.0) / 2.0
    n0 = jnp.zeros(N_EQ).at[I_H2O].set(h2o).at[I_CO2].set(co2).at[I_O2].set(o2).at[I_N2].set(N / 2.0)
    n0 = n0.at[I_AR].set(Ar)
    tot = jnp.sum(b)
    n0 = n0 + 1e-4 * tot
    lnN = jnp.log(jnp.sum(n0))
    g = species_g0_RT(T)[:N_EQ]
    target = jnp.log(n0) - lnN + g + jnp.log(p / P0)
    w = jnp.sqrt(n0 / jnp.sum(n0))
    A = jnp.asarray(A_EQ)
    lam = jnp.linalg.lstsq(A * w[:, None], target * w)[0]
    return jnp.concatenate([lam, lnN[None]])


def _newton(y, T, p, b, iterations):
    def step(_, y):
        r = _residual(y, T, p, b)
        J = jax.jacfwd(_residual)(y, T, p, b)
        dy = jnp.linalg.solve(J, -r)
        scale = jnp.minimum(1.0, 4.0 / jnp.maximum(jnp.max(jnp.abs(dy)), 1e-300))
        return y + scale * dy

    return jax.lax.fori_loop(0, iterations, step, y)


@partial(jax.custom_jvp, nondiff_argnums=(4,))
def _solve(T, p, b, y0, iterations):
    return _newton(y0, T, p, b, iterations)


@_solve.defjvp
def _solve_jvp(iterations, primals, tangents):
    T, p, b, y0 = primals
    dT, dp, db, _ = tangents
    y = _solve(T, p, b, y0, iterations)
    J = jax.jacfwd(_residual)(y, T, p, b)
    _, dr = jax.jvp(lambda T_, p_, b_: _residual(y, T_, p_, b_), (T, p, b), (dT, dp, db))
    return y, -jnp.linalg.solve(J, dr)


@partial(jax.jit, static_argnames=("iterations",))
def element_potentials(T, p, b, y0=None, iterations: int = DEFAULT_ITERATIONS):
    """y = (lambda_C, lambda_H, lambda_O, lambda_N, lambda_Ar, ln N) at T [K], p [Pa], element moles b (5,)."""
    T = jnp.asarray(T, dtype=float)
    p = jnp.asarray(p, dtype=float)
    b = _floored(b)
    if y0 is None:
        y0 = jax.lax.stop_gradient(initial_guess(T, p, b))
    return _solve(T, p, b, jax.lax.stop_gradient(jnp.asarray(y0, dtype=float)), iterations)


@partial(jax.jit, static_argnames=("iterations",))
def equilibrium_moles(T, p, b, y0=None, iterations: int = DEFAULT_ITERATIONS):
    """Equilibrium moles n_k (12 species, SPECIES order) [mol] and the solution y (for a warm start)."""
    y = element_potentials(T, p, b, y0, iterations)
    return jnp.exp(_ln_n(y, T, jnp.asarray(p, dtype=float))), y


def equilibrium_mole_fractions(T, p, b, y0=None, iterations: int = DEFAULT_ITERATIONS):
    """Equilibrium mole fractions X_k (12 species) at T [K], p [Pa], element moles b (C, H, O, N, Ar)."""
    n, _ = equilibrium_moles(T, p, b, y0, iterations)
    return n / jnp.sum(n)


def element_moles(n):
    """Element amounts b = A^T n (C, H, O, N, Ar) of species moles n (12 or 13 species on the last axis)."""
    n = jnp.asarray(n)
    return n @ jnp.asarray(ELEMENTS_MATRIX[: n.shape[-1]])


def residual_norm(T, p, b, y):
    """Max |log residual| of a solution (convergence check)."""
    return jnp.max(jnp.abs(_residual(y, jnp.asarray(T, float), jnp.asarray(p, float), _floored(b))))


__all__ = ["equilibrium_mole_fractions", "equilibrium_moles", "element_potentials", "element_moles",
           "initial_guess", "residual_norm"]
