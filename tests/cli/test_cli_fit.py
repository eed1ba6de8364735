"""``jturbo families`` and ``jturbo fit``: listing, report, --json object, --out folder, errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import jturbo
from jturbo.api import in_map_metrics
from jturbo.cli import main
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"
TURBINE = CANONICAL / "turbotools_fixed_turbine.csv"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_families_lists_names_directions_and_efficiency(capsys):
    code, out, err = run(capsys, "families")
    assert code == 0 and not err
    for name in ("canova", "canova_staged", "jensen_kristensen", "mueller"):
        assert name in out
    mueller = next(line for line in out.splitlines() if line.startswith("mueller"))
    assert "Model II" in mueller and "Model I " not in mueller
    code, out, _ = run(capsys, "families", "--json")
    rows = {r["name"]: r for r in json.loads(out)["families"]}
    assert rows["canova"]["directions"] == ["I", "II"] and rows["canova"]["predicts_efficiency"] is True
    assert rows["mueller"]["directions"] == ["II"]


@pytest.fixture(scope="module")
def jk_fit():
    return jturbo.fit(GT35V, family="jensen_kristensen")


def test_fit_json_is_one_object_matching_the_api(capsys, jk_fit):
    code, out, err = run(capsys, "fit", GT35V, "--family", "jensen_kristensen", "--json")
    assert code == 0, err
    obj = json.loads(out)  # exactly one JSON document on stdout
    assert set(obj) == {"family", "direction", "converged", "params", "metrics"}
    assert obj["family"] == "jensen_kristensen" and obj["direction"] == "II" and obj["converged"] is True
    np.testing.assert_allclose(obj["params"]["flow"]["k3"], jk_fit.params["flow"]["k3"], rtol=1e-9)
    np.testing.assert_allclose(obj["params"]["std"]["flow"]["k3"], jk_fit.param_std["flow"]["k3"], rtol=1e-6)
    want = in_map_metrics(jk_fit, jturbo.read_map(GT35V))
    assert [mt["output"] for mt in obj["metrics"]] == ["pressure_ratio", "efficiency"]
    for got, ref in zip(obj["metrics"], want):
        assert set(got) == {"output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n"}
        assert got["n"] == 51
        for k in ("mean_pct", "std_pct", "rms_pct", "max_pct"):
            assert got[k] == pytest.approx(ref[k], rel=1e-9)


def test_fit_report_and_model1(capsys):
    code, out, _ = run(capsys, "fit", GT35V, "--family", "canova", "--direction", "I")
    assert code == 0
    assert "Model I" in out and "mass_flow" in out and "in-map errors" in out and "flow.k1[0]" in out


def test_fit_out_writes_a_new_folder_atomically(capsys, tmp_path):
    out_dir = tmp_path / "res" / "jk"
    code, out, err = run(capsys, "fit", GT35V, "--family", "jensen_kristensen", "--out", out_dir)
    assert code == 0, err
    assert sorted(p.name for p in out_dir.iterdir()) == [".jturbo-output.json", "fit.png", "metrics.csv", "params.json"]
    params = json.loads((out_dir / "params.json").read_text())
    assert params["family"] == "jensen_kristensen" and "notes" in params and params["nominal_scales"] == []
    rows = list(csv.DictReader((out_dir / "metrics.csv").open()))
    assert [r["output"] for r in rows] == ["pressure_ratio", "efficiency"]
    assert float(rows[0]["rms_pct"]) == pytest.approx(params["metrics"][0]["rms_pct"], rel=1e-9)
    assert (out_dir / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in out_dir.parent.iterdir() if p.name.startswith(".")]  # no temporary left
    code, _, err = run(capsys, "fit", GT35V, "--family", "jensen_kristensen", "--out", out_dir)
    assert code == 2 and "exists and is not empty" in err and "Traceback" not in err


@pytest.mark.parametrize("argv, message", [
    (["--family", "mueller", "--direction", "I"], "sign of the square root"),
    (["--family", "no_such_family"], "unknown compressor family 'no_such_family'"),
])
def test_fit_errors_exit_2_with_a_clear_message(capsys, argv, message):
    code, out, err = run(capsys, "fit", GT35V, *argv)
    assert code == 2 and message in err and "Traceback" not in err


def test_fit_dispatches_turbine_maps_to_the_turbine_families(capsys):
    """A turbine map goes to jturbo.turbine's registry (default canova_turbine, Model I: flow from ratio)."""
    code, out, err = run(capsys, "fit", TURBINE, "--json")
    assert code in (0, 1), err
    obj = json.loads(out)
    assert obj["family"] == "canova_turbine" and obj["direction"] == "I"
    assert [mt["output"] for mt in obj["metrics"]][0] == "mass_flow"
    code, _, err = run(capsys, "fit", TURBINE, "--family", "jensen_kristensen")
    assert code == 2 and "unknown turbine family 'jensen_kristensen'" in err
