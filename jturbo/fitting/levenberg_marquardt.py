"""Levenberg-Marquardt in pure JAX (``lax.while_loop``), vmappable, float64.

Minimises F(x) = 0.5 |r(x)|^2. Each iteration solves the damped, Marquardt-scaled normal equations

    (J^T J + lam * D^2) h = -J^T r,          D^2 = diag(d2),  d2_i = max over iterations of |J_i|^2

(Moré 1978: the scaling is the running maximum of the column norms, so the method is invariant to
the units of each parameter; a column that is identically zero gets d2_i = 1). The solve is done in
the scaled variable y = D h, i.e. on (Js^T Js + lam I) y = -Js^T r with Js = J D^-1 (unit diagonal,
well conditioned), by Cholesky (LAPACK for single solves, written out element by element inside
batched kernels for n <= 12: ``linear_solver="auto"``) or by QR of the augmented system
[Js; sqrt(lam) I] y = [-r; 0] (``linear_solver="qr"``). A Cholesky failure produces a non-finite
step, which is simply rejected: the damping then grows until the matrix is numerically positive
definite.

Damping follows Nielsen (1999): with gain ratio rho = (F(x) - F(x + h)) / (L(0) - L(h)),
L(0) - L(h) = -g.h - 0.5 |J h|^2 (the Gauss-Newton model's predicted decrease), a step is accepted
when rho > 1e-4 and the new residual and Jacobian are finite; then lam *= max(decrease, 1 - (2 rho - 1)^3)
and nu = 2, otherwise lam *= nu, nu *= 2. The initial damping is lam0 = tau (scaled space, where
diag(Js^T Js) = 1 at x0, i.e. Nielsen's tau * max diag(J^T J)). Defaults tau = 1e-6, decrease = 0.1
(Nielsen's 1e-3 and 1/3 over-damp the weak directions of correlated parameters: on the benchmark's
rational speed-line fits they took 1.7x MINPACK's iterations from the same start, these take 1.0x).

Termination (first that holds; codes in :mod:`jturbo.fitting.termination`):

* ``gtol``: max_i |J_i^T r| / (|J_i| |r|) <= gtol (MINPACK's scale-free cosine; 0 when r = 0);
* ``rtol``: on an accepted step, actual and predicted cost decrease both <= rtol * F;
* ``step``: |h_i| <= atol + rtol * |x_i| for every i, on an accepted step or on a rejected finite one
  (round-off stagnation);
* ``nonfinite``: residual/Jacobian not finite at x0, or the only tiny steps left lead to non-finite
  residuals (stuck on the edge of the model's domain);
* ``max_steps``: the iteration cap (``converged`` is False).

``loop="while"`` (default) runs ``lax.while_loop`` until the lane terminates; ``unroll=k`` executes k
masked iterations per loop trip. ``loop="fixed"`` runs exactly ``budget`` masked iterations with
``lax.fori_loop`` (a fixed iteration budget with a convergence mask; terminated lanes are frozen).
Under ``vmap`` both give identical per-lane results; which is faster is measured in
``benchmarks/batch_fit.py`` (see ``docs/fitting.md``). Batches of fits do better still with the work
queue of :func:`jturbo.fitting.kernel.batch_kernel`, built from :func:`lm_init` and :func:`lm_step`.

The core :func:`lm_core` is written against a small "Jacobian operations" interface so that the ODR
solver (:mod:`jturbo.fitting.odr`) reuses it with a block-structured Jacobian.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jax.scipy.linalg import solve_triangular

from jturbo.fitting import termination as T
from jturbo.fitting.problem import value_and_jacobian

_ACCEPT_RHO = 1e-4
_LAM_MAX = 1e32
_LAM_MIN = 1e-32


class LMOptions(NamedTuple):
    """Options of :func:`lm_solve`. Tolerances and ``max_steps`` may be traced values (no recompile);
    ``loop``, ``unroll``, ``budget`` and ``linear_solver`` are static."""

    max_steps: Any = 200
    rtol: Any = 1e-10
    atol: Any = 1e-12
    gtol: Any = 1e-10
    tau: Any = 1e-6
    decrease: Any = 0.1
    loop: str = "while"
    unroll: int = 1
    budget: int | None = None
    linear_solver: str = "auto"


class LMState(NamedTuple):
    """Solver state; the final one is returned by :func:`lm_solve` (every field is an array).

    ``normal`` holds the normal-equation data of the current point in the representation of the
    Jacobian operations (dense: J^T J and J^T r; see :class:`DenseOps`).
    """

    x: Any
    normal: Any
    g: Any
    cost: Any
    lam: Any
    nu: Any
    d2: Any
    n_steps: Any
    n_accepted: Any
    grad_scaled: Any
    termination_code: Any
    converged: Any


def is_converged(code):
    """True for the codes that mean convergence (gtol, rtol, step)."""
    return (code == T.GTOL) | (code == T.RTOL) | (code == T.STEP)


# ----------------------------------------------------------------------------- dense Jacobian ops

#: in batched solves with up to this many unknowns the Cholesky factorisation is unrolled into scalar
#: operations (XLA fuses them across the batch; LAPACK's per-matrix calls are ~6x slower for 256 9x9
#: systems on CPU). Single solves use LAPACK: the unrolled code compiles ~2x slower at n = 12.
UNROLL_MAX_N = 12

LINEAR_SOLVERS = ("auto", "cholesky", "cholesky_unrolled", "qr")


def resolve_linear_solver(name: str, n: int, batched: bool) -> str:
    """``"auto"`` -> ``"cholesky_unrolled"`` for batched solves with n <= UNROLL_MAX_N, else ``"cholesky"``."""
    if name not in LINEAR_SOLVERS:
        raise ValueError(f"linear_solver must be one of {LINEAR_SOLVERS}, got {name!r}")
    if name == "auto":
        return "cholesky_unrolled" if batched and n <= UNROLL_MAX_N else "cholesky"
    return name


def cholesky_solve_damped(A, b, lam, unrolled: bool = False):
    """Solve (A + lam I) y = b for symmetric positive semi-definite A (NaN if not PD).

    ``unrolled=True`` writes the factorisation out element by element (fast under ``vmap``, slower to
    compile: use it for batches and n <= UNROLL_MAX_N); otherwise LAPACK.
    """
    n = A.shape[-1]
    if unrolled:
        return _unrolled_cholesky_solve(A, b, lam)
    L = jnp.linalg.cholesky(A + lam * jnp.eye(n, dtype=A.dtype))
    z = solve_triangular(L, b, lower=True)
    return solve_triangular(L.T, z, lower=False)


def _unrolled_cholesky_solve(A, b, lam):
    """Cholesky A + lam I = L L^T and two triangular solves, written out element by element."""
    n = A.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = jnp.sqrt(A[j, j] + lam - sum((L[j][k] ** 2 for k in range(j)), 0.0))
        L[j][j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), 0.0)) * inv
    z = [None] * n
    for i in range(n):
        z[i] = (b[i] - sum((L[i][k] * z[k] for k in range(i)), 0.0)) / L[i][i]
    y = [None] * n
    for i in reversed(range(n)):
        y[i] = (z[i] - sum((L[k][i] * y[k] for k in range(i + 1, n)), 0.0)) / L[i][i]
    return jnp.stack(y)


class DenseNormal(NamedTuple):
    """Normal-equation data of a dense Jacobian: A = J^T J (n x n), g = J^T r; J and r kept for QR."""

    A: Any
    g: Any
    J: Any = None
    r: Any = None


class DenseOps:
    """Jacobian operations for a dense m x n Jacobian.

    ``linearize`` evaluates r and J (:func:`value_and_jacobian`) and forms [J r]^T [J r] in one
    product, giving J^T J, J^T r and |r|^2 in a single pass over J. Everything the iteration needs
    afterwards is n x n, so the loop carries no m x n array (except for ``linear_solver="qr"``).
    """

    def __init__(self, fun: Callable, linear_solver: str = "auto"):
        self.fun = fun
        # "auto" here (outside a batched kernel, which resolves it itself) means LAPACK Cholesky
        self.linear_solver = resolve_linear_solver(linear_solver, 0, batched=False)

    def linearize(self, x, args):
        """(cost, normal) at x."""
        r, J = value_and_jacobian(self.fun, x, args)
        Jr = jnp.concatenate([J, r[:, None]], axis=1)
        M = Jr.T @ Jr
        n = J.shape[1]
        A, g, rr = M[:n, :n], M[:n, n], M[n, n]
        keep = self.linear_solver == "qr"
        return 0.5 * rr, DenseNormal(A, g, J if keep else None, r if keep else None)

    def normal_shape(self, x, args):
        """Shapes of :meth:`linearize`'s normal data without tracing the Jacobian (``lm_init`` needs only
        shapes: tracing the residual and its Jacobian once more just for them doubled the trace time)."""
        n = x.shape[0]
        f64 = jnp.float64
        if self.linear_solver != "qr":
            return DenseNormal(jax.ShapeDtypeStruct((n, n), f64), jax.ShapeDtypeStruct((n,), f64))
        m = jax.eval_shape(self.fun, x, args).shape[0]
        return DenseNormal(jax.ShapeDtypeStruct((n, n), f64), jax.ShapeDtypeStruct((n,), f64),
                           jax.ShapeDtypeStruct((m, n), f64), jax.ShapeDtypeStruct((m,), f64))

    @staticmethod
    def gradient(N: DenseNormal):
        return N.g

    @staticmethod
    def diag(N: DenseNormal):
        return jnp.diagonal(N.A)

    @staticmethod
    def quad(N: DenseNormal, h):
        """|J h|^2 = h^T A h."""
        return jnp.dot(h, N.A @ h)

    @staticmethod
    def all_finite(N: DenseNormal):
        return jnp.all(jnp.isfinite(N.A))

    def solve(self, N: DenseNormal, lam, d2):
        """h solving (J^T J + lam diag(d2)) h = -g, in the scaled variable y = sqrt(d2) h."""
        s = jnp.sqrt(d2)
        if self.linear_solver in ("cholesky", "cholesky_unrolled"):
            As = N.A / (s[:, None] * s[None, :])
            y = cholesky_solve_damped(As, -N.g / s, lam, unrolled=self.linear_solver == "cholesky_unrolled")
        else:
            Js = N.J / s
            n = Js.shape[1]
            aug = jnp.concatenate([Js, jnp.sqrt(lam) * jnp.eye(n, dtype=Js.dtype)], axis=0)
            rhs = jnp.concatenate([-N.r, jnp.zeros(n, dtype=Js.dtype)])
            Q, R = jnp.linalg.qr(aug, mode="reduced")
            y = solve_triangular(R, Q.T @ rhs, lower=False)
        return y / s


# ----------------------------------------------------------------------------- core


def _scaled_gradient(ops, N, g, cost):
    col = jnp.sqrt(ops.diag(N))
    rnorm = jnp.sqrt(2.0 * cost)
    denom = col * rnorm
    ratio = jnp.where(denom > 0, jnp.abs(g) / jnp.where(denom > 0, denom, 1.0), 0.0)
    return jnp.max(ratio)


def _initial_d2(ops, N):
    d2 = ops.diag(N)
    return jnp.where(jnp.isfinite(d2) & (d2 > 0), d2, 1.0)


def lm_init(ops, x0, args, options: LMOptions) -> LMState:
    """State *before* the first evaluation (``n_steps = -1``).

    The residual and Jacobian at x0 are evaluated by the first trip through :func:`lm_step` (a zero
    step), so their code is emitted once, inside the loop: this roughly halves the compiled program.
    """
    x0 = jnp.asarray(x0, jnp.float64)
    shape_of = getattr(ops, "normal_shape", None)
    N_shape = shape_of(x0, args) if shape_of is not None else jax.eval_shape(lambda x: ops.linearize(x, args)[1], x0)
    N0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), N_shape)
    n = x0.shape[0]
    code = jnp.asarray(T.RUNNING, jnp.int32)
    return LMState(
        x=x0,
        normal=N0,
        g=jnp.zeros(n),
        cost=jnp.asarray(jnp.inf),
        lam=jnp.asarray(options.tau, jnp.float64),
        nu=jnp.asarray(2.0, jnp.float64),
        d2=jnp.ones(n),
        n_steps=jnp.asarray(-1, jnp.int32),
        n_accepted=jnp.asarray(0, jnp.int32),
        grad_scaled=jnp.asarray(jnp.inf),
        termination_code=code,
        converged=is_converged(code),
    )


def lm_step(ops, s: LMState, args, options: LMOptions) -> LMState:
    """One Levenberg-Marquardt iteration (trial step, accept/reject, damping update, tests).

    On the first trip (``n_steps == -1``) the step is zero: it evaluates x0 and only checks
    finiteness, the gradient test and ``max_steps <= 0``.
    """
    first = s.n_steps < 0
    h = ops.solve(s.normal, s.lam, s.d2)
    h_finite = jnp.all(jnp.isfinite(h))
    h = jnp.where(h_finite & ~first, h, 0.0)
    x_new = s.x + h
    cost_new, N_new = ops.linearize(x_new, args)
    pred = -jnp.dot(s.g, h) - 0.5 * ops.quad(s.normal, h)
    actual = s.cost - cost_new
    trial_finite = h_finite & jnp.isfinite(cost_new) & ops.all_finite(N_new)
    rho = actual / jnp.where(pred > 0, pred, 1.0)
    accept = trial_finite & (pred > 0) & (rho > _ACCEPT_RHO)
    accept = jnp.where(first, jnp.isfinite(cost_new) & ops.all_finite(N_new), accept)

    lam_acc = s.lam * jnp.maximum(options.decrease, 1.0 - (2.0 * rho - 1.0) ** 3)
    lam_rej = s.lam * s.nu
    lam = jnp.clip(jnp.where(accept, lam_acc, lam_rej), _LAM_MIN, _LAM_MAX)
    lam = jnp.where(first, s.lam, lam)
    nu = jnp.where(accept | first, 2.0, jnp.minimum(2.0 * s.nu, 1e16))

    def sel(a, b):
        return jax.tree_util.tree_map(lambda u, v: jnp.where(accept, u, v), a, b)

    x = sel(x_new, s.x)
    N = sel(N_new, s.normal)
    cost = sel(cost_new, s.cost)
    g = ops.gradient(N)
    d2 = jnp.where(first, _initial_d2(ops, N_new), sel(jnp.maximum(s.d2, ops.diag(N_new)), s.d2))
    n_steps = s.n_steps + 1

    gs = _scaled_gradient(ops, N, g, cost)
    conv_g = gs <= options.gtol
    conv_r = accept & (actual <= options.rtol * s.cost) & (pred <= options.rtol * s.cost) & ~first
    small = h_finite & jnp.all(jnp.abs(h) <= options.atol + options.rtol * jnp.abs(s.x)) & ~first
    conv_x = small & (accept | trial_finite)
    stuck = (small & ~trial_finite & ~accept) | (first & ~accept)
    code = jnp.where(
        stuck,
        T.NONFINITE,
        jnp.where(
            conv_g,
            T.GTOL,
            jnp.where(
                conv_r,
                T.RTOL,
                jnp.where(conv_x, T.STEP, jnp.where(n_steps >= options.max_steps, T.MAX_STEPS, T.RUNNING)),
            ),
        ),
    ).astype(jnp.int32)
    return LMState(
        x=x,
        normal=N,
        g=g,
        cost=cost,
        lam=lam,
        nu=nu,
        d2=d2,
        n_steps=n_steps,
        n_accepted=s.n_accepted + (accept & ~first).astype(jnp.int32),
        grad_scaled=gs,
        termination_code=code,
        converged=is_converged(code),
    )


def run_loop(step: Callable, init, options, extra_trips: int = 0) -> Any:
    """Drive ``step`` until ``termination_code != RUNNING`` (while or fixed-budget loop, see module doc).

    ``extra_trips``: trips added to a fixed budget (1 for LM, whose first trip evaluates the start).
    """

    def masked(s):
        new = step(s)
        keep = s.termination_code == T.RUNNING
        return jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), new, s)

    if options.loop == "while":
        k = int(options.unroll)
        if k < 1:
            raise ValueError(f"unroll must be >= 1, got {k}")

        def body(s):
            for _ in range(k):
                s = masked(s)
            return s

        return lax.while_loop(lambda s: s.termination_code == T.RUNNING, body, init)
    if options.loop == "fixed":
        budget = options.budget if options.budget is not None else options.max_steps
        if not isinstance(budget, int):
            raise ValueError("loop='fixed' needs a static integer budget (options.budget or max_steps)")
        return lax.fori_loop(0, budget + extra_trips, lambda i, s: masked(s), init)
    raise ValueError(f"loop must be 'while' or 'fixed', got {options.loop!r}")


def lm_core(ops, x0, args, options: LMOptions = LMOptions()) -> LMState:
    """Levenberg-Marquardt on any Jacobian representation ``ops`` (see :class:`DenseOps`)."""
    init = lm_init(ops, x0, args, options)
    # one extra trip in a fixed budget: the first evaluates the initial point (see lm_init)
    return run_loop(lambda s: lm_step(ops, s, args, options), init, options, extra_trips=1)


def lm_solve(fun: Callable, x0, args=None, options: LMOptions = LMOptions()) -> LMState:
    """Minimise 0.5 |fun(x, args)|^2 over a flat float64 vector x (pure, jittable, vmappable).

    Returns the final :class:`LMState` (fields ``x``, ``cost``, ``n_steps``, ``termination_code``,
    ``converged``; codes in :mod:`jturbo.fitting.termination`).
    """
    return lm_core(DenseOps(fun, options.linear_solver), x0, args, options)
