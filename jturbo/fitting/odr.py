"""Orthogonal distance regression (errors in x and y), solved by the LM core with a structured Jacobian.

Needed where a speed line is nearly vertical (choke) or flat (surge): ordinary least squares in one
direction is biased there (spec 02 §2.7, spec 08 §8.2: the orthogonal distance in normalised
(flow, pressure-ratio) coordinates is fair to both directions).

Model: y_i = f(beta, x_i + delta_i) + eps_i, x_i in R^d, with scales sx (per axis / per point) and sy.
Unknowns: beta (free parameters, transformed like ``least_squares``) and the scaled input corrections
dt_i = delta_i / sx_i. The objective (Boggs, Byrd & Schnabel 1987, ODRPACK) is

    F = 0.5 * sum_i [ w_i^2 ((f(beta, x_i + sx_i dt_i) - y_i) / sy_i)^2 + |dt_i|^2 ].

Structure: with A = d r_y / d z (n x p) and b_i = d r_y_i / d dt_i (1 x d), J^T J has a dense beta block
A^T A, coupling blocks A_i^T b_i and point blocks M_i = b_i^T b_i + I. With the LM damping
lam diag(D^2), each M_i = diag(1 + lam D_i^2) + b_i^T b_i is a diagonal plus rank-one matrix, inverted
element-wise by Sherman-Morrison; eliminating the dt's leaves the p x p Schur complement

    S = A^T diag(1 / (1 + s_i)) A + lam D_z^2,   s_i = sum_k b_ik^2 / (1 + lam D_ik^2),

so an iteration costs O(n p^2) instead of O((n d + p)^3). The beta covariance is the beta block of
s^2 (J^T J)^-1 at the optimum, i.e. s^2 (A~^T A~)^-1 with A~_i = A_i / sqrt(1 + |b_i|^2) taken in physical
parameter units (chain rule through the transform), and s^2 = 2 F / (n - p) (ODRPACK's convention).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.fitting import termination as T
from jturbo.fitting.api import prepare_weights
from jturbo.fitting.covariance import covariance_from_jacobian
from jturbo.fitting.kernel import SolverSpec, Tolerances, as_array_tree, compiled, run
from jturbo.fitting.options import SolverOptions, resolve_options
from jturbo.fitting.levenberg_marquardt import LMOptions, cholesky_solve_damped, is_converged, lm_core
from jturbo.fitting.problem import FitInputError, build_param_space
from jturbo.fitting.result import FitResult


class OdrData(NamedTuple):
    x: Any   # (n, d)
    y: Any   # (n,)
    sx: Any  # (n, d)
    sy: Any  # (n,)
    w: Any   # (n,)


class OdrNormal(NamedTuple):
    A: Any    # (n, p)  d r_y / d z
    b: Any    # (n, d)  d r_y_i / d dt_i
    ry: Any   # (n,)
    gz: Any   # (p,)
    gd: Any   # (n, d)


class OdrOps:
    """Jacobian operations of the ODR problem for :func:`jturbo.fitting.levenberg_marquardt.lm_core`."""

    def __init__(self, ry_fun: Callable, p: int, n: int, d: int):
        self.ry_fun = ry_fun  # ry_fun(z, dt, args) -> (n,)
        self.p, self.n, self.d = p, n, d

    def split(self, x):
        return x[: self.p], x[self.p :].reshape(self.n, self.d)

    def linearize(self, x, args):
        z, dt = self.split(x)

        def fz(zz):
            r = self.ry_fun(zz, dt, args)
            return r, r

        A, ry = jax.jacfwd(fz, has_aux=True)(z)
        cols = []
        for k in range(self.d):
            e = jnp.zeros((self.n, self.d)).at[:, k].set(1.0)
            cols.append(jax.jvp(lambda dd: self.ry_fun(z, dd, args), (dt,), (e,))[1])
        b = jnp.stack(cols, axis=1)
        gz = A.T @ ry
        gd = b * ry[:, None] + dt
        cost = 0.5 * (jnp.dot(ry, ry) + jnp.sum(dt * dt))
        return cost, OdrNormal(A, b, ry, gz, gd)

    def normal_shape(self, x, args):
        """Shapes of :meth:`linearize`'s normal data, known from (n, p, d) without tracing it."""
        f = jnp.float64
        n, p, d = self.n, self.p, self.d
        S = jax.ShapeDtypeStruct
        return OdrNormal(S((n, p), f), S((n, d), f), S((n,), f), S((p,), f), S((n, d), f))

    @staticmethod
    def gradient(N: OdrNormal):
        return jnp.concatenate([N.gz, N.gd.ravel()])

    @staticmethod
    def diag(N: OdrNormal):
        return jnp.concatenate([jnp.sum(N.A * N.A, axis=0), (N.b * N.b + 1.0).ravel()])

    def quad(self, N: OdrNormal, h):
        hz, hd = self.split(h)
        v = N.A @ hz + jnp.sum(N.b * hd, axis=1)
        return jnp.dot(v, v) + jnp.sum(hd * hd)

    @staticmethod
    def all_finite(N: OdrNormal):
        return jnp.all(jnp.isfinite(N.A)) & jnp.all(jnp.isfinite(N.b))

    def solve(self, N: OdrNormal, lam, d2):
        d2z, d2d = d2[: self.p], d2[self.p :].reshape(self.n, self.d)
        Dinv = 1.0 / (1.0 + lam * d2d)
        bD = N.b * Dinv
        s = jnp.sum(N.b * bD, axis=1)
        inv1s = 1.0 / (1.0 + s)
        t = jnp.sum(bD * N.gd, axis=1) * inv1s
        S0 = N.A.T @ (N.A * inv1s[:, None])
        rhs = -N.gz + N.A.T @ t
        sc = jnp.sqrt(d2z)
        hz = cholesky_solve_damped(S0 / (sc[:, None] * sc[None, :]), rhs / sc, lam) / sc
        u = -N.gd - N.b * (N.A @ hz)[:, None]
        hd = Dinv * u - bD * (jnp.sum(bD * u, axis=1) * inv1s)[:, None]
        return jnp.concatenate([hz, hd.ravel()])


def _odr_kernel(spec: SolverSpec, p0, data: OdrData, weights, bounds, tols: Tolerances):
    space = spec.space
    model = spec.residual
    n, d = data.x.shape
    scalar_x = dict(spec.options).get("odr_scalar_x", False)

    def y_model(params, xt):
        xin = xt[:, 0] if scalar_x else xt
        out = jax.vmap(lambda xi: jnp.asarray(model(params, xi), jnp.float64), in_axes=0)(xin)
        if out.shape != (n,):
            raise FitInputError(f"odr: model(params, x_i) must return a scalar per point, got shape {out.shape[1:]}")
        return out

    def ry_phys(x_free, dt):
        params = space.unflatten(space.p_from_free(x_free, p0))
        xt = data.x + data.sx * dt
        r = data.w * (y_model(params, xt) - data.y) / data.sy
        return jnp.where(data.w == 0, 0.0, r)

    def ry_fun(z, dt, args):
        return ry_phys(space.transform.forward(z, bounds), dt)

    p = space.n_free
    ops = OdrOps(ry_fun, p, n, d)
    z0 = space.z_from_p(p0, bounds)
    x0 = jnp.concatenate([z0, jnp.zeros(n * d)])
    opts = {k: v for k, v in spec.options if k in LMOptions._fields}
    st = lm_core(ops, x0, None, LMOptions(max_steps=tols.max_steps, rtol=tols.rtol, atol=tols.atol, gtol=tols.gtol, **opts))
    z, dt = ops.split(st.x)
    x_free = space.transform.forward(z, bounds)
    pfull = space.p_from_free(x_free, p0)
    # structured Jacobian at the optimum (kept in the final state), converted to physical units by
    # the chain rule through the element-wise transform: dr/dx = dr/dz / (dx/dz)
    N = st.normal
    dxdz = jax.jvp(lambda zz: space.transform.forward(zz, bounds), (z,), (jnp.ones_like(z),))[1]
    A = N.A / dxdz
    b = N.b
    ry = N.ry
    cost = 0.5 * (jnp.dot(ry, ry) + jnp.sum(dt * dt))
    n_eff = jnp.sum(data.w != 0)
    A_t = A / jnp.sqrt(1.0 + jnp.sum(b * b, axis=1))[:, None]
    info = covariance_from_jacobian(A_t, cost, n_eff)
    code = jnp.where(is_converged(st.termination_code) & (info.rank < p), T.SINGULAR, st.termination_code)
    params = space.unflatten(pfull)
    x_fit = data.x + data.sx * dt
    return {
        "p": pfull,
        "cost": cost,
        "residuals": jnp.concatenate([ry, dt.ravel()]),
        "n_eff": n_eff.astype(jnp.int32),
        "n_steps": st.n_steps,
        "termination_code": code.astype(jnp.int32),
        "converged": is_converged(code),
        "covariance": info.covariance,
        "std": info.std,
        "singular_values": info.singular_values,
        "weakest_direction": info.weakest_direction,
        "rank": info.rank,
        "condition_number": info.condition_number,
        "sigma2": info.sigma2,
        "dof": jnp.asarray(info.dof).astype(jnp.int32),
        "grad_scaled": st.grad_scaled,
        "x_fit": x_fit,
        "y_fit": y_model(params, x_fit),
    }


def _broadcast_scale(s, shape, what):
    s = np.asarray(s, float)
    try:
        out = np.broadcast_to(s, shape).astype(float)
    except ValueError:
        raise FitInputError(f"odr: {what} of shape {s.shape} does not broadcast to {shape}") from None
    if not np.all(np.isfinite(out) & (out > 0)):
        raise FitInputError(f"odr: {what} must be finite and > 0")
    return out


def odr(
    model: Callable,
    params0: Any,
    x,
    y,
    *,
    sx=1.0,
    sy=1.0,
    weights=None,
    transform=None,
    free=None,
    options: SolverOptions | None = None,
    **deprecated,
) -> FitResult:
    """Orthogonal distance regression of y ~ model(params, x) with errors in x and y.

    Args:
        model: ``model(params, x_i) -> scalar`` for ONE point (x_i scalar when ``x`` is (n,), a (d,)
            vector when ``x`` is (n, d)); jturbo vmaps it over the points.
        params0, transform, free: as in ``least_squares``.
        x: (n,) or (n, d) measured inputs; y: (n,) measured outputs.
        sx: scale of the input errors: scalar, per axis (d,), per point (n,) for 1-D x / (n, 1), or (n, d).
        sy: scale of the output errors: scalar or (n,). Only the ratio sx/sy matters for beta; the
            covariance is scaled by the fitted s^2.
        weights: optional (n,) per-point weights on the y-residual (0 masks a point).
        options: :class:`jturbo.fitting.SolverOptions`; ODR always runs Levenberg-Marquardt with the
            covariance (``method`` other than ``"lm"`` or ``covariance=False`` raise). The old keywords
            ``max_steps``, ``rtol``, ``atol``, ``gtol``, ``throw``, ``solver_options`` are deprecated
            (this release only).

    Returns:
        FitResult; ``extra["x_fit"]`` holds the fitted true inputs x + delta (shape of ``x``),
        ``extra["y_fit"]`` the model at them, ``extra["delta"]`` the corrections. ``residuals`` is
        [w (f - y)/sy  (n), delta/sx (n*d)].
    """
    opts = resolve_options(options, deprecated, "odr")
    if opts.method != "lm":
        raise FitInputError(f"odr: runs Levenberg-Marquardt only (method 'lm'), got method {opts.method!r}")
    if opts.covariance is False:
        raise FitInputError("odr: always computes the covariance; covariance=False is not supported")
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.ndim not in (1, 2) or x.shape[0] != y.shape[0] or y.ndim != 1:
        raise FitInputError(f"odr: x must be (n,) or (n, d) and y (n,), got x {x.shape}, y {y.shape}")
    scalar_x = x.ndim == 1
    n = x.shape[0]
    x2 = x[:, None] if scalar_x else x
    d = x2.shape[1]
    sx_arr = np.asarray(sx, float)
    if scalar_x and sx_arr.ndim == 1:
        sx_arr = sx_arr[:, None]
    sx2 = _broadcast_scale(sx_arr, (n, d), "sx")
    sy2 = _broadcast_scale(sy, (n,), "sy")
    w = np.ones(n) if weights is None else np.asarray(prepare_weights(weights), float)
    if w.shape != (n,):
        raise FitInputError(f"odr: weights must have shape ({n},), got {w.shape}")
    if not (np.all(np.isfinite(x2)) and np.all(np.isfinite(y))):
        bad = int(np.flatnonzero(~(np.isfinite(x2).all(axis=1) & np.isfinite(y)))[0])
        raise FitInputError(f"odr: x/y not finite at point {bad}")

    space = build_param_space(params0, transform, free)
    p0 = space.flatten_np(params0)
    space.check_domain(p0)
    spec = SolverSpec.make(model, space, "lm", False, True, opts.method_options_dict)
    spec = SolverSpec(spec.residual, spec.space, spec.method, False, True, spec.options + (("odr_scalar_x", scalar_x),))
    data = as_array_tree(OdrData(x2, y, sx2, sy2, w))
    tols = Tolerances.of(opts)
    bounds = tuple(np.asarray(b, np.float64) for b in space.bounds)
    args = (p0, data, None, bounds, tols)
    exe, compile_s, hit = compiled(spec, args, fn=lambda *a: _odr_kernel(spec, *a), kind="odr")
    raw, run_s = run(exe, args)
    x_fit = raw.pop("x_fit")
    y_fit = raw.pop("y_fit")
    x_fit = x_fit[:, 0] if scalar_x else x_fit
    extra = {"x_fit": x_fit, "y_fit": y_fit, "delta": x_fit - x}
    result = FitResult.from_raw(raw, space, "odr", {"compile_s": compile_s, "run_s": run_s, "cache_hit": hit}, extra)
    if opts.throw:
        result.raise_if_failed()
    return result
