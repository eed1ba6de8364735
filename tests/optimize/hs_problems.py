"""Hock-Schittkowski test problems (HS 35, 71, 76) and an equality-constrained circle problem.

Each problem is given in JAX (for jturbo) and numpy (for the SciPy SLSQP reference and finite
differences), with its known solution and multipliers derived independently (by hand from the KKT
conditions at the published solution, or by Newton on the KKT system with the published active set).
Sign convention: g(u) <= 0, L = f + lambda^T g + nu^T h - z_lo^T (u - lo) + z_hi^T (u - hi).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.optimize import fsolve


# --- HS 71: min x1 x4 (x1 + x2 + x3) + x3, x1 x2 x3 x4 >= a, sum x^2 = b, 1 <= x <= 5 ---------------
def hs71_f(u, p=None):
    return u[0] * u[3] * (u[0] + u[1] + u[2]) + u[2]


def hs71_g(u, p=None):
    a = 25.0 if p is None else p[0]
    return jnp.stack([a - u[0] * u[1] * u[2] * u[3]])


def hs71_h(u, p=None):
    b = 40.0 if p is None else p[1]
    return jnp.stack([jnp.sum(u**2) - b])


HS71_START = np.array([1.0, 5.0, 5.0, 1.0])
HS71_X = np.array([1.0, 4.74299963, 3.82114998, 1.37940829])  # published (Hock & Schittkowski 1981)
HS71_F = 17.0140173


def hs71_truth():
    """Solution and multipliers by Newton (fsolve) on the KKT system with the published active set:
    x1 = 1 at its lower bound, the product constraint and the sphere equality active."""

    def grads(x):
        x1, x2, x3, x4 = x
        gf = np.array([x4 * (2 * x1 + x2 + x3), x1 * x4, x1 * x4 + 1.0, x1 * (x1 + x2 + x3)])
        prod = x1 * x2 * x3 * x4
        gg = -prod / x
        gh = 2 * x
        return gf, gg, gh

    def eqs(v):
        x = np.array([1.0, v[0], v[1], v[2]])
        lam, nu = v[3], v[4]
        gf, gg, gh = grads(x)
        r = gf + lam * gg + nu * gh
        return [r[1], r[2], r[3], 25.0 - np.prod(x), np.sum(x**2) - 40.0]

    v = fsolve(eqs, [4.74, 3.82, 1.38, 0.5, 0.2], xtol=1e-14)
    x = np.array([1.0, v[0], v[1], v[2]])
    gf, gg, gh = grads(x)
    z_lo1 = gf[0] + v[3] * gg[0] + v[4] * gh[0]
    return x, v[3], v[4], z_lo1


# --- HS 35: bounds + one linear inequality (active), bounds inactive ----------------------------
def hs35_f(u, p=None):
    x1, x2, x3 = u["a"], u["b"][0], u["b"][1]  # a pytree start on purpose
    return 9 - 8 * x1 - 6 * x2 - 4 * x3 + 2 * x1**2 + 2 * x2**2 + x3**2 + 2 * x1 * x2 + 2 * x1 * x3


def hs35_g(u, p=None):
    return jnp.stack([u["a"] + u["b"][0] + 2 * u["b"][1] - 3.0])


HS35_START = {"a": np.array(0.5), "b": np.array([0.5, 0.5])}
HS35_X = np.array([4 / 3, 7 / 9, 4 / 9])
HS35_F = 1 / 9
HS35_LAMBDA = 2 / 9  # by hand: grad f = (-2/9, -2/9, -4/9) at the solution = -lambda (1, 1, 2)


# --- HS 76: one active and two inactive linear inequalities, x3 = 0 on its bound -----------------
def hs76_f(u, p=None):
    x1, x2, x3, x4 = u[0], u[1], u[2], u[3]
    return x1**2 + 0.5 * x2**2 + x3**2 + 0.5 * x4**2 - x1 * x3 + x3 * x4 - x1 - 3 * x2 + x3 - x4


def hs76_g(u, p=None):
    x1, x2, x3, x4 = u[0], u[1], u[2], u[3]
    return jnp.stack([x1 + 2 * x2 + x3 + x4 - 5.0, 3 * x1 + x2 + 2 * x3 - x4 - 4.0, 1.5 - x2 - 4 * x3])


HS76_START = np.array([0.5, 0.5, 0.5, 0.5])
HS76_X = np.array([3 / 11, 23 / 11, 0.0, 6 / 11])
HS76_F = -566.5 / 121
# by hand: grad f = (-5/11, -10/11, 14/11, -5/11) = -lambda1 (1, 2, 1, 1) + z3 e3
HS76_LAMBDA = np.array([5 / 11, 0.0, 0.0])
HS76_Z_LO = np.array([0.0, 0.0, 19 / 11, 0.0])


# --- circle: min x1 + x2 s.t. x1^2 + x2^2 = 2 (nonlinear equality, bounds inactive) --------------
def circle_f(u, p=None):
    return u[0] + u[1]


def circle_h(u, p=None):
    return jnp.stack([u[0] ** 2 + u[1] ** 2 - 2.0])


CIRCLE_START = np.array([1.0, 0.5])
CIRCLE_X = np.array([-1.0, -1.0])
CIRCLE_NU = 0.5  # grad f + nu grad h = (1, 1) + nu (-2, -2) = 0


def central_gradient(fun, x, eps=1e-6):
    """Central finite differences of a numpy function (scalar or vector valued) -> Jacobian rows."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = eps
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * eps))
    return np.stack(cols, axis=-1)
