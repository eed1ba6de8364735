"""Issue 19: identification/wastegate_identify.py ends each identification with an overall verdict
(recovered k/n under a stated criterion, what is not recovered, PASSED/FAILED) and tells an
identifiability limit of the experiment (the reference explains the data as well as the estimate) from a
failure of the fit (local minimum, bias). Hand-made rows and residual sums (no fit needed)."""

from __future__ import annotations

import importlib.util
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import chi2
from testpaths import REPO


@pytest.fixture(scope="module")
def script():
    path = REPO / "identification" / "wastegate_identify.py"
    spec = importlib.util.spec_from_file_location("wastegate_identify", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _fit(params, std, free=None, cov=None):
    return SimpleNamespace(params=params, param_std=std, free_names=tuple(free or params), covariance=cov)


REF = {"a": 1.0, "b": 10.0, "c": 0.1, "d": 1.0}


def test_table_judges_against_5_percent_or_3_std_and_skips_fixed(script):
    fit = _fit({"a": 1.04, "b": 11.0, "c": 0.354, "d": 1.0}, {"a": 0.001, "b": 0.5, "c": 0.01, "d": 0.0},
               free=("a", "b", "c"))
    rows = {r[0]: r for r in script._table(fit, REF)}
    assert rows["a"][5] is True            # 4 % off < 5 %
    assert rows["b"][5] is True            # 10 % off, but within 3 std (1.5)
    assert rows["c"][5] is False and rows["c"][4] == pytest.approx(2.54)  # 254 % off, 3 std = 0.03
    assert rows["d"][5] is None            # held fixed: not judged


def test_all_recovered_passes(script):
    rows = script._table(_fit({"a": 1.01, "b": 10.1}, {"a": 0.01, "b": 0.1}), REF)
    v = script.identification_verdict(rows, what="identification")
    assert v["passed"] and v["recovered"] == v["judged"] == 2
    assert "recovered 2/2 parameters" in v["line"] and "5 % of the reference, 3 standard errors" in v["line"]
    assert v["line"].endswith("verdict: identification PASSED on this synthetic experiment")


def test_a_miss_the_data_cannot_see_is_an_identifiability_limit_not_a_failure(script):
    rows = script._table(_fit({"a": 1.01, "c": 0.354}, {"a": 0.01, "c": 0.01}), REF)
    q = chi2.ppf(0.99, 20)  # 37.57
    v = script.identification_verdict(rows, what="Dahl identification", rss_fit=1000.0, rss_reference=1000.0 + 0.5 * q,
                                      n_free=20, correlations={"c": ("a", 0.97)})
    assert v["passed"] and v["identifiability"] == "not_identifiable"
    assert v["chi2_threshold"] == pytest.approx(q) and v["delta_rss_reference"] == pytest.approx(0.5 * q)
    assert "recovered 1/2" in v["line"] and "NOT recovered: c 254 % off" in v["line"]
    assert "correlation +0.970 with a" in v["line"]
    assert "c not identifiable from this experiment" in v["line"] and "not a failure of the fit" in v["line"]
    assert "PASSED on this synthetic experiment (1 parameter(s) not identifiable" in v["line"]


def test_a_miss_the_data_exclude_fails(script):
    rows = script._table(_fit({"a": 1.01, "c": 0.354}, {"a": 0.01, "c": 0.01}), REF)
    v = script.identification_verdict(rows, what="x", rss_fit=1000.0, rss_reference=1000.0 + chi2.ppf(0.99, 20) + 1,
                                      n_free=20)
    assert not v["passed"] and v["identifiability"] == "biased" and "FAILED" in v["line"]


def test_reference_better_than_estimate_is_a_local_minimum(script):
    rows = script._table(_fit({"a": 1.01, "c": 0.354}, {"a": 0.01, "c": 0.01}), REF)
    v = script.identification_verdict(rows, what="x", rss_fit=1000.0, rss_reference=990.0, n_free=20)
    assert not v["passed"] and v["identifiability"] == "local_minimum" and "local minimum" in v["line"]
    assert v["short"].startswith("x FAILED (the fit stopped in a local minimum")
    assert "RSS 990 at the reference, 1000 at the estimate" in v["line"]


def test_not_converged_fails_even_if_recovered(script):
    rows = script._table(_fit({"a": 1.0}, {"a": 0.01}), REF)
    v = script.identification_verdict(rows, what="x", converged=False)
    assert not v["passed"] and "did not converge" in v["line"]


def test_correlations_from_the_covariance(script):
    cov = np.array([[1.0, 0.9 * 2.0, 0.0], [0.9 * 2.0, 4.0, 0.0], [0.0, 0.0, 9.0]])
    c = script._correlations(_fit({"a": 1, "b": 2, "c": 3}, {}, cov=cov))
    assert c["a"] == ("b", pytest.approx(0.9)) and c["b"] == ("a", pytest.approx(0.9))


@pytest.mark.manual  # 4-12 min on the 2-core CI machine: `make test-all`, not `make test`
def test_quick_dahl_refit_leaves_the_bent_valve_minimum(script):
    """The issue's case (wastegate_identify.py --quick): the Dahl refit started from the frictionless fit of
    the friction data stopped at 21 x the reference's RSS (leak_act_tank 254 % off, cda_* 50-84 %) and the
    script called it a success. With the second start (valve restarted) every parameter is recovered and
    the estimate's RSS is at or below the reference's (~3-5 min on the loaded 2-core machine)."""
    from jturbo.actuator import identify as I
    from jturbo.actuator import reference as R

    exps = R.reference_experiments(duration_s=4.0, seed=0)
    exps_d = R.reference_experiments(duration_s=4.0, seed=100, dahl=True)
    fit = I.identify(exps, output_step_s=0.01)
    fit_d0 = I.identify(exps_d, params0=fit.params, output_step_s=0.01, max_steps=40)
    h = I.hysteresis_test(fit_d0, refit=True)
    assert h.needed and h.fit_with is not None
    fd = h.fit_with
    rss_ref = script._reference_rss(I, fd, R.REFERENCE_DAHL_PARAMS)
    rows = script._table(fd, R.REFERENCE_DAHL_PARAMS)
    v = script.identification_verdict(rows, what="Dahl identification", converged=fd.converged, rss_fit=fd.rss,
                                      rss_reference=rss_ref, n_free=fd.n_params,
                                      correlations=script._correlations(fd))
    assert v["passed"], v["line"]
    assert v["recovered"] == v["judged"] == 18
    assert fd.rss <= rss_ref + chi2.ppf(0.99, fd.n_params)
    assert fd.rss < 1.5 * fd.n_residuals  # at the noise level (the stuck fit: 25 x n)
