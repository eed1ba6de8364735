"""``jturbo compare``: acceptance on the GT35V map with the real family registry, output folder rules,
``--json`` keys.

The acceptance run (every registered compressor family x every protocol) is the slowest test of the
lab; it runs once per module and every test reads its results.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from testpaths import CANONICAL, JAX_CACHE, REPO

from jturbo.cli import _COMMANDS, main
from jturbo.compressor import family_names
from jturbo.lab import judge
from jturbo.lab.calibration import band_outputs
from jturbo.lab.protocols import POINT_PROTOCOLS, PROTOCOLS

METRIC_KEYS = ["family", "protocol", "output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n", "status",
               "message", "converged", "n_fits", "value"]
SANITY_KEYS = ["family", "check", "value", "passed", "status", "message"]
GT35V = CANONICAL / "gt35v_compressor.csv"
CACHE = JAX_CACHE
#: the measured results of the acceptance run, with their bounds (tools/expected_compare.py writes it)
EXPECTED = REPO / "tests" / "expected" / "compare_gt35v.json"

#: in-map rows that are not ``ok`` on GT35V, each for a named reason (every other in-map row is ``ok``)
IN_MAP_NOT_OK = {
    **{(f, "mass_flow"): "the family has no Model I" for f in ("mueller", "mlp", "mls", "hybrid")},
    ("mlp_model1", "pressure_ratio"): "the family has no Model II",
    ("mlp_model1", "efficiency"): "the family does not predict efficiency",
    **{("mlp_model1", o): "bands are stated on pressure ratio" for o in band_outputs()},
}
#: fits that stop without convergence on GT35V, with the protocols they belong to (every other fit converges):
#: zslm's Model I fit without the lowest speed line (drop_lowest; also the lowest line's loso fold)
NOT_CONVERGED = {("zslm", "drop_lowest"), ("zslm", "loso")}


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JTURBO_JAX_CACHE", str(CACHE))
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "gt35v"
    code, stdout, stderr = run_cli(["compare", str(GT35V), "--out", str(out), "--json"])
    assert code == 0, stderr[-2000:]
    return out, json.loads(stdout), stderr


def test_compare_is_a_command():
    assert "compare" in _COMMANDS


def test_every_registered_family_under_every_protocol(full):
    out, d, _ = full
    fams = family_names()
    assert fams, "the compressor registry is empty"
    got = {(r["family"], r["protocol"]) for r in d["metrics"]}
    for f in fams:
        for p in POINT_PROTOCOLS:
            assert (f, p) in got, (f, p)
        assert any(r["family"] == f for r in d["sanity"]), f  # the physics protocol
    assert [p["protocol"] for p in d["protocols"]] == list(PROTOCOLS)
    assert all(p["applicable"] for p in d["protocols"])  # GT35V has 7 speed lines
    # every metrics row has a status; nothing fails on GT35V; a row that is not ok carries its reason
    bands = set(band_outputs())
    assert any(r["output"] in bands and r["value"] is not None and np.isfinite(r["value"]) for r in d["metrics"]), \
        "no prediction-band row with a value"
    for r in d["metrics"]:
        assert r["status"] in ("ok", "degenerate", "not_applicable"), r
        if r["status"] != "ok":
            assert r["message"]
        if r["output"] in bands:  # calibration of the bands (issue 24): a number in value, no error statistics
            continue
        if r["status"] in ("ok", "degenerate"):
            assert r["n"] > 0 and r["rms_pct"] >= abs(r["mean_pct"]) - 1e-12
            assert np.isclose(r["rms_pct"] ** 2, r["mean_pct"] ** 2 + r["std_pct"] ** 2, rtol=1e-9)
        if r["status"] == "ok" and r["output"] != "efficiency":  # issue 19: no nonsense marked ok
            assert r["rms_pct"] <= 100.0, r
    # the pole of the rational flow law reached upward (issue 19): 262 % pressure-ratio RMS, degenerate
    for fam in ("canova", "jensen_kristensen"):
        pr = next(r for r in d["metrics"] if r["family"] == fam and r["protocol"] == "drop_highest"
                  and r["output"] == "pressure_ratio")
        assert pr["status"] == "degenerate" and abs(pr["rms_pct"] - 262.2) < 0.5 and "RMS 262 %" in pr["message"]
    # every family has applicable sanity rows, Model I families included (issue 19: no "-")
    for f in fams:
        assert sum(r["passed"] is not None for r in d["sanity"] if r["family"] == f) >= 7, f
    # the ranking: every family once, ok before degenerate, scores ascending within each group
    rk = d["ranking"]
    assert sorted(r["family"] for r in rk) == sorted(fams) and [r["rank"] for r in rk] == list(range(1, len(fams) + 1))
    order = {"ok": 0, "degenerate": 1, "FAILED": 2}
    assert [order[r["status"]] for r in rk] == sorted(order[r["status"]] for r in rk)
    for status in order:
        scores = [r["score"] for r in rk if r["status"] == status]
        assert scores == sorted(scores)
    by = {r["family"]: r for r in rk}
    assert by["canova"]["status"] == by["jensen_kristensen"]["status"] == "degenerate"
    assert by["canova"]["score"] == by["jensen_kristensen"]["score"]  # one flow law, fitted the same way
    assert by["mlp_model1"]["status"] == "degenerate" and "physics: line_fold" in by["mlp_model1"]["reason"]
    loso = [r for r in d["metrics"] if r["protocol"] == "loso" and r["status"] == "ok"
            and r["output"] == "pressure_ratio"]
    assert loso and all(r["n"] == 51 and r["n_fits"] == 7 for r in loso)
    dl = [r for r in d["metrics"] if r["protocol"] == "drop_lowest" and r["status"] == "ok"
          and r["output"] == "pressure_ratio"]
    assert dl and all(r["n"] == 7 for r in dl)  # the 50.4 krpm line
    assert d["map"]["n_points"] == 51 and d["out"] == str(out)


def expected():
    return json.loads(EXPECTED.read_text())


def mismatches(d: dict, e: dict) -> list[str]:
    """Every difference between a ``compare --json`` result ``d`` and the results file ``e`` (the bound rule
    is ``e["rule"]``): rows missing or new, status, convergence, n, numbers outside their bounds."""
    def key(r):
        return r["family"], r["protocol"], r["output"]

    got = {key(r): r for r in d["metrics"]}
    want = {key(r): r for r in e["metrics"]}
    bad = [f"missing row {k}" for k in sorted(want.keys() - got.keys())]
    bad += [f"row {k} is not in {EXPECTED.name}" for k in sorted(got.keys() - want.keys())]
    for k in sorted(want.keys() & got.keys()):
        g, w = got[k], want[k]
        for f in ("status", "converged", "n"):
            if g[f] != w[f]:
                bad.append(f"{k}: {f} {g[f]!r}, expected {w[f]!r}")
        if "bound" in w:
            v = g["rms_pct"] if "rms_pct" in w else g["value"]
            lo, hi = w["bound"]
            if v is None or not lo <= v <= hi:
                bad.append(f"{k}: {'rms_pct' if 'rms_pct' in w else 'value'} {v!r} outside [{lo:.4g}, {hi:.4g}] "
                           f"(measured {w.get('rms_pct', w.get('value')):.4g})")
    return bad


def test_the_results_file_is_the_one_of_this_map_and_registry():
    e = expected()
    assert "rule" in e and "1.2 x" in e["rule"]
    assert e["families"] == sorted(family_names()) and e["map"] == {"n_points": 51, "n_speed_lines": 7}
    bounded = [r for r in e["metrics"] if "bound" in r]
    assert len(bounded) > 300  # every ok row of 10 families x 5 point protocols carries a bound
    for r in bounded:
        v = r.get("rms_pct", r.get("value"))
        assert r["status"] == "ok" and r["bound"][0] <= v <= r["bound"][1], r
        if "rms_pct" in r:  # the rule: [0.5, 1.2] x measured
            assert r["bound"] == pytest.approx([0.5 * v, 1.2 * v], rel=1e-12)
    assert not any("bound" in r for r in e["metrics"] if r["status"] != "ok")


def test_every_number_status_and_convergence_as_measured(full):
    """Every metrics row of the acceptance run against tests/expected/compare_gt35v.json: the same rows,
    statuses, convergence flags and point counts; every ``ok`` RMS (and band number) within its bound."""
    _, d, _ = full
    bad = mismatches(d, expected())
    assert not bad, f"{len(bad)} difference(s) from {EXPECTED.name} (rule: {expected()['rule']}):\n" + \
        "\n".join(bad[:60])


def test_every_family_is_ok_in_map_and_converges_but_the_named_ones(full):
    _, d, _ = full
    for r in d["metrics"]:
        if r["protocol"] == "in_map":
            k = (r["family"], r["output"])
            if k in IN_MAP_NOT_OK:
                assert r["status"] == "not_applicable" and IN_MAP_NOT_OK[k] in r["message"], r
            else:
                assert r["status"] == "ok", r
        if r["output"] in judge.OUTPUTS and r["status"] != "not_applicable":
            assert r["converged"] is ((r["family"], r["protocol"]) not in NOT_CONVERGED), r
    assert d["failures"] == [] and expected()["failures"] == []


def test_sanity_flags_as_measured(full):
    """Which physics checks pass and which fail, per family (spec 08 §8.3): on GT35V every grey-box family
    passes all; ``mlp`` crosses speed lines; ``mlp_model1`` folds, leaves the flow bounds, crosses lines and
    misses zero flow at standstill."""
    _, d, _ = full
    got = {(r["family"], r["check"]): (r["passed"], r["status"]) for r in d["sanity"]}
    want = {(r["family"], r["check"]): (r["passed"], r["status"]) for r in expected()["sanity"]}
    assert got == want
    failed = {k for k, (passed, _) in got.items() if passed is False}
    assert failed == {("mlp", "speed_line_crossings"), ("mlp_model1", "zero_flow_zero_speed"),
                      ("mlp_model1", "stable_branch_monotone"), ("mlp_model1", "line_fold"),
                      ("mlp_model1", "speed_line_crossings"), ("mlp_model1", "choke_flow_monotone"),
                      ("mlp_model1", "flow_bounded")}


def test_ranking_order_on_gt35v(full):
    _, d, _ = full
    rk = d["ranking"]
    want = expected()["ranking"]
    assert [(r["family"], r["status"]) for r in rk] == [(r["family"], r["status"]) for r in want]
    assert [r["family"] for r in rk] == ["mlp", "ellipse", "mls", "hybrid", "zslm", "mueller", "mlp_model1",
                                         "canova", "jensen_kristensen", "canova_staged"]
    for g, w in zip(rk, want):
        if "bound" in w:
            assert w["bound"][0] <= g["score"] <= w["bound"][1], (g, w)


def test_json_keys_are_stable(full):
    _, d, _ = full
    assert list(d["metrics"][0]) == METRIC_KEYS
    assert list(d["sanity"][0]) == SANITY_KEYS
    assert {"metrics", "sanity", "protocols", "failures", "ranking", "map", "out"} == set(d)
    assert list(d["ranking"][0]) == ["rank", "family", "status", "score", "reason", "interval", "coverage"]


def test_the_folder_has_tables_report_and_figures(full):
    out, d, stderr = full
    names = {p.name for p in out.iterdir()}
    assert {"metrics.csv", "sanity.csv", "report.md", "residuals.csv", "comparison.json",
            "map_all_families.png", "residuals.png", "drop_lowest_errors.png"} <= names
    for f in family_names():
        assert f"map_{f}.png" in names
    for png in out.glob("*.png"):
        assert png.stat().st_size > 30_000, png
    report = (out / "report.md").read_text()
    assert "## Ranking" in report and "Gertrud-Violett/TurboTools" in report
    failures = report.split("## Failures and degenerate results")[1].split("## Protocols")[0]
    assert "None:" not in failures and "**canova** / drop_highest / pressure_ratio: degenerate" in failures
    assert "`canova`, `jensen_kristensen` give identical pressure-ratio" in report
    assert not list(out.parent.glob(".gt35v.*"))  # no temporary folders left beside it
    assert "compare" in stderr  # the tqdm progress bar went to stderr


def test_refuses_a_non_empty_folder_without_force(tmp_path):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code, stdout, stderr = run_cli(["compare", str(GT35V), "--out", str(out)])
    assert code == 2 and "not empty" in stderr and "--force" in stderr and stdout == ""
    assert (out / "keep.txt").read_text() == "mine" and [p.name for p in out.iterdir()] == ["keep.txt"]


def test_force_replaces_the_folder_atomically(tmp_path):
    from jturbo.io.output_folder import output_folder

    out = tmp_path / "again"
    with output_folder(out, command="an earlier jturbo run") as earlier:  # --force replaces only these
        (earlier / "old.txt").write_text("old")
    code, stdout, stderr = run_cli(["compare", str(GT35V), "--out", str(out), "--families", "canova",
                                    "--protocols", "in_map,drop_lowest", "--no-figures", "--force"])
    assert code == 0, stderr
    names = sorted(p.name for p in out.iterdir())
    assert "old.txt" not in names and {"metrics.csv", "report.md", "sanity.csv"} <= set(names)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again"]
    assert "ranking on" in stdout and "| 1 | canova | ok |" in stdout


def test_out_is_required(capsys):
    code, stdout, stderr = run_cli(["compare", str(GT35V)])
    assert code == 2 and "--out DIR is required" in stderr and stdout == ""


def test_bad_family_and_protocol_names_exit_2(tmp_path):
    code, _, err = run_cli(["compare", str(GT35V), "--out", str(tmp_path / "x"), "--families", "nope"])
    assert code == 2 and "unknown compressor family 'nope'" in err
    code, _, err = run_cli(["compare", str(GT35V), "--out", str(tmp_path / "y"), "--protocols", "sideways"])
    assert code == 2 and "unknown protocol" in err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
    assert not list(Path(tmp_path).glob(".*"))


def load_compare_maps():
    import importlib.util

    spec = importlib.util.spec_from_file_location("compare_maps", REPO / "fits" / "compare_maps.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_compare_maps_summarises_several_maps(full, tmp_path):
    """Two compressor maps of <= 64 points (the solvers compiled for the acceptance run are reused) and a
    file that is not a map: the summary names the winner per map and the unreadable file."""
    mod = load_compare_maps()
    bad = tmp_path / "not_a_map.csv"
    bad.write_text("# kind: compressor\nspeed_corr_rpm,mass_flow_corr_kg_s,pressure_ratio\n1,0.1,oops\n")
    eck = CANONICAL / "eckardt_impeller_O_pressure_ratio.csv"
    out = tmp_path / "many"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JTURBO_JAX_CACHE", str(CACHE))
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = mod.main([str(GT35V), str(eck), str(bad), "--out", str(out), "--families", "canova,mueller",
                             "--protocols", "in_map,drop_lowest"])
    assert code == 0, err.getvalue()[-2000:]
    names = {p.name for p in out.iterdir()}
    assert {"summary.md", "summary.csv", "wins.csv", "metrics.csv", "sanity.csv", "maps"} <= names
    assert {p.name for p in (out / "maps").iterdir()} == {"gt35v_compressor", "eckardt_impeller_O_pressure_ratio"}
    import pandas as pd

    summary = pd.read_csv(out / "summary.csv")
    assert set(summary["map"]) == {"gt35v_compressor", "eckardt_impeller_O_pressure_ratio"}
    assert set(summary.family) == {"canova", "mueller"}
    wins = pd.read_csv(out / "wins.csv")
    assert set(wins.protocol) == {"in_map", "drop_lowest"}
    assert (wins.groupby("protocol").maps_won.sum() == 2).all()
    text = (out / "summary.md").read_text()
    assert "## Winner per map" in text and "not_a_map" in text and "could not be compared" in text
    metrics = pd.read_csv(out / "metrics.csv")
    assert set(metrics["map"]) == {"gt35v_compressor", "eckardt_impeller_O_pressure_ratio"}
    # refuses to overwrite
    assert mod.main([str(GT35V), "--out", str(out)]) == 2
