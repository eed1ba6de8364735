"""FitResult: plain data describing a fit (single or batched), printable and serialisable to JSON.

A batched result (from ``fit_batch``/``multistart``) holds the same fields with a leading batch axis
(``batch_shape = (B,)``; ``termination``/``message`` are lists, ``covariance`` an array with NaN for
lanes without one); ``result[i]`` returns the single result of lane i.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Callable

import equinox as eqx
import jax
import numpy as np

from jturbo.errors import FitError
from jturbo.fitting import termination as T
from jturbo.fitting.problem import ParamSpace


def unflatten_numpy(space: ParamSpace, p: np.ndarray):
    """Params pytree with numpy leaves from flat vector(s) p of shape batch + (n_total,)."""
    p = np.asarray(p)
    batch = p.shape[:-1]
    leaves, start = [], 0
    for shape in space.shapes:
        size = int(np.prod(shape, dtype=int))
        leaves.append(p[..., start : start + size].reshape(batch + tuple(shape)))
        start += size
    return eqx.combine(jax.tree_util.tree_unflatten(space.treedef, leaves), space.static)


def _message(code: int, raw_i: dict, space: ParamSpace) -> str:
    msg = T.MESSAGES[int(code)]
    if int(code) == T.SINGULAR:
        v = np.asarray(raw_i["weakest_direction"])
        if v.size and np.any(v != 0):
            names = space.free_names
            order = np.argsort(-np.abs(v))
            top = [f"{names[j]} ({v[j]:+.2f})" for j in order[:3] if abs(v[j]) > 0.1]
            msg += f"; rank {int(raw_i['rank'])} < {space.n_free} free parameters, null direction mostly along " + ", ".join(top)
    if int(code) == T.MAX_STEPS:
        msg += f" ({int(raw_i['n_steps'])} steps)"
    return msg


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if np.isfinite(x) else None
    return x


@dataclass
class FitResult:
    """Result of a fit (see ``docs/fitting_contract.md``).

    Attributes:
        params: fitted parameter pytree, physical units (numpy leaves).
        cost: 0.5 * sum of squared weighted residuals.
        residuals: weighted residual vector at the optimum.
        n_residuals: residuals with nonzero weight (padding excluded).
        n_params: number of free parameter elements.
        n_steps: solver iterations.
        converged: True when a convergence test fired (gtol/rtol/step).
        termination: "gtol", "rtol", "step", "max_steps", "nonfinite", "singular".
        message: human-readable reason.
        covariance: n_params x n_params, s^2 (J^T J)^-1 in physical free-parameter space, or None.
        param_std: pytree like params; fixed parameters 0, NaN without covariance.
        condition_number, rank: of the physical-space Jacobian at the optimum (SVD).
        sigma2: s^2 = 2 cost / dof; dof = n_residuals - n_params.
        timings: {"compile_s", "run_s", "cache_hit"}.
        flat_names: a name per free parameter element (order of ``covariance``).
        method: solver used; extra: method-specific data (ODR: ``x_fit``).
        batch_shape: () for a single fit, (B,) for a batch.
    """

    params: Any
    cost: Any
    residuals: Any
    n_residuals: Any
    n_params: int
    n_steps: Any
    converged: Any
    termination: Any
    message: Any
    covariance: Any
    param_std: Any
    condition_number: Any
    rank: Any
    sigma2: Any
    dof: Any
    timings: dict
    flat_names: list
    method: str = "lm"
    extra: dict = field(default_factory=dict)
    batch_shape: tuple = ()
    _space: Any = field(default=None, repr=False)
    _p_flat: Any = field(default=None, repr=False)
    _raw: Any = field(default=None, repr=False)

    # ------------------------------------------------------------------ construction

    @staticmethod
    def from_raw(raw: dict, space: ParamSpace, method: str, timings: dict, extra: dict | None = None) -> "FitResult":
        """Build from the (numpy) output of :func:`jturbo.fitting.kernel.solve_kernel`."""
        p = np.asarray(raw["p"])
        batch = p.shape[:-1]
        free = np.asarray(space.free_idx, int)
        std_full = np.zeros(p.shape)
        std_full[..., free] = raw["std"]
        codes = np.asarray(raw["termination_code"])
        if batch:
            flat_codes = codes.reshape(-1)
            termination = [T.NAMES[c] for c in flat_codes.tolist()]
            detailed = (T.SINGULAR, T.MAX_STEPS)  # messages that need lane data
            fields = ("weakest_direction", "rank", "n_steps")
            flat = {k: np.asarray(raw[k]).reshape((flat_codes.size,) + np.shape(raw[k])[len(batch):]) for k in fields}
            message = [
                _message(c, {k: flat[k][i] for k in fields}, space) if c in detailed else T.MESSAGES[c]
                for i, c in enumerate(flat_codes.tolist())
            ]
            covariance = np.asarray(raw["covariance"])
        else:
            termination = T.name(codes)
            message = _message(codes, raw, space)
            cov = np.asarray(raw["covariance"])
            covariance = cov if np.all(np.isfinite(cov)) else None

        def scalar(v, typ):
            v = np.asarray(v)
            return v if batch else typ(v)

        return FitResult(
            params=unflatten_numpy(space, p),
            cost=scalar(raw["cost"], float),
            residuals=np.asarray(raw["residuals"]),
            n_residuals=scalar(raw["n_eff"], int),
            n_params=space.n_free,
            n_steps=scalar(raw["n_steps"], int),
            converged=scalar(raw["converged"], bool),
            termination=termination,
            message=message,
            covariance=covariance,
            param_std=unflatten_numpy(space, std_full),
            condition_number=scalar(raw["condition_number"], float),
            rank=scalar(raw["rank"], int),
            sigma2=scalar(raw["sigma2"], float),
            dof=scalar(raw["dof"], int),
            timings=dict(timings),
            flat_names=space.free_names,
            method=method,
            extra=dict(extra or {}),
            batch_shape=tuple(batch),
            _space=space,
            _p_flat=p,
            _raw=raw,
        )

    # ------------------------------------------------------------------ batched access

    def __len__(self) -> int:
        if not self.batch_shape:
            raise TypeError("a single FitResult has no len(); batch_shape is ()")
        return int(self.batch_shape[0])

    def __getitem__(self, i: int) -> "FitResult":
        if not self.batch_shape:
            raise TypeError("a single FitResult cannot be indexed; only batched results (fit_batch, multistart)")
        n = self.batch_shape[0]
        if not -n <= int(i) < n:
            raise IndexError(f"batch index {i} out of range for batch of {n}")
        i = int(i) % n
        raw_i = {k: np.asarray(v)[i] for k, v in self._raw.items()}
        extra = {k: (np.asarray(v)[i] if isinstance(v, np.ndarray) and v.shape[:1] == (n,) else v) for k, v in self.extra.items()}
        timings = dict(self.timings, batch_index=i)
        return FitResult.from_raw(raw_i, self._space, self.method, timings, extra)

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    # ------------------------------------------------------------------ checks

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))

    def raise_if_failed(self) -> "FitResult":
        """Raise :class:`jturbo.errors.FitError` unless the fit (every lane of a batch) converged."""
        if self.batch_shape:
            bad = np.flatnonzero(~np.asarray(self.converged))
            if bad.size:
                i = int(bad[0])
                raise FitError(
                    f"{bad.size} of {len(self)} fits failed; first: lane {i}: {self.termination[i]}: {self.message[i]}"
                )
        elif not self.converged:
            raise FitError(f"fit failed ({self.method}, {self.termination}): {self.message}")
        return self

    def predict_std(self, fn: Callable) -> np.ndarray:
        """Standard deviation of ``fn(params)`` by the delta method (see :func:`delta_method`)."""
        from jturbo.fitting.covariance import delta_method

        return delta_method(fn, self)

    # ------------------------------------------------------------------ output

    def flat_params(self) -> dict:
        """{element name: value} for every parameter element (free and fixed)."""
        names = self._space.names
        p = np.asarray(self._p_flat)
        return {nm: p[..., j] for j, nm in enumerate(names)}

    def to_dict(self) -> dict:
        """JSON-compatible dict (numpy -> lists, non-finite -> None)."""
        names = list(self._space.names)
        p = np.asarray(self._p_flat)
        free = set(self._space.free_idx)
        std = np.asarray(self._raw["std"])
        std_full = np.zeros(p.shape)
        std_full[..., list(self._space.free_idx)] = std
        d = {
            "method": self.method,
            "batch_shape": list(self.batch_shape),
            "params": {nm: p[..., j] for j, nm in enumerate(names)},
            "param_std": {nm: std_full[..., j] for j, nm in enumerate(names)},
            "fixed": [nm for j, nm in enumerate(names) if j not in free],
            "transforms": {nm: self._space.transform_desc[j] for j, nm in enumerate(names)},
            "cost": self.cost,
            "n_residuals": self.n_residuals,
            "n_params": self.n_params,
            "n_steps": self.n_steps,
            "converged": self.converged,
            "termination": self.termination,
            "message": self.message,
            "covariance": self.covariance,
            "condition_number": self.condition_number,
            "rank": self.rank,
            "sigma2": self.sigma2,
            "dof": self.dof,
            "timings": self.timings,
            "flat_names": list(self.flat_names),
            "residuals": self.residuals,
            "extra": self.extra,
        }
        return _jsonable(d)

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), allow_nan=False, **kwargs)

    def summary(self) -> str:
        """Printable multi-line summary."""
        if self.batch_shape:
            conv = np.asarray(self.converged)
            costs = np.asarray(self.cost)
            names, counts = np.unique(np.asarray(self.termination), return_counts=True)
            lines = [
                f"FitResult batch of {len(self)} ({self.method}): {int(conv.sum())} converged",
                "  terminations: " + ", ".join(f"{n} x{c}" for n, c in zip(names, counts)),
                f"  cost: min {np.nanmin(costs):.6g}  median {np.nanmedian(costs):.6g}  max {np.nanmax(costs):.6g}",
                f"  steps: max {int(np.max(self.n_steps))}  mean {float(np.mean(self.n_steps)):.1f}",
                f"  timings: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in self.timings.items()),
            ]
            return "\n".join(lines)
        lines = [
            f"FitResult ({self.method}): {'converged' if self.converged else 'NOT converged'} [{self.termination}] "
            f"after {self.n_steps} steps",
            f"  {self.message}",
            f"  cost {self.cost:.6g}   sigma^2 {self.sigma2:.6g}   dof {self.dof}   residuals {self.n_residuals}",
            (f"  rank {self.rank}/{self.n_params}   condition number {self.condition_number:.3g}" if self.rank >= 0
             else "  covariance/rank not computed (covariance=False)"),
        ]
        p = np.asarray(self._p_flat)
        free = list(self._space.free_idx)
        std = np.asarray(self._raw["std"])
        width = max(len(n) for n in self._space.names)
        for j, nm in enumerate(self._space.names):
            if j in free:
                s = std[free.index(j)]
                lines.append(f"  {nm:<{width}}  {p[j]: .10g}  +/- {s:.3g}")
            else:
                lines.append(f"  {nm:<{width}}  {p[j]: .10g}  (fixed)")
        lines.append(
            "  timings: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in self.timings.items())
        )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()
