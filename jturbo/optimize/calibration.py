"""Declarative calibration problems: named controls, an objective and constraints on named model outputs.

A *model* is a JAX function ``model(controls: dict[str, scalar], params) -> dict[str, scalar]`` that
reads the controls it names in ``model_controls``. A spec (a dict, e.g. ``tomllib.load`` of a
STUDY.toml) says which of them are optimised, within which bounds, and what is minimised subject to
which limits::

    [objective]
    output = "NO"           # a model output
    sense = "min"           # or "max"
    # scale = 1.0           # default: |objective at the base calibration| of each case

    [controls.EGR]          # an optimised control (a name from model_controls)
    lower = 0.0
    upper = 0.4
    scale = 0.05            # default: upper - lower

    [[constraints]]
    name = "soot"           # default: the output name
    output = "soot"
    type = "<="             # value <= limit ; ">=": value >= limit ; "band": |value - ref| <= tol
    limit = 1.05
    relative = true         # <=/>=: limit is a factor on the base value ; band: tol is a fraction of |ref|
    # scale = ...           # default: |limit| (1 where the limit is 0) ; band: tol

    [[constraints]]
    output = "IMEP"
    type = "band"
    ref = "base"            # a number, or "base" (the value at the base calibration)
    tol = 0.01
    relative = true

Controls the spec does not name stay at their base value. Per case (operating point), the base
calibration (all model controls) gives the start and the reference outputs, so relative limits and
default scales are per case. The solver sees (equations of :mod:`jturbo.optimize.problem` with unit
scales, the scaling done here):

    f = s_f (objective / S_f)    (s_f = +1 for min, -1 for max),
    g = (value - limit) / S  for "<=",   (limit - value) / S  for ">=",
    g = (value - ref - tol) / S  and  (ref - tol - value) / S  for "band" (two smooth rows),
    u = optimised controls, bounds as given, control scale as given.

Multipliers are reported in physical units, d objective / d limit: lambda = lambda_scaled S_f / S.
Bad specs raise :class:`~jturbo.optimize.errors.StudySpecError` naming the key (``controls.EGR.lower``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.optimize.errors import StudySpecError
from jturbo.optimize.problem import Problem
from jturbo.optimize.result import REASONS, SolveResult
from jturbo.optimize.solve import solve_batch
from jturbo.optimize.sqp import SQPOptions

_CONTROL_KEYS = {"lower", "upper", "scale"}
_CONSTRAINT_KEYS = {"name", "output", "type", "limit", "ref", "tol", "relative", "scale"}
_OBJECTIVE_KEYS = {"output", "sense", "scale"}
_TYPES = ("<=", ">=", "band")


@dataclass(frozen=True)
class Control:
    name: str
    lower: float
    upper: float
    scale: float


@dataclass(frozen=True)
class OutputConstraint:
    name: str
    output: str
    type: str  #: "<=", ">=" or "band"
    limit: float | None  #: "<=", ">=": the limit (a factor on the base value when relative)
    ref: float | str | None  #: "band": a number or "base"
    tol: float | None  #: "band": half-width (a fraction of |ref| when relative)
    relative: bool
    scale: float | None  #: None: the default of the module docstring

    @property
    def rows(self) -> int:
        return 2 if self.type == "band" else 1


@dataclass(frozen=True)
class Objective:
    output: str
    sense: str  #: "min" or "max"
    scale: float | None


def _number(value, where: str, path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise StudySpecError(f"{value!r} is not a finite number", path=path, column=where, expected="a finite number")
    return float(value)


def _table(value, where: str, path) -> Mapping:
    if not isinstance(value, Mapping):
        raise StudySpecError(f"expected a table, got {type(value).__name__}", path=path, column=where)
    return value


def _no_unknown_keys(table: Mapping, allowed: set, where: str, path) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise StudySpecError(f"unknown key '{extra[0]}'", path=path, column=f"{where}.{extra[0]}",
                             expected="one of " + ", ".join(sorted(allowed)))


@dataclass(frozen=True, eq=False)
class CalibrationProblem:
    """A validated declarative problem bound to a model; see the module docstring."""

    model: Callable[[dict, Any], dict]
    model_controls: tuple[str, ...]
    outputs: tuple[str, ...]
    controls: tuple[Control, ...]
    objective: Objective
    constraints: tuple[OutputConstraint, ...]

    @property
    def control_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.controls)

    # --- per-case parameters ------------------------------------------------------------------
    def case_params(self, base_controls: Mapping[str, Any], model_params=None) -> dict:
        """Solver parameters for a batch of cases: ``base_controls`` maps every model control to an
        array (one value per case); ``model_params`` has the same leading case axis (or is None)."""
        missing = [n for n in self.model_controls if n not in base_controls]
        if missing:
            raise StudySpecError(f"the base calibration lacks the model control '{missing[0]}'",
                                 column=missing[0], expected="a value for every model control")
        base = {n: np.atleast_1d(np.asarray(base_controls[n], dtype=np.float64)) for n in self.model_controls}
        nb = max(v.shape[0] for v in base.values())
        base = {n: np.broadcast_to(v, (nb,)).copy() for n, v in base.items()}
        for c in self.controls:
            bad = np.flatnonzero((base[c.name] < c.lower) | (base[c.name] > c.upper))
            if bad.size:
                i = int(bad[0])
                raise StudySpecError(
                    f"case {i}: the base value {base[c.name][i]} is outside the bounds [{c.lower}, {c.upper}]",
                    column=f"controls.{c.name}", expected="a base calibration inside the bounds")
        p_axis = None if model_params is None else 0
        out = jax.jit(jax.vmap(self.model, in_axes=(0, p_axis)))(base, model_params)
        out = {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
        for k in (self.objective.output, *(c.output for c in self.constraints)):
            bad = np.flatnonzero(~np.isfinite(out[k]))
            if bad.size:
                raise StudySpecError(f"case {int(bad[0])}: the model output '{k}' is not finite at the base calibration",
                                     column=k)
        f_base = out[self.objective.output]
        f_scale = np.full(nb, self.objective.scale) if self.objective.scale else np.abs(f_base)
        f_scale = np.where(f_scale > 0, f_scale, 1.0)
        lim, scl = [], []
        for c in self.constraints:
            v = out[c.output]
            if c.type in ("<=", ">="):
                L = c.limit * v if c.relative else np.full(nb, c.limit)
                S = np.full(nb, c.scale) if c.scale else np.where(np.abs(L) > 0, np.abs(L), 1.0)
                lim.append(L)
                scl.append(S)
            else:
                ref = v if c.ref == "base" else np.full(nb, float(c.ref))
                tol = c.tol * np.abs(ref) if c.relative else np.full(nb, c.tol)
                if np.any(tol <= 0):
                    raise StudySpecError(f"the band of constraint '{c.name}' has zero width (|ref| = 0 with a relative tol)",
                                         column=c.name, expected="a positive tolerance")
                S = np.full(nb, c.scale) if c.scale else tol
                lim.extend([ref + tol, ref - tol])
                scl.extend([S, S])
        return {
            "model": model_params,
            "base": base,
            "f_scale": f_scale,
            "limit": np.stack(lim, axis=1) if lim else np.zeros((nb, 0)),
            "scale": np.stack(scl, axis=1) if scl else np.zeros((nb, 0)),
            "base_outputs": out,
        }

    # --- the solver problem ---------------------------------------------------------------------
    def _full_controls(self, u: dict, p: dict) -> dict:
        full = dict(p["base"])
        full.update(u)
        return full

    def _signs(self) -> np.ndarray:
        s = []
        for c in self.constraints:
            s.extend([1.0] if c.type == "<=" else [-1.0] if c.type == ">=" else [1.0, -1.0])
        return np.asarray(s)

    def problem(self) -> Problem:
        sense = 1.0 if self.objective.sense == "min" else -1.0
        outs_rows = [c.output for c in self.constraints for _ in range(c.rows)]
        signs = jnp.asarray(self._signs())

        def objective(u, p):
            y = self.model(self._full_controls(u, p), p["model"])
            return sense * y[self.objective.output] / p["f_scale"]

        def inequality(u, p):
            y = self.model(self._full_controls(u, p), p["model"])
            v = jnp.stack([jnp.asarray(y[o], dtype=jnp.float64) for o in outs_rows]) if outs_rows else jnp.zeros(0)
            return signs * (v - p["limit"]) / p["scale"]

        return Problem(
            objective,
            inequality if outs_rows else None,
            lower={c.name: c.lower for c in self.controls},
            upper={c.name: c.upper for c in self.controls},
            control_scale={c.name: c.scale for c in self.controls},
        )

    def solve(self, params: dict, starts: Mapping[str, Any] | None = None, options: SQPOptions = SQPOptions()):
        """Solve every case in one vmapped call; ``starts`` (name -> per-case array) default to the base."""
        u0 = {c.name: np.asarray((starts or params["base"])[c.name], dtype=np.float64) for c in self.controls}
        # every leaf has the leading case axis (model params None: no leaves)
        solver_params = {k: params[k] for k in ("model", "base", "f_scale", "limit", "scale")}
        return solve_batch(self._problem_cached(), u0, solver_params, options)

    def _problem_cached(self) -> Problem:
        cached = self.__dict__.get("_problem")
        if cached is None:
            cached = self.problem()
            object.__setattr__(self, "_problem", cached)
        return cached

    # --- report -------------------------------------------------------------------------------
    def report(self, result: SolveResult, params: dict) -> list[dict]:
        """Per case: the fields of the ``jturbo optimize --json`` case object (without ``case``), plain
        Python values (``json.dumps``-able); ``change_pct`` is None where the base objective is 0."""
        nb = len(params["f_scale"])
        full = {n: np.asarray(v).copy() for n, v in params["base"].items()}
        for c in self.controls:
            full[c.name] = np.asarray(result.solution[c.name], dtype=np.float64)
        p_axis = None if params["model"] is None else 0
        out = jax.jit(jax.vmap(self.model, in_axes=(0, p_axis)))(full, params["model"])
        out = {k: np.asarray(v) for k, v in out.items()}
        lam = np.asarray(result.multipliers_inequality)
        act = np.asarray(result.active_inequality)
        cases = []
        for i in range(nb):
            fb = float(params["base_outputs"][self.objective.output][i])
            fo = float(out[self.objective.output][i])
            cons, row = [], 0
            for c in self.constraints:
                v = float(out[c.output][i])
                lam_phys = lam[i, row : row + c.rows] * params["f_scale"][i] / params["scale"][i, row : row + c.rows]
                lims = params["limit"][i, row : row + c.rows]
                if c.type == "band":
                    limit = float(lims[0] if v >= (lims[0] + lims[1]) / 2 else lims[1])
                else:
                    limit = float(lims[0])
                cons.append({
                    "name": c.name, "output": c.output, "type": c.type, "value": v, "limit": limit,
                    "active": bool(act[i, row : row + c.rows].any()), "multiplier": float(lam_phys.sum()),
                })
                row += c.rows
            code = int(np.asarray(result.reason)[i])
            cases.append({
                "converged": bool(np.asarray(result.converged)[i]),
                "reason": REASONS[code],
                "objective_base": fb,
                "objective_opt": fo,
                "change_pct": 100.0 * (fo - fb) / abs(fb) if fb != 0 else None,  # None: base objective 0
                "controls_base": {c.name: float(params["base"][c.name][i]) for c in self.controls},
                "controls_opt": {c.name: float(full[c.name][i]) for c in self.controls},
                "constraints": cons,
                "kkt_residual": float(np.asarray(result.kkt_residual)[i]),
                "iterations": int(np.asarray(result.iterations)[i]),
            })
        return cases


def calibration_problem(
    spec: Mapping,
    model: Callable[[dict, Any], dict],
    model_controls: Sequence[str],
    model_params_example=None,
    *,
    path=None,
) -> CalibrationProblem:
    """Validate ``spec`` against the model and build the problem (``path``: the file, for messages).

    The model's outputs are found by tracing it once (``jax.eval_shape``) at a zero control dict with
    ``model_params_example`` (one case's parameters); every output must be a scalar.
    """
    spec = _table(spec, "(top level)", path)
    model_controls = tuple(model_controls)
    for key in ("objective", "controls"):
        if key not in spec:
            raise StudySpecError(f"missing table [{key}]", path=path, column=key)
    shapes = jax.eval_shape(model, {n: jnp.zeros((), jnp.float64) for n in model_controls}, model_params_example)
    if not isinstance(shapes, Mapping):
        raise StudySpecError("the model does not return a dict of named outputs", path=path, expected="dict[str, scalar]")
    outputs = tuple(shapes)
    for k, s in shapes.items():
        if s.shape != ():
            raise StudySpecError(f"the model output '{k}' has shape {s.shape}", path=path, column=k, expected="a scalar")

    def known_output(name, where):
        if not isinstance(name, str) or name not in outputs:
            raise StudySpecError(f"the model has no output {name!r}", path=path, column=where,
                                 expected="one of " + ", ".join(outputs))
        return name

    # controls
    ctab = _table(spec["controls"], "controls", path)
    if not ctab:
        raise StudySpecError("no controls to optimise", path=path, column="controls", expected="at least one control")
    controls = []
    for name, entry in ctab.items():
        where = f"controls.{name}"
        if name not in model_controls:
            raise StudySpecError(f"unknown control name '{name}'", path=path, column=where,
                                 expected="one of the model's controls: " + ", ".join(model_controls))
        entry = _table(entry, where, path)
        _no_unknown_keys(entry, _CONTROL_KEYS, where, path)
        for k in ("lower", "upper"):
            if k not in entry:
                raise StudySpecError(f"missing '{k}'", path=path, column=f"{where}.{k}", expected="a finite number")
        lo, hi = _number(entry["lower"], f"{where}.lower", path), _number(entry["upper"], f"{where}.upper", path)
        if lo > hi:
            raise StudySpecError(f"infeasible bounds: lower = {lo} > upper = {hi}", path=path, column=where,
                                 expected="lower <= upper")
        scale = _number(entry["scale"], f"{where}.scale", path) if "scale" in entry else (hi - lo if hi > lo else 1.0)
        if scale <= 0:
            raise StudySpecError(f"scale = {scale}", path=path, column=f"{where}.scale", expected="a positive scale")
        controls.append(Control(name, lo, hi, scale))

    # objective
    otab = _table(spec["objective"], "objective", path)
    _no_unknown_keys(otab, _OBJECTIVE_KEYS, "objective", path)
    if "output" not in otab:
        raise StudySpecError("missing 'output'", path=path, column="objective.output", expected="a model output")
    sense = otab.get("sense", "min")
    if sense not in ("min", "max"):
        raise StudySpecError(f"sense = {sense!r}", path=path, column="objective.sense", expected="'min' or 'max'")
    oscale = otab.get("scale")
    if oscale is not None and _number(oscale, "objective.scale", path) <= 0:
        raise StudySpecError(f"scale = {oscale}", path=path, column="objective.scale", expected="a positive scale")
    objective = Objective(known_output(otab["output"], "objective.output"), sense,
                          None if oscale is None else float(oscale))

    # constraints
    raw = spec.get("constraints", [])
    if not isinstance(raw, Sequence) or isinstance(raw, (str, bytes)):
        raise StudySpecError("expected an array of tables [[constraints]]", path=path, column="constraints")
    constraints, names = [], set()
    for i, entry in enumerate(raw):
        where = f"constraints[{i}]"
        entry = _table(entry, where, path)
        _no_unknown_keys(entry, _CONSTRAINT_KEYS, where, path)
        if "output" not in entry:
            raise StudySpecError("missing 'output'", path=path, column=f"{where}.output", expected="a model output")
        out = known_output(entry["output"], f"{where}.output")
        name = str(entry.get("name", out))
        if name in names:
            raise StudySpecError(f"duplicate constraint name '{name}'", path=path, column=f"{where}.name",
                                 expected="unique names")
        names.add(name)
        ctype = entry.get("type")
        if ctype not in _TYPES:
            raise StudySpecError(f"type = {ctype!r}", path=path, column=f"{where}.type",
                                 expected="one of " + ", ".join(repr(t) for t in _TYPES))
        relative = entry.get("relative", False)
        if not isinstance(relative, bool):
            raise StudySpecError(f"relative = {relative!r}", path=path, column=f"{where}.relative", expected="true or false")
        limit = ref = tol = None
        if ctype in ("<=", ">="):
            if "limit" not in entry:
                raise StudySpecError("missing 'limit'", path=path, column=f"{where}.limit", expected="a finite number")
            limit = _number(entry["limit"], f"{where}.limit", path)
        else:
            if "tol" not in entry:
                raise StudySpecError("missing 'tol'", path=path, column=f"{where}.tol", expected="a positive number")
            tol = _number(entry["tol"], f"{where}.tol", path)
            if tol <= 0:
                raise StudySpecError(f"tol = {tol}", path=path, column=f"{where}.tol", expected="a positive number")
            ref = entry.get("ref", "base")
            if ref != "base":
                ref = _number(ref, f"{where}.ref", path)
        scale = entry.get("scale")
        if scale is not None:
            scale = _number(scale, f"{where}.scale", path)
            if scale <= 0:
                raise StudySpecError(f"scale = {scale}", path=path, column=f"{where}.scale", expected="a positive scale")
        constraints.append(OutputConstraint(name, out, ctype, limit, ref, tol, relative, scale))
    return CalibrationProblem(model, model_controls, outputs, tuple(controls), objective, tuple(constraints))
