"""Stepwise regression (spec 04 §4.3): statistics vs scipy/numpy, recovery of known regressions."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import special, stats

from jturbo.combustion import stepwise as sw
from jturbo.errors import JturboError

VARS = ["rpm", "EGR", "theta_s", "p_b", "T_oil", "hum"]   # T_oil and hum: nothing depends on them
#: thesis forms (3.2)-(3.4) with powers chosen inside the library (the source's are illegible)
TRUTH = {"n": {"1/rpm": 2600.0, "EGR": -1.6, "theta_s": -0.0459},
         "dtheta": {"rpm": 0.0154, "EGR": 60.0, "1/p_b": 18.0},
         "a": {"nn": 0.392, "1/nn": 11.4}}
INTERCEPT = {"n": 1.0, "dtheta": 11.0, "a": -4.2}
NOISE = {"n": 0.02, "dtheta": 0.3, "a": 0.03}


def operating_points(seed, n=33):
    rng = np.random.default_rng(seed)
    d = pd.DataFrame({"rpm": rng.uniform(1100, 2000, n), "EGR": rng.uniform(0, 0.25, n),
                      "theta_s": rng.uniform(-30, -10, n), "p_b": rng.uniform(1.2, 2.5, n),
                      "T_oil": rng.uniform(80, 100, n), "hum": rng.uniform(0.2, 0.8, n),
                      "nn": rng.uniform(1.5, 4.5, n)})
    for resp, terms in TRUTH.items():
        y = np.full(n, INTERCEPT[resp])
        for t, k in terms.items():
            y = y + k * (1.0 / d[t[2:]] if t.startswith("1/") else d[t])
        d[resp] = y + rng.normal(0, NOISE[resp], n)
    return d


def test_p_values_match_scipy():
    for a, b, x in [(0.5, 0.5, 0.3), (16, 0.5, 0.9), (2, 3, 0.999), (14, 0.5, 0.01)]:
        assert sw.betainc(a, b, x) == pytest.approx(special.betainc(a, b, x), rel=1e-12, abs=1e-300)
    assert np.allclose(sw.t_sf_two_sided([0.5, 2.0, 10.0], 28), 2 * stats.t.sf([0.5, 2.0, 10.0], 28), rtol=1e-10)
    assert sw.f_sf(4.2, 1, 28) == pytest.approx(stats.f.sf(4.2, 1, 28), rel=1e-10)
    assert sw.f_sf(0.7, 3, 7) == pytest.approx(stats.f.sf(0.7, 3, 7), rel=1e-10)


def test_ols_statistics_match_textbook_formulas():
    d = operating_points(0)
    X = d[["rpm", "EGR"]]
    m = sw.ols(X, d["dtheta"])
    A = np.column_stack([np.ones(len(d)), X.to_numpy()])
    coef, *_ = np.linalg.lstsq(A, d["dtheta"].to_numpy(), rcond=None)
    res = d["dtheta"].to_numpy() - A @ coef
    s2 = res @ res / (len(d) - 3)
    se = np.sqrt(np.diag(s2 * np.linalg.inv(A.T @ A)))
    assert np.allclose(m.coef, coef, rtol=1e-10) and np.allclose(m.stderr, se, rtol=1e-8)
    r2 = 1 - res @ res / np.sum((d["dtheta"] - d["dtheta"].mean()) ** 2)
    assert m.r2 == pytest.approx(r2) and m.r == pytest.approx(np.sqrt(r2))
    assert m.r2_adj == pytest.approx(1 - (1 - r2) * 32 / 30)
    assert np.allclose(m.pvalue, 2 * stats.t.sf(np.abs(coef / se), 30), rtol=1e-8, atol=1e-300)


def _recover(seed, resp):
    d = operating_points(seed)
    names = (["nn"] if resp == "a" else []) + VARS
    X = sw.build_terms(d, sw.term_library(names, centers=d[names].mean()))
    return sw.stepwise(X, d[resp], response=resp, correction="bonferroni"), X


@pytest.mark.parametrize("resp", ["n", "dtheta", "a"])
def test_stepwise_recovers_true_terms_and_coefficients_over_33_points(resp):
    """Across 8 independent noisy designs of 33 operating points (29-35 candidate terms each): the exact true
    term set in at least 7, every true coefficient within 4 standard errors there, and the nuisance
    variables (T_oil, hum) admitted in at most one of the 8 models."""
    exact, nuisance = 0, 0
    for seed in range(8):
        r, X = _recover(seed, resp)
        assert len(X.columns) >= 29
        nuisance += any(("T_oil" in t or "hum" in t) for t in r.terms)
        if set(r.terms) == set(TRUTH[resp]):
            exact += 1
            c = r.coefficients()
            for t, k in TRUTH[resp].items():
                assert abs(c.loc[t, "coef"] - k) < 4 * c.loc[t, "std_err"], (seed, t)
            assert abs(c.loc["(intercept)", "coef"] - INTERCEPT[resp]) < 4 * c.loc["(intercept)", "std_err"]
            assert r.model.sigma == pytest.approx(NOISE[resp], rel=0.4)
    assert exact >= 7 and nuisance <= 1


def test_criteria_directions_and_report():
    d = operating_points(1)
    X = d[["rpm", "EGR", "theta_s", "p_b", "T_oil", "hum"]].assign(inv_rpm=1 / d["rpm"], inv_pb=1 / d["p_b"])
    for crit in ("aic", "bic"):
        r = sw.stepwise(X, d["dtheta"], response="dtheta", criterion=crit)
        assert {"rpm", "EGR", "inv_pb"} <= set(r.terms)
    back = sw.stepwise(X, d["dtheta"], response="dtheta", direction="backward")
    assert set(back.terms) == {"rpm", "EGR", "inv_pb"}
    fwd = sw.stepwise(X, d["dtheta"], response="dtheta", direction="forward")
    assert set(fwd.terms) == {"rpm", "EGR", "inv_pb"} and [h[0] for h in fwd.history] == ["add"] * 3
    table = sw.regression_table([fwd, sw.stepwise(X, d["n"], response="n")])
    assert list(table.index) == ["dtheta", "n"] and table.loc["dtheta", "R"] > 0.99
    md = sw.to_markdown(table)
    assert md.splitlines()[0].startswith("| parameter | k1 | k2 | k3 | k4 |") and "[inv_pb]" in md
    assert "| (intercept) |" in sw.coefficient_report(fwd)
    with pytest.raises(JturboError, match="p_remove"):
        sw.stepwise(X, d["n"], p_enter=0.1, p_remove=0.05)
    with pytest.raises(JturboError, match="not finite at row"):
        sw.build_terms(d.assign(EGR=0.0), sw.term_library(["EGR"]))
