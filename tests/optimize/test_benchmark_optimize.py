"""benchmarks/optimize.py runs a case end to end and both solvers agree (acceptance 3 machinery)."""

from __future__ import annotations

import importlib.util
import json
import sys

from testpaths import REPO


def _load():
    spec = importlib.util.spec_from_file_location("bench_optimize", REPO / "benchmarks" / "optimize.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_benchmark_case_runs_and_solvers_agree():
    bench = _load()
    report = bench.bench(["hs35"], instances=4, repeats=1, seed=3)
    (row,) = report["cases"]
    assert row["jturbo"]["converged"] == 4 and row["scipy_slsqp_fd"]["converged"] == 4
    assert row["objective_max_rel_diff"] < 1e-6  # SciPy with FD gradients at ftol 1e-10
    assert row["jturbo"]["evaluations"] >= 4 * (row["jturbo"]["iterations_mean"] + 1)
    assert row["scipy_slsqp_fd"]["evaluations"] > row["jturbo"]["gradient_evaluations"]  # FD costs n+1 per gradient
    json.dumps(report)  # serialisable as --json prints it
    assert "hs35" in bench.table(report)
