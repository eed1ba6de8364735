"""benchmarks/latency.py's arithmetic (no processes started): the issue-26 ratio keys from hand-made
case times, and the two error read-outs the table compares."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def latency():
    spec = importlib.util.spec_from_file_location("latency_bench", REPO / "benchmarks" / "latency.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _jturbo(cold_wall, warm_wall, cold_cpu, warm_cpu):
    split = {k: 0.0 for k in ("startup_s", "import_s", "trace_s", "lower_s", "compile_s", "cache_load_s",
                              "rest_s")} | {"hits": 0, "misses": 0}
    return {"kind": "jturbo", "cold_wall_s": cold_wall, "warm_wall_s": warm_wall, "cold_cpu_s": cold_cpu,
            "warm_cpu_s": warm_cpu, "rss_mib": 1.0, "cold_split": split, "warm_split": split}


def _ref(wall, cpu):
    return {"kind": "ref", "warm_wall_s": wall, "warm_cpu_s": cpu, "rss_mib": 1.0}


def test_ratios_are_jturbo_over_reference(latency):
    cases = {"import_jax": _ref(2.0, 1.0), "import_jturbo": _ref(2.5, 1.2), "scipy_canova": _ref(4.0, 2.0),
             "fit_canova": _jturbo(12.0, 6.0, 8.0, 3.0), "fit_ellipse": _jturbo(20.0, 10.0, 9.0, 5.0),
             "fit_mls": _jturbo(30.0, 16.0, 20.0, 7.0)}
    r = latency.ratios(cases)
    assert r["ratio_fit_canova_warm"] == pytest.approx(1.5)
    assert r["ratio_fit_canova_cold"] == pytest.approx(3.0)
    assert r["ratio_fit_ellipse_warm"] == pytest.approx(2.5)
    assert r["ratio_fit_mls_warm"] == pytest.approx(4.0)
    assert r["ratio_import"] == pytest.approx(1.25)
    assert r["wiebe_warm_s"] is None and r["ratio_actuator_warm"] is None
    assert r["cpu_ratios"]["fit_canova_cold"] == pytest.approx(4.0)
    assert r["cpu_ratios"]["import"] == pytest.approx(1.2)
    assert set(latency.TARGETS) <= set(r)
    table = latency.table(cases)
    assert "| fit_canova | 12.00 | 8.00 | 6.00 | 3.00 |" in table


def test_fit_error_reads_both_outputs(latency):
    assert latency.fit_error(json.dumps({"rms_pr_pct": 1.5, "rms_eff_pts": 0.9})) == 1.5
    jt = {"metrics": [{"output": "efficiency", "rms_pct": 0.9}, {"output": "pressure_ratio", "rms_pct": 1.9}]}
    assert latency.fit_error(json.dumps(jt)) == 1.9
