"""A compiled engine model served to the SQP kernel through callbacks (value and exact Jacobian).

Why: the SQP kernel (:mod:`jturbo.optimize.sqp`) evaluates the problem at about a dozen places of its
loop (start, full step, second-order correction, backtracking, value-and-gradient, constraint
Jacobian; objective and constraints separately). Tracing the operating-point model (a Newton solve of
the engine with the closed cycle inside, ~50 s to compile its value and ~100 s its Jacobian on a
loaded 2-core CPU) into each of those places multiplies the compile time by that count. Instead the
model is compiled once as ``jit(vmap(value))`` and once as ``jit(vmap(value, jacfwd))`` over a fixed
batch, and the kernel calls them through :func:`jax.pure_callback` wrapped in a :func:`jax.custom_jvp`
whose tangent is ``J(u) du`` -- linear in ``du``, so forward and reverse mode (the kernel's
``value_and_grad`` and ``jacfwd``) both get the exact model Jacobian. The kernel stays vmapped: the
callbacks are batched (``vmap_method="broadcast_all"``) and evaluate all cases of a study at once.

Contract: ``fn(u, p) -> y`` with ``u`` (n,) controls, ``p`` (k,) per-case parameters, ``y`` (m,)
outputs, pure JAX and differentiable in ``u``; derivatives with respect to ``p`` are not provided
(zero tangent). Calls are padded to ``batch`` rows (one compiled program per ``ServedModel``); repeated
calls at the same points (the objective and the constraints at one iterate) are served from a small
cache. ``points_evaluated`` / ``points_differentiated`` count model points (cache hits excluded; the
padding rows excluded).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np


class ServedModel:
    """``fn: ((n,), (k,)) -> (m,)`` compiled once for ``batch`` points, callable inside jit/vmap/grad."""

    def __init__(self, fn: Callable, n: int, k: int, m: int, batch: int, cache_size: int = 8):
        self.fn, self.n, self.k, self.m, self.batch = fn, n, k, m, int(batch)
        self._value = jax.jit(jax.vmap(fn))
        self._value_jac = jax.jit(jax.vmap(lambda u, p: (fn(u, p), jax.jacfwd(fn)(u, p))))
        self._cache: OrderedDict = OrderedDict()
        self._cache_size = cache_size
        self.points_evaluated = 0
        self.points_differentiated = 0
        self.calls = 0
        self.evaluate = self._traceable()

    # ---- host side ---------------------------------------------------------------------------------
    def _padded(self, a: np.ndarray, width: int) -> tuple[np.ndarray, int]:
        a = np.asarray(a, dtype=np.float64).reshape(-1, width)
        rows = a.shape[0]
        if rows > self.batch:
            raise ValueError(f"ServedModel: {rows} points in one call, compiled for at most {self.batch}")
        if rows < self.batch:
            a = np.concatenate([a, np.repeat(a[-1:], self.batch - rows, axis=0)])
        return a, rows

    def _run(self, u, p, with_jac: bool):
        lead = np.shape(u)[:-1]
        key = (with_jac, np.asarray(u).tobytes(), np.asarray(p).tobytes(), lead)
        hit = self._cache.get(key)
        if hit is None and not with_jac:
            hit = self._cache.get((True,) + key[1:])
            hit = None if hit is None else hit[:1]
        if hit is not None:
            return hit
        up, rows = self._padded(u, self.n)
        pp, _ = self._padded(np.broadcast_to(p, lead + (self.k,)), self.k)
        self.calls += 1
        if with_jac:
            y, J = self._value_jac(up, pp)
            self.points_differentiated += rows
            out = (np.asarray(y)[:rows].reshape(lead + (self.m,)), np.asarray(J)[:rows].reshape(lead + (self.m, self.n)))
        else:
            y = self._value(up, pp)
            out = (np.asarray(y)[:rows].reshape(lead + (self.m,)),)
        self.points_evaluated += rows
        self._cache[key] = out
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return out

    def value(self, u, p) -> np.ndarray:
        """Outputs at points ``u`` (..., n) with parameters ``p`` (..., k), host arrays."""
        return self._run(u, p, False)[0]

    def value_and_jacobian(self, u, p) -> tuple[np.ndarray, np.ndarray]:
        return self._run(u, p, True)

    # ---- traceable ---------------------------------------------------------------------------------
    def _traceable(self):
        m, n = self.m, self.n

        def value_cb(u, p):
            return self.value(u, p)

        def jac_cb(u, p):
            return self.value_and_jacobian(u, p)

        @jax.custom_jvp
        def evaluate(u, p):
            shape = jax.ShapeDtypeStruct(u.shape[:-1] + (m,), jnp.float64)
            return jax.pure_callback(value_cb, shape, u, p, vmap_method="broadcast_all")

        @evaluate.defjvp
        def _jvp(primals, tangents):
            u, p = primals
            du, _ = tangents
            shapes = (jax.ShapeDtypeStruct(u.shape[:-1] + (m,), jnp.float64),
                      jax.ShapeDtypeStruct(u.shape[:-1] + (m, n), jnp.float64))
            y, J = jax.pure_callback(jac_cb, shapes, u, p, vmap_method="broadcast_all")
            return y, jnp.einsum("...ij,...j->...i", J, du)

        return evaluate
