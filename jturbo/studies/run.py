"""Run a calibration study end to end: fit the maps, build and compile the model, fit the TLF exponents,
find the base calibration, solve every case in one vmapped SQP call (and from the extra starts), report.

:func:`run_study` returns a :class:`StudyRun`: ``result`` is the ``jturbo optimize --json`` object

    {"study", "description", "cases": [{"case", "speed_rpm", "torque_target_Nm", "converged", "reason",
      "objective", "objective_base", "objective_opt", "change_pct", "controls_base", "controls_opt",
      "outputs_base", "outputs_opt", "constraints": [{"name", "output", "type", "value", "limit", "active",
      "multiplier", "margin_pct"}], "kkt_residual", "iterations"}],
     "tlf_fit": {...}, "multistart": [...], "all_converged", "model_evaluations", "timing_s"}

(``margin_pct``: distance to the limit in % of the limit, positive = satisfied), and the per-case
histories for the convergence figure. The model is the CNG engine of :mod:`jturbo.studies.cng`; the
solver :mod:`jturbo.optimize` (SQP, exact gradients through :mod:`jturbo.studies.served_model`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import jax.numpy as jnp
import numpy as np

from jturbo.optimize import OptimizeInputError, SQPOptions, calibration_problem
from jturbo.studies import cng
from jturbo.studies.spec import StudySpec

#: two multistart optima agree when every control differs by less than this fraction of its range
SAME_OPTIMUM_CONTROL = 1e-3
#: ... and the objectives by less than this relative amount
SAME_OPTIMUM_OBJECTIVE = 1e-5


@dataclass
class StudyRun:
    result: dict
    histories: list[dict]  #: per case: {"objective", "violation", "kkt"} arrays (iterations + 1)
    problem: object  #: the jturbo.optimize.CalibrationProblem
    params: dict  #: its case parameters
    served: object  #: the ServedModel (counts)
    tlf: cng.TLFFit


def build_model(spec: StudySpec, batch: int, say: Callable[[str], None] = lambda m: None):
    """(operating-point model, ServedModel) of the study's engine and maps (fits the two maps)."""
    import jturbo

    say(f"fitting {spec.compressor_family} to {spec.compressor_map.name} and {spec.turbine_family} to "
        f"{spec.turbine_map.name}")
    mc, mt = jturbo.read_map(spec.compressor_map), jturbo.read_map(spec.turbine_map)
    from jturbo.errors import JturboError

    if mc.kind != "compressor":
        raise JturboError(f"{spec.compressor_map}: this is a {mc.kind} map, the study names it as the compressor")
    if mt.kind != "turbine":
        raise JturboError(f"{spec.turbine_map}: this is a {mt.kind} map, the study names it as the turbine")
    fc, ft = jturbo.fit(mc, family=spec.compressor_family), jturbo.fit(mt, family=spec.turbine_family)
    model = cng.operating_point_model(spec.engine, fc, mc, ft, mt, spec.compressor_scaling, spec.turbine_scaling)
    return model, cng.served(model, batch)


def calibration_model(sm) -> Callable:
    """``model(controls: dict, params (3,)) -> dict`` of :mod:`jturbo.optimize.calibration` on ``sm``."""
    def model(c, p):
        u = jnp.stack([jnp.asarray(c[n], jnp.float64) for n in cng.CONTROLS])
        y = sm.evaluate(u, p)
        return {k: y[j] for j, k in enumerate(cng.OUTPUTS)}

    return model


def _outputs_at(sm, controls: dict, P: np.ndarray) -> dict:
    U = np.stack([np.asarray(controls[n], float) for n in cng.CONTROLS], axis=1)
    return cng._evaluate(sm, U, P)


def run_study(spec: StudySpec, say: Callable[[str], None] = lambda m: None, *, served=None) -> StudyRun:
    """The whole study (module docstring); ``served``: an already compiled ServedModel of this engine."""
    t0 = time.perf_counter()
    timing = {}
    nc = len(spec.cases)
    sm = served if served is not None else build_model(spec, nc, say)[1]
    timing["build"] = time.perf_counter() - t0
    speeds = np.array([c["speed_rpm"] for c in spec.cases])
    if spec.tlf is None:
        say(f"fitting the TLF exponents (3.6) to the wall-heat power over a sweep (compiling the model: minutes)")
        tlf = cng.fit_tlf_exponents(sm, spec.engine.n_cylinders, speeds)
        say(f"TLF = m_f^{tlf.alpha:.3f} (T_max/1000 K)^{tlf.beta:.3f}: R^2 {tlf.r2:.4f} over {tlf.points} points")
    else:
        tlf = cng.TLFFit(spec.tlf["alpha"], spec.tlf["beta"], float("nan"), float("nan"), 0, float("nan"))
    timing["tlf_fit"] = time.perf_counter() - t0 - timing["build"]
    say("base calibration: the wastegate opening of each case's torque")
    base = cng.base_calibration(sm, spec.cases, tlf)
    P = np.stack([speeds, np.full(nc, tlf.alpha), np.full(nc, tlf.beta)], axis=1)
    problem = calibration_problem(spec.optimisation, calibration_model(sm), cng.CONTROLS, jnp.zeros(3), path=spec.path)
    params = problem.case_params(base.controls, P)
    options = SQPOptions(tol=spec.tol, max_iter=spec.max_iter)
    t1 = time.perf_counter()
    timing["base"] = t1 - t0 - timing["build"] - timing["tlf_fit"]
    say(f"solving {nc} case(s) in one vmapped SQP call (compiling the solver)")
    n_before = (sm.points_evaluated, sm.points_differentiated)
    res = problem.solve(params, options=options)
    timing["solve"] = time.perf_counter() - t1
    evals = {"points_evaluated": sm.points_evaluated - n_before[0],
             "points_differentiated": sm.points_differentiated - n_before[1]}
    cases = problem.report(res, params)
    # outputs at base and optimum
    opt_controls = {n: np.asarray(params["base"][n]).copy() for n in cng.CONTROLS}
    for n in problem.control_names:
        opt_controls[n] = np.asarray(res.solution[n], float)
    out_base = _outputs_at(sm, base.controls, P)
    out_opt = _outputs_at(sm, opt_controls, P)
    obj_name = problem.objective.output
    histories = []
    for i, (c, case) in enumerate(zip(spec.cases, cases)):
        case["outputs_base"] = {k: _num(out_base[k][i]) for k in cng.OUTPUTS}
        case["outputs_opt"] = {k: _num(out_opt[k][i]) for k in cng.OUTPUTS}
        for con in case["constraints"]:
            lim, v = con["limit"], con["value"]
            sign = -1.0 if con["type"] == ">=" or (con["type"] == "band" and v < lim) else 1.0
            con["margin_pct"] = 100.0 * sign * (lim - v) / abs(lim) if lim else None
        k = int(np.asarray(res.iterations)[i])
        histories.append({"objective": np.asarray(res.history_objective)[i, :k + 1] * params["f_scale"][i],
                          "violation": np.asarray(res.history_violation)[i, :k + 1],
                          "kkt": np.asarray(res.history_kkt)[i, :k + 1]})
        cases[i] = {"case": c["name"], "speed_rpm": c["speed_rpm"], "torque_target_Nm": c["torque_Nm"],
                    "objective": obj_name, **case}
    # multistart (acceptance 4)
    multistart = []
    if spec.starts:
        say(f"re-solving from {len(spec.starts)} other start(s)")
        t2 = time.perf_counter()
        for s in spec.starts:
            u0, moved = _finite_starts(sm, problem, params, P, s)
            try:
                r2 = problem.solve(params, starts=u0, options=options)
            except OptimizeInputError as e:  # a start still without a steady state: reported, not raised
                multistart.append({"case": None, "start_fractions": s, "error": str(e), "same_optimum": False})
                continue
            rep2 = problem.report(r2, params)
            for i, (case, other) in enumerate(zip(cases, rep2)):
                dmax = max(abs(other["controls_opt"][ctl.name] - case["controls_opt"][ctl.name]) / (ctl.upper - ctl.lower)
                           for ctl in problem.controls)
                dobj = abs(other["objective_opt"] - case["objective_opt"]) / abs(case["objective_opt"])
                multistart.append({"case": case["case"], "start_fractions": s, "start_moved_toward_base": int(moved[i]),
                                   "start": {k: float(v[i]) for k, v in u0.items()}, "converged": other["converged"],
                                   "controls_opt": other["controls_opt"], "objective_opt": other["objective_opt"],
                                   "max_control_difference_of_range": dmax, "objective_difference_rel": dobj,
                                   "same_optimum": bool(case["converged"] and other["converged"]
                                                        and dmax <= SAME_OPTIMUM_CONTROL
                                                        and dobj <= SAME_OPTIMUM_OBJECTIVE)})
        timing["multistart"] = time.perf_counter() - t2
    timing["total"] = time.perf_counter() - t0
    result = {
        "study": spec.kind, "name": spec.name, "description": spec.description, "cases": cases,
        "all_converged": all(c["converged"] for c in cases),
        "tlf_fit": tlf.as_dict() if spec.tlf is None else {"alpha": tlf.alpha, "beta": tlf.beta, "given": True},
        "base_calibration": [{"case": c["name"], **{k: float(base.controls[k][i]) for k in cng.CONTROLS},
                              "torque_Nm": float(base.torque_Nm[i]), "torque_target_Nm": float(base.target_Nm[i])}
                             for i, c in enumerate(spec.cases)],
        "multistart": multistart,
        "model_evaluations": evals,
        "solver": {"tol": spec.tol, "max_iter": spec.max_iter},
        "timing_s": timing,
    }
    say(f"done in {timing['total']:.1f} s")
    return StudyRun(result, histories, problem, params, sm, tlf)


#: a start where the model has no steady state is moved halfway to the base calibration, at most this often
START_HALVINGS = 6


def _finite_starts(sm, problem, params, P, fractions):
    """Starts at the given fractions of each control's range; per case, where the model gives no finite
    objective or constraint output there (no steady state), the start is moved halfway toward the base
    calibration (at most :data:`START_HALVINGS` times; the count is reported)."""
    nc = P.shape[0]
    base = {n: np.asarray(v, float) for n, v in params["base"].items()}
    target = {c.name: np.full(nc, c.lower + f * (c.upper - c.lower)) for c, f in zip(problem.controls, fractions)}
    needed = [problem.objective.output] + [c.output for c in problem.constraints]
    moved = np.zeros(nc, int)
    for _ in range(START_HALVINGS + 1):
        full = dict(base)
        full.update({n: base[n] + 0.5 ** moved * (target[n] - base[n]) for n in target})
        out = _outputs_at(sm, full, P)
        bad = ~np.all(np.stack([np.isfinite(out[k]) for k in needed]), axis=0)
        if not bad.any():
            break
        moved = moved + bad
    u0 = {n: base[n] + 0.5 ** moved * (target[n] - base[n]) for n in target}
    return u0, moved


def _num(v):
    v = float(v)
    return v if np.isfinite(v) else None
