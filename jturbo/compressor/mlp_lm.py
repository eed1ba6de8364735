"""Batched Levenberg–Marquardt for the MLP families: analytic Jacobian, per-lane weights, successive halving.

The solver is the engine's (:func:`jturbo.fitting.levenberg_marquardt.lm_init` / :func:`lm_step`: damping,
scaling, acceptance and termination unchanged); this module supplies

* :class:`NetworkOps`, the engine's dense Jacobian operations (:class:`DenseOps`) with ``linearize``
  written out for the one-hidden-layer network, spec (M39) ``y = W2^T f(W1^T u + b1) + b2``: the inputs
  ``u`` of every point do not depend on the coefficients, so with ``a = W1^T u + b1``, ``h = f(a)``,
  ``D = f'(a)`` (tanh: ``1 - h^2``; logistic: ``h (1 - h)``)::

      dy_k/dW1[i, j] = W2[j, k] D_j u_i    dy_k/db1[j] = W2[j, k] D_j    dy_k/dW2[j, l] = h_j d_kl
      dy_k/db2[l] = d_kl

  and the residual of output k is an elementwise map ``r_k = g_k(y_k)`` (relative pressure-ratio or flow
  error, weighted efficiency error), so ``dr_k/dtheta = g_k'(y_k) dy_k/dtheta`` (``g_k'`` by forward-mode
  differentiation of the scalar map), much cheaper than ``jacfwd`` of the whole residual. The solver
  never forms J: :func:`normal_equations` builds ``J^T J``, ``J^T r`` and ``|r|^2`` block by block from
  the per-point factors (first layer ``u~ (x) a_k``, second layer ``g_k [h, 1]``), a third of the products
  of ``[J r]^T [J r]`` (timings: docs/notes/compressor_mlp.md); :func:`rows_and_jacobian` is the explicit
  Jacobian (tests, diagnostics).
* :func:`halving_kernel`: ONE compiled program that runs every lane (start) for ``stages[0].steps``
  LM steps, keeps the ``stages[1].keep`` lanes with the smallest tolerance score
  ``max_k(RMS_k / tolerance_k)`` and continues them (their LM state, damping included, carries on)
  for ``stages[1].steps`` more, and so on (successive halving); the last stage is usually one lane run to
  convergence. Each lane has its own efficiency weight (``lane_w``). Every lane's state when it stopped
  (the end of the last stage it took part in) is returned: ``cost``, ``residuals``, ``n_steps``,
  ``termination_code``, ``stage`` (index of the last stage it ran in).

Flat coefficient layout (``ravel_pytree`` order of the free leaves ``W1, W2, b1, b2``):
``theta = [W1 (nu x nn, row-major), W2 (nn x ny, row-major), b1 (nn), b2 (ny)]``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jturbo.fitting import termination as T
from jturbo.fitting.levenberg_marquardt import DenseNormal, DenseOps, LMOptions, lm_init, lm_step


class Stage(NamedTuple):
    """``keep`` lanes (the best by score of the previous stage) run ``steps`` more LM steps."""

    keep: int
    steps: int


def split(theta, n_in: int, hidden: int, n_out: int) -> dict:
    """The network dict ``{W1, W2, b1, b2}`` of a flat coefficient vector (module docstring layout)."""
    i = 0
    out = {}
    for name, shape in (("W1", (n_in, hidden)), ("W2", (hidden, n_out)), ("b1", (hidden,)), ("b2", (n_out,))):
        size = int(np.prod(shape))
        out[name] = theta[..., i: i + size].reshape(theta.shape[:-1] + shape)
        i += size
    return out


def join(net: dict) -> np.ndarray:
    """Flat coefficient vector of a network dict (numpy; inverse of :func:`split`)."""
    return np.concatenate([np.ravel(np.asarray(net[k], float)) for k in ("W1", "W2", "b1", "b2")])


def activation_and_slope(a, activation: str):
    """(g(a), g'(a)) of the hidden units: tanh (g' = 1 - g²) or the logistic sigmoid (g' = g (1 - g))."""
    if activation == "tanh":
        h = jnp.tanh(a)
        return h, 1.0 - h * h
    h = jax.nn.sigmoid(a)
    return h, h * (1.0 - h)


def network_jacobian(theta, U, n_in: int, hidden: int, n_out: int, activation: str):
    """(Y (P, ny), dY (P, ny, n_theta)) of the network at the inputs U (P, nu) (module docstring)."""
    net = split(theta, n_in, hidden, n_out)
    H, D = activation_and_slope(U @ net["W1"] + net["b1"], activation)
    Y = H @ net["W2"] + net["b2"]
    P = U.shape[0]
    eye = jnp.eye(n_out)
    WD = D[:, None, :] * net["W2"].T[None, :, :]                       # (P, ny, nn): W2[j,k] D_j
    dW1 = U[:, None, :, None] * WD[:, :, None, :]                      # (P, ny, nu, nn)
    dW2 = H[:, None, :, None] * eye[None, :, None, :]                  # (P, ny, nn, ny)
    db2 = jnp.broadcast_to(eye[None], (P, n_out, n_out))
    dY = jnp.concatenate([dW1.reshape(P, n_out, -1), dW2.reshape(P, n_out, -1), WD, db2], axis=2)
    return Y, dY


def rows_and_jacobian(theta, U, out_fn, aux, n_in, hidden, n_out, activation):
    """Residual r (ny P,: output 0 of every point, then output 1 ...) and its Jacobian (ny P, n_theta);
    ``out_fn(Y, aux) -> R`` (P, ny) maps the outputs elementwise to residuals."""
    Y, dY = network_jacobian(theta, U, n_in, hidden, n_out, activation)
    R, dR = jax.jvp(lambda y: out_fn(y, aux), (Y,), (jnp.ones_like(Y),))
    J = dR[:, :, None] * dY
    return R.T.reshape(-1), jnp.transpose(J, (1, 0, 2)).reshape(-1, theta.shape[-1])


def rows_only(theta, U, out_fn, aux, n_in, hidden, n_out, activation):
    net = split(theta, n_in, hidden, n_out)
    act = jnp.tanh if activation == "tanh" else jax.nn.sigmoid
    Y = act(U @ net["W1"] + net["b1"]) @ net["W2"] + net["b2"]
    return out_fn(Y, aux).T.reshape(-1)


@lru_cache(maxsize=128)
def _block_order(n_in: int, hidden: int, n_out: int) -> np.ndarray:
    """Flat-layout index of every coefficient in the block order of :func:`normal_equations`:
    first layer ``(i, j)`` for i = 0..n_in (i = n_in: the bias b1), then per output k its second layer
    ``W2[0..hidden-1, k], b2[k]``."""
    nw1, nw2 = n_in * hidden, hidden * n_out
    first = [i * hidden + j if i < n_in else nw1 + nw2 + j for i in range(n_in + 1) for j in range(hidden)]
    second = [nw1 + m * n_out + k if m < hidden else nw1 + nw2 + hidden + k
              for k in range(n_out) for m in range(hidden + 1)]
    return np.asarray(first + second)


def normal_equations(theta, U, out_fn, aux, n_in, hidden, n_out, activation):
    """(|r|^2, J^T J, J^T r) of the network residual without forming J (module docstring Jacobian).

    With ``u~ = [u, 1]``, ``g_k = dr_k/dy_k`` and ``a_k = g_k W2[:, k] D`` per point, the row of output k is
    ``[u~ (x) a_k | g_k [h, 1] at output k's second-layer block]``; so ``J^T J`` is, per block,
    ``sum_p (u~ u~^T) (x) (sum_k a_k a_k^T)`` (first layer), ``sum_p (u~ (x) a_k) g_k [h, 1]^T`` (first x
    second layer of output k) and ``sum_p g_k^2 [h, 1] [h, 1]^T`` (second layer of output k; zero between
    outputs): about a third of the products of ``[J r]^T [J r]`` and no (points x outputs x coefficients)
    array (the batched multistart's normal equations were two thirds of its step time). Returned in the flat
    coefficient layout (module docstring); equal to ``[J r]^T [J r]`` of :func:`rows_and_jacobian` to rounding.
    """
    net = split(theta, n_in, hidden, n_out)
    H, D = activation_and_slope(U @ net["W1"] + net["b1"], activation)
    Y = H @ net["W2"] + net["b2"]
    R, G = jax.jvp(lambda y: out_fn(y, aux), (Y,), (jnp.ones_like(Y),))          # (P, ny) residuals, slopes
    P = U.shape[0]
    ones = jnp.ones((P, 1), U.dtype)
    Ut = jnp.concatenate([U, ones], axis=1)                                        # (P, nu + 1)
    A = G[:, :, None] * net["W2"].T[None, :, :] * D[:, None, :]                    # (P, ny, nn): a_k
    S = G[:, :, None] * jnp.concatenate([H, ones], axis=1)[:, None, :]              # (P, ny, nn + 1)
    nf = (n_in + 1) * hidden
    AA = jnp.einsum("pkj,pkl->pjl", A, A)
    B_ff = jnp.einsum("pa,pb,pjl->ajbl", Ut, Ut, AA).reshape(nf, nf)
    B_fs = jnp.einsum("pa,pkj,pkm->kajm", Ut, A, S).reshape(n_out, nf, hidden + 1)
    B_ss = jnp.einsum("pkm,pkn->kmn", S, S)
    g_f = jnp.einsum("pa,pkj,pk->aj", Ut, A, R).reshape(nf)
    g_s = jnp.einsum("pkm,pk->km", S, R).reshape(-1)
    upper = jnp.concatenate([B_ff] + [B_fs[k] for k in range(n_out)], axis=1)
    lower = jnp.concatenate([jnp.transpose(B_fs, (0, 2, 1)).reshape(-1, nf),
                             jax.scipy.linalg.block_diag(*[B_ss[k] for k in range(n_out)])], axis=1)
    B = jnp.concatenate([upper, lower], axis=0)
    g = jnp.concatenate([g_f, g_s])
    rr = jnp.sum(R * R)
    inv = np.argsort(_block_order(n_in, hidden, n_out))                          # flat index -> block index
    return rr, B[inv][:, inv], g[inv]


class NetworkOps(DenseOps):
    """:class:`DenseOps` with the analytic network normal equations; ``args = (U, aux)`` of one lane."""

    def __init__(self, out_fn, shape: tuple, activation: str):
        super().__init__(lambda x, a: rows_only(x, a[0], out_fn, a[1], *shape, activation), "cholesky")
        self.out_fn, self.shape, self.activation = out_fn, shape, activation

    def linearize(self, x, args):
        rr, JtJ, Jtr = normal_equations(x, args[0], self.out_fn, args[1], *self.shape, self.activation)
        return 0.5 * rr, DenseNormal(JtJ, Jtr)


def _run_stage(lane_step, states, args, budget, lane_axes):
    """Vmapped LM steps until every lane has terminated (the stage's step ``budget`` included).

    ``lane_step(state, args, budget)`` is ONE jitted function shared by all stages: its per-lane trace is
    reused, each stage only batches it to its lane count (tracing the step under every stage's vmap was
    most of the halving program's trace time)."""
    step = jax.vmap(lane_step, in_axes=(0, lane_axes, None))

    def body(s):
        new = step(s, args, budget)
        keep = s.termination_code == T.RUNNING
        return jax.tree_util.tree_map(lambda a, b: jnp.where(keep.reshape((-1,) + (1,) * (a.ndim - 1)), a, b),
                                      new, s)

    return lax.while_loop(lambda s: jnp.any(s.termination_code == T.RUNNING), body, states)


@lru_cache(maxsize=32)
def halving_kernel(out_fn, score_fn, shape: tuple, activation: str, stages: tuple, lane_data: tuple):
    """The jitted successive-halving program (module docstring).

    ``out_fn(Y, aux)``: residuals of the outputs; ``score_fn(r, aux) -> score`` of one lane's residual
    vector (smaller is better); ``lane_data``: the keys of ``aux`` that carry a lane axis (the others are
    shared). Signature of the returned function: ``(X0 (B, n), U (P, nu), aux, tols) -> dict``.
    """
    stages = tuple(Stage(*s) for s in stages)

    def program(X0, U, aux, rtol, atol, gtol):
        B = X0.shape[0]
        lane_axes = (None, {k: (0 if k in lane_data else None) for k in aux})
        ops = NetworkOps(out_fn, shape, activation)

        def opts(max_steps):
            return LMOptions(max_steps=max_steps, rtol=rtol, atol=atol, gtol=gtol, linear_solver="cholesky")

        lane_step = jax.jit(lambda s, a, budget: lm_step(ops, s, a, opts(budget)))

        def rows(x, a):
            return rows_only(x, U, out_fn, a, *shape, activation)

        states = jax.vmap(lambda x, a: lm_init(ops, x, (U, a), opts(0)), in_axes=(0, lane_axes[1]))(X0, aux)
        idx = jnp.arange(B)
        lane_aux = aux
        n_rows = shape[2] * U.shape[0]
        out = {"x": X0, "cost": jnp.full(B, jnp.inf), "residuals": jnp.zeros((B, n_rows)),
               "n_steps": jnp.zeros(B, jnp.int32), "termination_code": jnp.full(B, T.RUNNING, jnp.int32),
               "stage": jnp.zeros(B, jnp.int32), "score": jnp.full(B, jnp.inf)}
        budget = 0
        for k, st in enumerate(stages):
            if k > 0:
                score = out["score"][idx]
                order = jnp.argsort(jnp.where(jnp.isfinite(score), score, jnp.inf))[: st.keep]
                idx = idx[order]
                states = jax.tree_util.tree_map(lambda a: a[order], states)
                lane_aux = {key: (v[order] if key in lane_data else v) for key, v in lane_aux.items()}
                # lanes stopped by the previous stage's step budget run on; converged ones stay frozen
                code = jnp.where(states.termination_code == T.MAX_STEPS, T.RUNNING, states.termination_code)
                states = states._replace(termination_code=code)
            budget += int(st.steps)
            states = _run_stage(lane_step, states, (U, lane_aux), jnp.asarray(budget, jnp.int32), lane_axes)
            r = jax.vmap(rows, in_axes=(0, lane_axes[1]))(states.x, lane_aux)
            sc = jax.vmap(score_fn, in_axes=(0, lane_axes[1]))(r, lane_aux)
            cost = 0.5 * jnp.sum(r * r, axis=1)
            sc = jnp.where(jnp.isfinite(cost), sc, jnp.inf)
            for key, v in (("x", states.x), ("cost", cost), ("residuals", r), ("n_steps", states.n_steps),
                           ("termination_code", states.termination_code), ("score", sc),
                           ("stage", jnp.full(idx.shape, k, jnp.int32))):
                out[key] = out[key].at[idx].set(v)
        out["final"] = idx
        return out

    return jax.jit(program)
