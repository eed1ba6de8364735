"""Study code path of issue 22 (jturbo.studies) on an analytic surrogate of the CNG model (cng_surrogate):
served model (callback value + exact Jacobian under vmap/grad), TLF fit (3.6) against the surrogate's known
exponents, base calibration against the analytic wastegate, the vmapped SQP study against SciPy SLSQP on
the same functions, multistart, result folder. The real engine study runs in test_studies_manual.py."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

from cng_surrogate import surrogate
from jturbo.studies import cng
from jturbo.studies.report import FIGURES, write_result_folder
from jturbo.studies.run import run_study
from jturbo.studies.served_model import ServedModel
from jturbo.studies.spec import load_study
from jturbo.studies.thesis import bsfc_min_outcome
from testpaths import DATA

NC = 5
_SURROGATE = jax.jit(surrogate)


@pytest.fixture(scope="module")
def served():
    return ServedModel(surrogate, 4, 3, len(cng.OUTPUTS), NC)


@pytest.fixture(scope="module")
def spec():
    return load_study("bsfc_min", data_root=DATA)


@pytest.fixture(scope="module")
def study(spec, served):
    return run_study(spec, served=served)


def test_served_model_gives_the_exact_jacobian_under_vmap_and_grad(served):
    rng = np.random.default_rng(3)
    U = np.column_stack([rng.uniform(5, 35, 3), rng.uniform(0, 0.3, 3), rng.uniform(0, 1, 3), np.ones(3)])
    P = np.column_stack([np.full(3, 1500.0), np.full(3, 0.8), np.ones(3)])
    direct = jax.jit(jax.vmap(jax.jacfwd(surrogate)))(jnp.asarray(U), jnp.asarray(P))
    fwd = jax.jit(jax.vmap(jax.jacfwd(served.evaluate)))(U, P)
    rev = jax.jit(jax.vmap(jax.jacrev(served.evaluate)))(U, P)
    np.testing.assert_allclose(fwd, direct, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rev, direct, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jax.jit(jax.vmap(served.evaluate))(U, P), jax.vmap(_SURROGATE)(U, P), rtol=1e-14)


def test_tlf_fit_recovers_the_wall_heat_exponents(served):
    fit = cng.fit_tlf_exponents(served, 6, [1500.0, 2000.0])
    assert abs(fit.alpha - 0.8) < 1e-9 and abs(fit.beta - 1.0) < 1e-9
    assert abs(fit.log_c - np.log(900.0)) < 1e-9 and fit.r2 > 1 - 1e-12


def test_base_calibration_hits_the_torque_and_matches_the_analytic_wastegate(study, spec):
    for case, b in zip(spec.cases, study.result["base_calibration"]):
        assert abs(b["torque_Nm"] / case["torque_Nm"] - 1) < 2e-3
        # surrogate torque is linear in boost: solve it for the wastegate directly
        N = case["speed_rpm"]
        e = case["egr"]
        eta = 0.40 - 6e-4 * (case["spark_deg"] - 15.0 - 40.0 * e) ** 2 + 0.03 * e - 0.15 * e ** 2
        omega = N * np.pi / 30
        boost = (case["torque_Nm"] + 60.0) * omega / (eta * 6 * 0.5 * (1 - e) * N / 1000.0 / 1000.0 * 47e6)
        assert abs(b["wastegate"] - (1 - (boost - 1) / 2.2)) < 2e-3


def _scipy_case(served, params, i, x0):
    p = params["model"][i]
    base = {n: params["base"][n][i] for n in cng.CONTROLS}
    tq0, tlf0 = params["base_outputs"]["torque_Nm"][i], params["base_outputs"]["tlf"][i]
    y = lambda x: np.asarray(_SURROGATE(np.array([x[0], x[1], x[2], base["lambda"]]), p))  # noqa: E731
    f = lambda x: float(y(x)[1])  # noqa: E731
    cons = [{"type": "ineq", "fun": lambda x: 0.01 - abs(y(x)[0] / tq0 - 1)},
            {"type": "ineq", "fun": lambda x: 0.85 - y(x)[2] / tlf0}]
    r = minimize(f, x0, method="SLSQP", bounds=[(0, 45), (0, 0.35), (0, 1)], constraints=cons,
                 options={"ftol": 1e-12, "maxiter": 300})
    assert r.success, r.message
    return r


def test_study_converges_and_matches_scipy_slsqp(study, served):
    res = study.result
    assert res["all_converged"]
    for i, c in enumerate(res["cases"]):
        assert c["converged"] and c["kkt_residual"] <= 1e-6
        for k in c["constraints"]:
            assert k["margin_pct"] >= -1e-4, (c["case"], k)
        x0 = [c["controls_base"][n] for n in ("spark_deg", "egr", "wastegate")]
        r = _scipy_case(served, study.params, i, x0)
        assert abs(c["objective_opt"] / r.fun - 1) < 1e-6
        np.testing.assert_allclose([c["controls_opt"][n] for n in ("spark_deg", "egr", "wastegate")], r.x,
                                   rtol=1e-4, atol=1e-4)
        # the thermal-load limit binds (it is why EGR rises), with a positive multiplier
        tl = next(k for k in c["constraints"] if k["name"] == "thermal_load")
        assert tl["active"] and tl["multiplier"] > 0


def test_multistart_finds_the_same_optimum(study):
    ms = study.result["multistart"]
    assert len(ms) == 2 * NC
    assert all(m["same_optimum"] for m in ms), [(m["case"], m["max_control_difference_of_range"]) for m in ms]


def test_result_folder_and_json_schema(study, spec, tmp_path):
    names = write_result_folder(tmp_path, study.result, study.histories, spec.resolved_source())
    for n in ("result.json", "cases.csv", "study.toml", *FIGURES):
        assert (tmp_path / n).stat().st_size > 0 and n in names
    obj = json.loads((tmp_path / "result.json").read_text())
    case = obj["cases"][0]
    for k in ("case", "converged", "objective_base", "objective_opt", "change_pct", "controls_base",
              "controls_opt", "constraints", "kkt_residual", "iterations"):
        assert k in case
    assert set(case["constraints"][0]) >= {"name", "value", "limit", "active", "multiplier"}
    assert abs(case["change_pct"] - 100 * (case["objective_opt"] / case["objective_base"] - 1)) < 1e-9
    # the written study.toml reads back to the same study
    again = load_study(tmp_path / "study.toml", data_root=DATA)
    assert again.cases == spec.cases and again.optimisation == spec.optimisation
    checks = {c["check"]: c["holds"] for c in bsfc_min_outcome(obj)}
    assert checks["TLF <= 0.85 TLF_ref in every case"] and checks["more EGR"]
