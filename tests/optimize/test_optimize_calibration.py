"""The declarative layer (issue 22 part 3, acceptance 5) on a toy differentiable "engine" defined here.

Toy engine (controls egr, soi, vgt; params k): NO = k ((egr - 1)^2 + (soi + 1)^2), soot = egr + vgt/2,
IMEP = 1 + 0.1 soi, T_out = 600 + 100 egr - 50 soi. Study: min NO, soot <= 1.05 soot_base (relative),
|IMEP - IMEP_base| <= 1 % IMEP_base, T_out >= 550; vgt fixed at its base value. With base egr = 0.2,
soi = 0 the optimum is by hand: soot limit active, egr* = 1.05 (0.2 + vgt/2) - vgt/2, the IMEP band's lower
side active, soi* = -0.1; T_out inactive; multipliers d NO / d limit: lambda_soot = 2 k (1 - egr*),
lambda_IMEP = 2 k (1 + soi*) / 0.1.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

import jax.numpy as jnp

from jturbo.optimize import StudySpecError, calibration_problem

STUDY = """
[objective]
output = "NO"
sense = "min"

[controls.egr]
lower = 0.0
upper = 0.6
scale = 0.05

[controls.soi]
lower = -0.5
upper = 0.5
scale = 0.1

[[constraints]]
name = "soot"
output = "soot"
type = "<="
limit = 1.05
relative = true

[[constraints]]
name = "IMEP"
output = "IMEP"
type = "band"
ref = "base"
tol = 0.01
relative = true

[[constraints]]
name = "T_turbine_out"
output = "T_out"
type = ">="
limit = 550.0
"""

CONTROLS = ("egr", "soi", "vgt")


def toy_engine(c, k):
    return {
        "NO": k * ((c["egr"] - 1.0) ** 2 + (c["soi"] + 1.0) ** 2),
        "soot": c["egr"] + 0.5 * c["vgt"],
        "IMEP": 1.0 + 0.1 * c["soi"],
        "T_out": 600.0 + 100.0 * c["egr"] - 50.0 * c["soi"],
        "unused": jnp.sin(c["vgt"]),
    }


@pytest.fixture(scope="module")
def solved():
    cal = calibration_problem(tomllib.loads(STUDY), toy_engine, CONTROLS, jnp.float64(1.0))
    k = np.array([1.0, 2.0, 0.5])
    base = {"egr": np.array([0.2, 0.2, 0.1]), "soi": np.zeros(3), "vgt": np.array([0.4, 0.6, 0.2])}
    params = cal.case_params(base, k)
    result = cal.solve(params)
    return cal, k, base, params, result


def test_toy_study_matches_the_hand_optimum(solved):
    cal, k, base, params, result = solved
    cases = cal.report(result, params)
    json.dumps(cases, allow_nan=False)  # the --json case objects: plain, finite values
    vgt = base["vgt"]
    egr_star = 1.05 * (base["egr"] + vgt / 2) - vgt / 2
    for i, case in enumerate(cases):
        assert case["converged"], case["reason"]
        assert case["kkt_residual"] <= 1e-8
        assert case["controls_opt"]["egr"] == pytest.approx(egr_star[i], abs=1e-6)
        assert case["controls_opt"]["soi"] == pytest.approx(-0.1, abs=1e-6)
        no_base = k[i] * ((base["egr"][i] - 1) ** 2 + 1.0)
        no_opt = k[i] * ((egr_star[i] - 1) ** 2 + 0.9**2)
        assert case["objective_base"] == pytest.approx(no_base, rel=1e-12)
        assert case["objective_opt"] == pytest.approx(no_opt, rel=1e-8)
        assert case["change_pct"] == pytest.approx(100 * (no_opt - no_base) / no_base, rel=1e-6)
        by = {c["name"]: c for c in case["constraints"]}
        assert by["soot"]["active"] and by["IMEP"]["active"] and not by["T_turbine_out"]["active"]
        assert by["soot"]["limit"] == pytest.approx(1.05 * (base["egr"][i] + vgt[i] / 2))
        assert by["IMEP"]["limit"] == pytest.approx(0.99)  # the lower side of the band is the active one
        assert by["soot"]["multiplier"] == pytest.approx(2 * k[i] * (1 - egr_star[i]), abs=1e-4)
        assert by["IMEP"]["multiplier"] == pytest.approx(2 * k[i] * 0.9 / 0.1, abs=1e-4)
        assert by["T_turbine_out"]["multiplier"] == pytest.approx(0.0, abs=1e-6)
        assert by["T_turbine_out"]["value"] >= 550.0
        assert case["controls_base"] == {"egr": base["egr"][i], "soi": 0.0}


def test_other_starts_reach_the_same_optimum(solved):
    cal, k, base, params, result = solved
    starts = {"egr": np.array([0.0, 0.5, 0.3]), "soi": np.array([0.4, -0.4, 0.0])}
    again = cal.solve(params, starts=starts)
    assert np.all(np.asarray(again.converged))
    for name in ("egr", "soi"):
        np.testing.assert_allclose(np.asarray(again.solution[name]), np.asarray(result.solution[name]), atol=1e-6)


def _spec(**edits):
    spec = tomllib.loads(STUDY)
    for key, value in edits.items():
        spec[key] = value
    return spec


def test_unknown_control_name():
    spec = _spec()
    spec["controls"]["egrr"] = {"lower": 0.0, "upper": 1.0}
    with pytest.raises(StudySpecError, match=r"column 'controls.egrr': unknown control name 'egrr'.*egr, soi, vgt"):
        calibration_problem(spec, toy_engine, CONTROLS, jnp.float64(1.0), path="STUDY.toml")


def test_constraint_on_an_output_the_model_lacks():
    spec = _spec()
    spec["constraints"][1]["output"] = "HC"
    with pytest.raises(StudySpecError, match=r"STUDY.toml, column 'constraints\[1\].output': the model has no output 'HC'"):
        calibration_problem(spec, toy_engine, CONTROLS, jnp.float64(1.0), path="STUDY.toml")


def test_infeasible_bounds():
    spec = _spec()
    spec["controls"]["soi"]["lower"] = 1.0
    with pytest.raises(StudySpecError, match=r"controls.soi.*infeasible bounds: lower = 1.0 > upper = 0.5"):
        calibration_problem(spec, toy_engine, CONTROLS, jnp.float64(1.0))


def test_other_spec_errors():
    spec = _spec()
    spec["constraints"][0]["typo"] = 1
    with pytest.raises(StudySpecError, match=r"constraints\[0\].typo.*unknown key"):
        calibration_problem(spec, toy_engine, CONTROLS, jnp.float64(1.0))
    spec = _spec()
    spec["constraints"][0]["type"] = "<"
    with pytest.raises(StudySpecError, match=r"constraints\[0\].type"):
        calibration_problem(spec, toy_engine, CONTROLS, jnp.float64(1.0))
    spec = _spec()
    spec["objective"]["output"] = "BSFC"
    with pytest.raises(StudySpecError, match=r"objective.output.*no output 'BSFC'"):
        calibration_problem(spec, toy_engine, CONTROLS, jnp.float64(1.0))


def test_base_outside_bounds_and_missing_base_control(solved):
    cal = solved[0]
    with pytest.raises(StudySpecError, match=r"case 1: the base value 0.9 is outside the bounds \[0.0, 0.6\]"):
        cal.case_params({"egr": np.array([0.2, 0.9]), "soi": np.zeros(2), "vgt": np.zeros(2)}, np.ones(2))
    with pytest.raises(StudySpecError, match="lacks the model control 'vgt'"):
        cal.case_params({"egr": np.array([0.2]), "soi": np.zeros(1)}, np.ones(1))
