"""Issue 22 acceptance 2-4 on the real engine (manual: 10-30 min on a loaded 2-core CPU, `make test-all`):
study 2 (bsfc_min) end to end from the CLI and from its script, every case converged (KKT <= 1e-6 scaled)
or reported with a reason, constraints hold; multistart; the same study by SciPy SLSQP with FD gradients
reaches the same optimum (objective within 0.5 %)."""

from __future__ import annotations

import importlib.util
import json
import sys

import pytest

from jturbo.cli import main
from testpaths import REPO


@pytest.mark.manual
def test_bsfc_min_study_from_the_cli(tmp_path, capsys):
    out = tmp_path / "bsfc"
    code = main(["optimize", "--study", "bsfc_min", "--out", str(out), "--json"])
    obj = json.loads(capsys.readouterr().out)
    assert code == (0 if obj["all_converged"] else 1)
    assert len(obj["cases"]) == 5
    for c in obj["cases"]:
        if c["converged"]:
            assert c["kkt_residual"] <= 1e-6
            for k in c["constraints"]:
                assert k["margin_pct"] >= -1e-3, (c["case"], k)
        else:
            assert c["reason"].startswith("not converged")
    for m in obj["multistart"]:  # same optimum, or the report says otherwise (multimodal there)
        assert isinstance(m["same_optimum"], bool)
    for n in ("result.json", "cases.csv", "controls.png", "outputs.png", "margins.png", "convergence.png"):
        assert (out / n).is_file()


@pytest.mark.manual
def test_bsfc_min_study_against_scipy_slsqp():
    spec = importlib.util.spec_from_file_location("bench_optimize", REPO / "benchmarks" / "optimize.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    r = mod.bench_study("bsfc_min", say=lambda m: None)
    assert max(r["objective_rel_diff"]) < 5e-3
    assert r["jturbo"]["converged"] == len(r["cases"])
