"""Tiny synthetic batch problems for the scale-out tests (importable by spawned worker processes).

Residual functions sent to other processes must be module-level functions of an importable module
(docs/scaling.md, "The residual contract"); this module is that for the tests. Every problem has
known parameters, so the tests check recovery against the truth as well as equality across backends.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jturbo.fitting import Positive, SolverOptions


def rational_residual(params, data):
    """Residual of the pole model y = (k1 + k2 x) / (k3 - x) (the form of spec 02's speed-line fit)."""
    x, y = data["x"], data["y"]
    return (params["k1"] + params["k2"] * x) / (params["k3"] - x) - y


def bad_shape_residual(params, data):
    """A residual that breaks the contract (returns a 2-D array): the worker must report it."""
    return jnp.stack([rational_residual(params, data)] * 2)


def rational_truth(n_problems: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    return {
        "k1": rng.uniform(0.5, 1.5, n_problems),
        "k2": rng.uniform(-0.5, 0.5, n_problems),
        "k3": rng.uniform(1.3, 1.8, n_problems),
    }


def rational_problems(n_problems: int, n_points: int = 16, seed: int = 0, noise: float = 0.0):
    """(params0_batched, data_batched, truth): known parameters, perturbed initial guesses.

    k3 lies above the largest x = 1 (the pole is outside the data); optional Gaussian noise on y.
    """
    rng = np.random.default_rng(seed + 1)
    t = rational_truth(n_problems, seed)
    x = np.tile(np.linspace(0.0, 1.0, n_points), (n_problems, 1))
    y = (t["k1"][:, None] + t["k2"][:, None] * x) / (t["k3"][:, None] - x) + noise * rng.standard_normal(x.shape)
    p0 = {"k1": t["k1"] * 1.2, "k2": t["k2"] + 0.1, "k3": t["k3"] + 0.1}
    return p0, {"x": x, "y": y}, t


def case(name: str):
    """(params0_batched, data, fit kwargs, truth broadcast to (B,)) of a named test case.

    * ``plain``: 5 problems (odd: padding on 2 devices/workers), batched data, LM work queue of 2
      lanes (``queue_width=2``: the queue path that large batches take, on a tiny batch).
    * ``masked``: 3 problems, batched weights masking the last 4 points, whose y are corrupted
      (a broken mask would bias the fit), and a Positive transform on k3.
    * ``shared``: one dataset shared by 4 lanes (``data_in_axes=None``), different initial guesses.
    """
    if name == "plain":
        p0, data, t = rational_problems(5, seed=1)
        return p0, data, {"options": SolverOptions(method_options={"queue_width": 2})}, t
    if name == "masked":
        p0, data, t = rational_problems(3, n_points=20, seed=2)
        w = np.ones_like(data["y"])
        w[:, -4:] = 0.0
        data["y"][:, -4:] = 1e3
        return p0, data, {"weights": w, "transform": {"k3": Positive()}}, t
    if name == "shared":
        p0, data, t = rational_problems(1, seed=3)
        data = {"x": data["x"][0], "y": data["y"][0]}
        scale = np.array([0.8, 0.9, 1.1, 1.25])
        p0 = {"k1": t["k1"][0] * scale, "k2": t["k2"][0] + 0.1 * scale, "k3": t["k3"][0] + 0.05 * scale}
        t = {k: np.repeat(v, 4) for k, v in t.items()}
        return p0, data, {"data_in_axes": None}, t
    raise KeyError(name)


CASES = ("plain", "masked", "shared")


def summary(result) -> dict:
    """The numbers compared across backends (JSON-able, floats round-trip exactly)."""
    return {
        "params": {k: np.asarray(v).tolist() for k, v in result.params.items()},
        "cost": np.asarray(result.cost).tolist(),
        "n_steps": np.asarray(result.n_steps).tolist(),
        "termination": list(result.termination),
        "param_std": {k: np.asarray(v).tolist() for k, v in result.param_std.items()},
    }


def linear_residual(params, data):
    """Residual of a linear model with many coefficients, A c - y (17 of them: LM uses LAPACK)."""
    return data["A"] @ params["c"] - data["y"]


def linear_problems(n_problems: int = 2, n_coef: int = 17, n_points: int = 24, seed: int = 4):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n_problems, n_points, n_coef))
    c = rng.standard_normal((n_problems, n_coef))
    return {"c": np.zeros((n_problems, n_coef))}, {"A": A, "y": np.einsum("bij,bj->bi", A, c)}, {"c": c}
