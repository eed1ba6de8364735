"""The MLP multistart: starts spread over efficiency weights, successive halving, one compiled program.

Used by :meth:`jturbo.compressor.mlp.CompressorMLP.fit` (the procedure and its numbers are in the
:mod:`jturbo.compressor.mlp` docstring). Set-up (numpy) around :func:`jturbo.compressor.mlp_lm.halving_kernel`
and the elementwise output maps it needs, per point p (padded points carry zero weights w, w_eff)::

    Model II:  r_pr = (Pi(y_0) / Pi_p - 1) w_p,  r_eta = (eta(y_1) - eta_p) w_eff,p w_lane
               (Pi, eta of :func:`jturbo.compressor.mlp.pr_and_eff` / :func:`~jturbo.compressor.mlp.eta_of`)
               score = max(sqrt(sum r_pr^2 / n) / tol_pr, sqrt(sum (r_eta / w_lane)^2 / n_eff) / tol_eff)
    Model I:   r_m = (m_ref y_0 / m_p - 1) w_p,   score = sqrt(sum r_m^2 / n) / tol_flow

(relative errors and efficiency fractions; tolerances as fractions, e.g. 0.005 and 0.015).
"""

from __future__ import annotations

import threading
import time
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor import mlp_lm
from jturbo.compressor.mlp_network import GAMMA, _padded, _positive, eta_of
from jturbo.fitting import termination as T
from jturbo.fitting.problem import build_param_space
from jturbo.fitting.result import FitResult


# ---- output maps (elementwise, one lane; aux as built by point_data) -------------------------------
def out_ii(Y, aux):
    """Model II residuals per point: relative pressure-ratio error and weighted efficiency error."""
    e = (GAMMA - 1.0) / GAMMA
    pr = _positive(1.0 + aux["c"] * Y[:, 0]) ** (1.0 / e)
    r0 = (pr / aux["pr"] - 1.0) * aux["w"]
    r1 = (eta_of(Y[:, 1]) - aux["eff"]) * aux["w_eff"] * aux["lane_w"]
    return jnp.stack([r0, r1], axis=1)


def score_ii(r, aux):
    """max(PR RMS / PR tolerance, efficiency RMS / efficiency tolerance) of one lane's residual vector."""
    P = aux["pr"].shape[0]
    pr_rms = jnp.sqrt(jnp.sum(r[:P] ** 2) / aux["n"])
    eff_rms = jnp.sqrt(jnp.sum((r[P:] / aux["lane_w"]) ** 2) / jnp.maximum(aux["n_eff"], 1.0))
    return jnp.maximum(pr_rms / aux["tol_pr"], jnp.where(aux["n_eff"] > 0, eff_rms / aux["tol_eff"], 0.0))


def out_i(Y, aux):
    """Model I residual per point: relative flow error."""
    return ((aux["m_ref"] * Y[:, 0] / aux["q"] - 1.0) * aux["w"])[:, None]


def score_i(r, aux):
    return jnp.sqrt(jnp.sum(r**2) / aux["n"]) / aux["tol_q"]


def point_data(m, direction: str, params: dict, tolerances: dict) -> tuple[np.ndarray, dict]:
    """(U (P, 2) network inputs of the padded points, aux) for the kernels (points padded like ``_padded``)."""
    d = _padded(m, 1.0)
    ref, c = np.asarray(params["ref"], float), np.asarray(params["line_end"], float)
    s = d["speed"]
    n = float(m.n_points)
    if direction == "II":
        U = np.stack([2.0 * s / ref[0] - 1.0, 2.0 * d["mass_flow"] / (c[0] + c[1] * s) - 1.0], axis=1)
        e = (GAMMA - 1.0) / GAMMA
        w_eff = d["w_eff"]
        aux = {"c": (ref[2] ** e - 1.0) * (s / ref[0]) ** 2, "pr": d["pressure_ratio"], "eff": d["efficiency"],
               "w": d["w"], "w_eff": w_eff, "n": n, "n_eff": float(np.sum(w_eff)),
               "tol_pr": tolerances["pr"], "tol_eff": tolerances["eff"]}
    else:
        U = np.stack([2.0 * s / ref[0] - 1.0, 2.0 * (d["pressure_ratio"] - 1.0) / (ref[2] - 1.0) - 1.0], axis=1)
        aux = {"m_ref": ref[1], "q": d["mass_flow"], "w": d["w"], "n": n, "tol_q": tolerances["flow"]}
    return U, {k: np.asarray(v, float) for k, v in aux.items()}


def make_starts(p0_theta: np.ndarray, lo: np.ndarray, hi: np.ndarray, n_starts: int, seed: int) -> np.ndarray:
    """(n_starts, n) starts: row 0 the seeded initialisation ``p0_theta``, the others uniform in [lo, hi]."""
    rng = np.random.default_rng(seed)
    X = lo + (hi - lo) * rng.random((int(n_starts), p0_theta.size))
    X[0] = p0_theta
    return X


def stages_for(n_starts: int, steps: tuple, keep_fraction: tuple, final_steps: int) -> tuple:
    """Halving stages: all ``n_starts`` lanes run ``steps[0]``; then ``ceil(n keep_fraction[i])`` lanes
    run ``steps[i + 1]`` more; the best lane finally runs up to ``final_steps`` more alone."""
    out = [(int(n_starts), int(steps[0]))]
    for f, s in zip(keep_fraction, steps[1:]):
        out.append((max(1, min(out[-1][0], int(np.ceil(n_starts * f)))), int(s)))
    out.append((1, int(final_steps)))
    return tuple(out)


@lru_cache(maxsize=8)
def _kernel(direction, shape, activation, stages, lane):
    out_fn, score_fn = (out_ii, score_ii) if direction == "II" else (out_i, score_i)
    return mlp_lm.halving_kernel(out_fn, score_fn, shape, activation, stages, lane)


def halving_search(direction: str, shape: tuple, activation: str, X0: np.ndarray, U: np.ndarray, aux: dict,
                   lane_w: np.ndarray | None, stages: tuple, rtol: float, atol: float = 1e-12,
                   gtol: float = 1e-10) -> dict:
    """Run the halving program; numpy dict of every lane's stopping state plus ``timings``."""
    aux = dict(aux)
    lane = ()
    if direction == "II":
        aux["lane_w"] = np.asarray(lane_w, float)
        lane = ("lane_w",)
    fn = _kernel(direction, tuple(shape), activation, tuple(tuple(s) for s in stages), lane)
    args = (jnp.asarray(X0), jnp.asarray(U), {k: jnp.asarray(v) for k, v in aux.items()},
            jnp.asarray(rtol), jnp.asarray(atol), jnp.asarray(gtol))
    t0 = time.perf_counter()
    exe = _compiled(fn, args)
    t1 = time.perf_counter()
    out = jax.block_until_ready(exe(*args))
    t2 = time.perf_counter()
    res = {k: np.asarray(v) for k, v in out.items()}
    res["timings"] = {"compile_s": t1 - t0, "run_s": t2 - t1}
    return res


_EXE: dict = {}
#: compiled programs kept (the oldest is dropped beyond; a dropped one is compiled again when needed)
EXE_KEPT = 32
_LOCK = threading.Lock()  # the lab fits families in parallel threads


def _compiled(fn, args):
    """The compiled executable of ``fn`` for these argument shapes (cached; a few programs per process)."""
    key = (id(fn), tuple((tuple(np.shape(a)), str(getattr(a, "dtype", ""))) for a in jax.tree_util.tree_leaves(args)))
    with _LOCK:
        exe = _EXE.get(key)
    if exe is None:
        exe = fn.lower(*args).compile()
        with _LOCK:
            exe = _EXE.setdefault(key, exe)
            while len(_EXE) > EXE_KEPT:
                _EXE.pop(next(iter(_EXE)))
    return exe


def fit_result(template: dict, free: dict, theta: np.ndarray, cost: float, residuals: np.ndarray, n_steps: int,
               code: int, n_eff: int, timings: dict) -> FitResult:
    """An engine :class:`FitResult` of the winning lane (no covariance: a network has none that means much)."""
    space = build_param_space(template, None, free)
    p = space.flatten_np(template).copy()
    p[np.asarray(space.free_idx, int)] = theta
    n = space.n_free
    nan = np.asarray(np.nan)
    dof = int(n_eff) - n
    raw = {"p": p, "cost": np.asarray(cost), "residuals": np.asarray(residuals), "n_eff": np.asarray(n_eff),
           "n_steps": np.asarray(n_steps), "termination_code": np.asarray(code),
           "converged": np.asarray(code in T.CONVERGED), "covariance": np.full((n, n), np.nan),
           "std": np.full(n, np.nan), "singular_values": np.full(n, np.nan), "weakest_direction": np.zeros(n),
           "rank": np.asarray(-1), "condition_number": nan,
           "sigma2": np.asarray(2.0 * cost / dof if dof > 0 else np.nan), "dof": np.asarray(dof),
           "grad_scaled": nan}
    return FitResult.from_raw(raw, space, "lm", timings)
