"""SQP with a damped-BFGS Hessian, l1 merit line search and box-feasible iterates (the kernel).

Problem, in *scaled* units (see :mod:`jturbo.optimize.problem` for the scaling):

    min f(x)   s.t.   g(x) <= 0 (m_i),   h(x) = 0 (m_e),   lo <= x <= hi.

Why SQP (and not an augmented Lagrangian): the calibration problems have a handful of controls and
constraints and a model that is expensive to evaluate, so the number of model evaluations matters more
than the linear algebra; SQP converges superlinearly near the solution (a few tens of iterations to
KKT 1e-8), gives the multipliers directly as the QP multipliers, and never leaves the box (the model is
only evaluated inside the bounds). An augmented Lagrangian converges linearly in its outer loop and
needs accurate inner solves for multipliers to 1e-4.

Iteration k (x_k inside the box, B_k symmetric positive definite):

1. QP subproblem (:func:`jturbo.optimize.qp.solve_qp`), its multipliers are the new estimates:

       min_d 1/2 d^T B_k d + grad f^T d
       s.t.  g + J_g d <= 0,   h + J_h d = 0,   lo - x_k <= d <= hi - x_k.

2. Penalty rho_k = max(rho_{k-1}, 2 max(|lambda|, |nu|) + 1e-6) for the l1 merit
   phi(x) = f(x) + rho (sum max(g_i, 0) + sum |h_j|), directional derivative
   D = grad f^T d - rho viol_1(x_k).
3. The full step x_k + d; if the merit test below rejects it, one second-order correction
   (Maratos effect: a nonlinear constraint's curvature rejects good full steps near the solution)
   x_k + d + d_c with d_c = -A_c^T (A_c A_c^T)^{-1} c(x_k + d) over the QP's active rows A_c (clipped
   to the box); then backtracking (alpha = 1/2, 1/4, ...; at most ``max_backtracks``) until
   phi(x_k + alpha d) <= phi(x_k) + 1e-4 alpha D + 1e-14 (1 + |phi(x_k)|) (the last term is rounding:
   near the solution the decrease ~ |d|^2 drops below the last digits of phi and a strict test would
   cut the superlinear steps into tiny ones); a non-finite model value counts as a rejection.
   As the box is convex and both x_k and x_k + d are inside it, so is every trial point.
4. Damped BFGS (Powell): s = x_{k+1} - x_k, y = grad_x L(x_{k+1}) - grad_x L(x_k) with the new
   multipliers; if s^T y < 0.2 s^T B s, y <- theta y + (1 - theta) B s, theta = 0.8 s^T B s /
   (s^T B s - s^T y). B_0 = I, rescaled to (y^T y / s^T y) I before the first update (Shanno-Phua).
5. KKT residual at x_{k+1} with the QP multipliers (scaled units, infinity norms):
   stationarity |grad f + J_g^T lambda + J_h^T nu + z_hi - z_lo|, feasibility max(g_+, |h|),
   complementarity max(|lambda_i g_i|, z_lo (x - lo), z_hi (hi - x)) (infinite bounds: 0).

Stopping rules (reason codes in :mod:`jturbo.optimize.result`): CONVERGED when stationarity,
feasibility and complementarity are all <= ``tol``; LINE_SEARCH_FAILED when no trial point was accepted
(x is kept); SMALL_STEP when |alpha d| <= 1e-15 (1 + |x|) without convergence; MAX_ITERATIONS.

Pure JAX: the outer loop, the line search and the QP are lax.while_loops, so the kernel is jit- and
vmap-able; under vmap each instance keeps its own ``done`` flag (its state is frozen once done, by the
batching rule of lax.while_loop, which runs until every lane's condition is false).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from jturbo.optimize.qp import solve_qp

CONVERGED, MAX_ITERATIONS, LINE_SEARCH_FAILED, SMALL_STEP = 0, 1, 2, 3


class SQPOptions(NamedTuple):
    """Settings of the SQP kernel (all in scaled units)."""

    tol: float = 1e-8  #: KKT tolerance (stationarity, feasibility, complementarity)
    max_iter: int = 100  #: outer iterations
    max_backtracks: int = 40  #: line-search halvings
    qp_tol: float = 1e-10
    qp_max_iter: int = 80
    active_tol: float = 1e-6  #: |g_i| (scaled) below which an inequality/bound counts as active


class SQPState(NamedTuple):
    x: jax.Array
    f: jax.Array
    grad: jax.Array
    g: jax.Array
    Jg: jax.Array
    h: jax.Array
    Jh: jax.Array
    B: jax.Array
    lam: jax.Array
    nu: jax.Array
    z_lo: jax.Array
    z_hi: jax.Array
    rho: jax.Array
    k: jax.Array
    done: jax.Array
    reason: jax.Array
    stationarity: jax.Array
    feasibility: jax.Array
    complementarity: jax.Array
    n_fev: jax.Array
    n_gev: jax.Array
    qp_failures: jax.Array
    hist_f: jax.Array
    hist_viol: jax.Array
    hist_kkt: jax.Array


def _violation_inf(g, h):
    return jnp.maximum(jnp.max(jnp.maximum(g, 0.0), initial=0.0), jnp.max(jnp.abs(h), initial=0.0))


def _violation_1(g, h):
    return jnp.sum(jnp.maximum(g, 0.0)) + jnp.sum(jnp.abs(h))


def sqp_flat(
    f: Callable, g: Callable, h: Callable, lo: jax.Array, hi: jax.Array, x0: jax.Array, params, options: SQPOptions
) -> SQPState:
    """Run the SQP iteration on flat scaled vectors; ``f, g, h`` take ``(x, params)``. Returns the state."""
    n = x0.shape[0]
    dtype = x0.dtype
    opts = options
    fin_lo, fin_hi = jnp.isfinite(lo), jnp.isfinite(hi)

    def values(x):
        return f(x, params), g(x, params), h(x, params)

    def first_order(x):
        fx, gradf = jax.value_and_grad(f)(x, params)
        gx, hx = g(x, params), h(x, params)
        Jg = jax.jacfwd(g)(x, params).reshape(gx.shape[0], n)
        Jh = jax.jacfwd(h)(x, params).reshape(hx.shape[0], n)
        return fx, gradf, gx, Jg, hx, Jh

    def kkt(x, gradf, gx, Jg, hx, Jh, lam, nu, z_lo, z_hi):
        r = gradf + Jg.T @ lam + Jh.T @ nu + z_hi - z_lo
        stat = jnp.max(jnp.abs(r), initial=0.0)
        feas = _violation_inf(gx, hx)
        c_lo = jnp.where(fin_lo, z_lo * jnp.where(fin_lo, x - lo, 0.0), 0.0)
        c_hi = jnp.where(fin_hi, z_hi * jnp.where(fin_hi, hi - x, 0.0), 0.0)
        comp = jnp.maximum(
            jnp.max(jnp.abs(lam * gx), initial=0.0),
            jnp.maximum(jnp.max(jnp.abs(c_lo), initial=0.0), jnp.max(jnp.abs(c_hi), initial=0.0)),
        )
        return stat, feas, comp

    fx, gradf, gx, Jg, hx, Jh = first_order(x0)
    mi, me = gx.shape[0], hx.shape[0]
    nan_hist = jnp.full(opts.max_iter + 1, jnp.nan, dtype)
    state = SQPState(
        x=x0, f=fx, grad=gradf, g=gx, Jg=Jg, h=hx, Jh=Jh, B=jnp.eye(n, dtype=dtype),
        lam=jnp.zeros(mi, dtype), nu=jnp.zeros(me, dtype), z_lo=jnp.zeros(n, dtype), z_hi=jnp.zeros(n, dtype),
        rho=jnp.asarray(1.0, dtype), k=jnp.asarray(0), done=jnp.asarray(False), reason=jnp.asarray(MAX_ITERATIONS),
        stationarity=jnp.asarray(jnp.inf, dtype), feasibility=_violation_inf(gx, hx),
        complementarity=jnp.asarray(jnp.inf, dtype), n_fev=jnp.asarray(1), n_gev=jnp.asarray(1),
        qp_failures=jnp.asarray(0),
        hist_f=nan_hist.at[0].set(fx), hist_viol=nan_hist.at[0].set(_violation_inf(gx, hx)), hist_kkt=nan_hist,
    )

    # bounds as QP rows:  d <= hi - x  and  -d <= x - lo ; infinite bounds become 0 d <= 1
    eye = jnp.eye(n, dtype=dtype)
    A_box = jnp.concatenate([jnp.where(fin_hi[:, None], eye, 0.0), jnp.where(fin_lo[:, None], -eye, 0.0)])

    def body(st: SQPState) -> SQPState:
        b_box = jnp.concatenate([jnp.where(fin_hi, hi - st.x, 1.0), jnp.where(fin_lo, st.x - lo, 1.0)])
        A = jnp.concatenate([st.Jg, A_box])
        b = jnp.concatenate([-st.g, jnp.maximum(b_box, 0.0)])
        qp = solve_qp(st.B, st.grad, A, b, st.Jh, -st.h, tol=opts.qp_tol, max_iter=opts.qp_max_iter)
        d = qp.d
        # keep the full step inside the box (the QP's interior point may overshoot a bound by ~qp_tol)
        d = jnp.clip(st.x + d, lo, hi) - st.x
        lam, z_hi, z_lo = qp.z[:mi], qp.z[mi : mi + n], qp.z[mi + n :]
        z_hi = jnp.where(fin_hi, z_hi, 0.0)
        z_lo = jnp.where(fin_lo, z_lo, 0.0)
        nu = qp.y
        mult_max = jnp.maximum(jnp.max(jnp.abs(lam), initial=0.0), jnp.max(jnp.abs(nu), initial=0.0))
        rho = jnp.maximum(st.rho, 2.0 * mult_max + 1e-6)
        phi0 = st.f + rho * _violation_1(st.g, st.h)
        D = jnp.dot(st.grad, d) - rho * _violation_1(st.g, st.h)

        def merit_ok(x_t, alpha_t):
            ft, gt, ht = values(x_t)
            phi = ft + rho * _violation_1(gt, ht)
            ok = jnp.isfinite(phi) & (phi <= phi0 + 1e-4 * alpha_t * jnp.minimum(D, 0.0) + 1e-14 * (1.0 + jnp.abs(phi0)))
            return ok & jnp.all(jnp.isfinite(gt)) & jnp.all(jnp.isfinite(ht)), gt, ht

        # full step; if rejected, one second-order correction (Maratos effect): with the QP's active rows
        # A_c (equalities, inequalities with lambda > 0) and their values c at x + d,
        # d_c = -A_c^T (A_c A_c^T)^{-1} c, tried at clip(x + d + d_c) before backtracking
        x_full = st.x + d
        ok_full, g_full, h_full = merit_ok(x_full, 1.0)
        act = (lam > 0.0).astype(dtype)
        A_c = jnp.concatenate([st.Jg * act[:, None], st.Jh])
        c_c = jnp.concatenate([g_full * act, h_full])
        pad = jnp.concatenate([1.0 - act, jnp.zeros(me, dtype)])
        G = A_c @ A_c.T + jnp.diag(pad) + 1e-12 * jnp.eye(mi + me, dtype=dtype)
        d_c = -A_c.T @ jnp.linalg.solve(G, c_c)
        x_soc = jnp.clip(x_full + jnp.where(jnp.all(jnp.isfinite(d_c)), d_c, 0.0), lo, hi)
        ok_soc, _, _ = merit_ok(x_soc, 1.0)
        ok_soc = ok_soc & ~ok_full

        def ls_cond(c):
            alpha, j, accepted = c
            return (~accepted) & (j < opts.max_backtracks)

        def ls_body(c):
            alpha, j, accepted = c
            ok, _, _ = merit_ok(st.x + alpha * d, alpha)
            return jnp.where(ok, alpha, 0.5 * alpha), j + 1, ok

        alpha, n_ls, accepted = jax.lax.while_loop(
            ls_cond, ls_body, (jnp.asarray(0.5, dtype), jnp.asarray(0), ok_full | ok_soc)
        )
        alpha = jnp.where(ok_full | ok_soc, 1.0, alpha)
        n_ls = n_ls + 2
        step = jnp.where(ok_soc, x_soc - st.x, jnp.where(accepted, alpha, 0.0) * d)
        x_new = st.x + step
        f1, grad1, g1, Jg1, h1, Jh1 = first_order(x_new)

        # damped BFGS on the Lagrangian gradient with the new multipliers
        gl_old = st.grad + st.Jg.T @ lam + st.Jh.T @ nu
        gl_new = grad1 + Jg1.T @ lam + Jh1.T @ nu
        s_vec, y_vec = step, gl_new - gl_old
        sy = jnp.dot(s_vec, y_vec)
        B0 = jnp.where((st.k == 0) & (sy > 0), (jnp.dot(y_vec, y_vec) / jnp.where(sy > 0, sy, 1.0)) * jnp.eye(n, dtype=dtype), st.B)
        Bs = B0 @ s_vec
        sBs = jnp.dot(s_vec, Bs)
        theta = jnp.where(sy >= 0.2 * sBs, 1.0, 0.8 * sBs / jnp.where(sBs - sy != 0, sBs - sy, 1.0))
        r = theta * y_vec + (1.0 - theta) * Bs
        sr = jnp.dot(s_vec, r)
        update_ok = (sBs > 1e-300) & (sr > 1e-300) & accepted
        B_new = B0 - jnp.outer(Bs, Bs) / jnp.where(update_ok, sBs, 1.0) + jnp.outer(r, r) / jnp.where(update_ok, sr, 1.0)
        B_new = jnp.where(update_ok & jnp.all(jnp.isfinite(B_new)), 0.5 * (B_new + B_new.T), st.B)

        stat, feas, comp = kkt(x_new, grad1, g1, Jg1, h1, Jh1, lam, nu, z_lo, z_hi)
        kkt_res = jnp.maximum(stat, jnp.maximum(feas, comp))
        k = st.k + 1
        converged = (stat <= opts.tol) & (feas <= opts.tol) & (comp <= opts.tol)
        small = jnp.max(jnp.abs(step), initial=0.0) <= 1e-15 * (1.0 + jnp.max(jnp.abs(x_new), initial=0.0))
        reason = jnp.where(
            converged, CONVERGED,
            jnp.where(~accepted, LINE_SEARCH_FAILED, jnp.where(small, SMALL_STEP, MAX_ITERATIONS)),
        )
        done = converged | (~accepted) | small
        return SQPState(
            x=x_new, f=f1, grad=grad1, g=g1, Jg=Jg1, h=h1, Jh=Jh1, B=B_new, lam=lam, nu=nu, z_lo=z_lo, z_hi=z_hi,
            rho=rho, k=k, done=done, reason=reason, stationarity=stat, feasibility=feas, complementarity=comp,
            n_fev=st.n_fev + n_ls + 1, n_gev=st.n_gev + 1, qp_failures=st.qp_failures + (~qp.ok).astype(jnp.int32),
            hist_f=st.hist_f.at[k].set(f1), hist_viol=st.hist_viol.at[k].set(feas), hist_kkt=st.hist_kkt.at[k].set(kkt_res),
        )

    def cond(st: SQPState):
        return (~st.done) & (st.k < opts.max_iter)

    return jax.lax.while_loop(cond, body, state)
