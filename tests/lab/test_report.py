"""jturbo.lab.report: the files of a comparison folder, their content and the Markdown report."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from testpaths import CANONICAL
from lab_families import Broken, Quadratic, synthetic_map

from jturbo.lab.compare import METRIC_COLUMNS, SANITY_COLUMNS, compare
from jturbo.lab.report import markdown_table, report_markdown, software_versions, write_report


@pytest.fixture(scope="module")
def comparison():
    return compare(synthetic_map(), families=[Quadratic(), Broken(nan_below=55000.0)])


@pytest.fixture(scope="module")
def folder(comparison, tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    write_report(comparison, d, command="jturbo compare test", path="synthetic.csv", dpi=60)
    return d


def test_every_file_is_written(folder):
    names = {p.name for p in folder.iterdir()}
    assert {"metrics.csv", "sanity.csv", "residuals.csv", "comparison.json", "report.md",
            "map_quadratic_test.png", "map_broken_test.png", "map_all_families.png", "residuals.png",
            "drop_lowest_errors.png"} <= names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left


def test_tables_round_trip(comparison, folder):
    mt = pd.read_csv(folder / "metrics.csv", keep_default_na=False, na_values=[""])
    assert list(mt.columns) == list(METRIC_COLUMNS)
    assert len(mt) == len(comparison.metrics)
    ok = comparison.metrics.status == "ok"
    assert np.allclose(mt.rms_pct[ok], comparison.metrics.rms_pct[ok], rtol=1e-9, atol=1e-15, equal_nan=True)
    assert np.allclose(mt.value, comparison.metrics.value, rtol=1e-9, atol=1e-15, equal_nan=True)
    assert list(mt.status) == list(comparison.metrics.status)
    sn = pd.read_csv(folder / "sanity.csv")
    assert list(sn.columns) == list(SANITY_COLUMNS) and len(sn) == len(comparison.sanity)
    res = pd.read_csv(folder / "residuals.csv")
    loso = res[(res.family == "quadratic_test") & (res.protocol == "loso") & (res.output == "pressure_ratio")]
    assert sorted(loso.point) == list(range(30))  # every point judged once
    d = json.loads((folder / "comparison.json").read_text())
    assert set(d) >= {"metrics", "sanity", "protocols", "failures", "map"}
    assert len(d["metrics"]) == len(comparison.metrics)


def test_report_markdown_content(comparison, folder):
    text = (folder / "report.md").read_text()
    for needle in ("# Model family comparison — synthetic quadratic map", "## Ranking", "## Failures",
                   "## Protocols", "## Per family", "### quadratic_test", "### broken_test", "## Settings",
                   "## Software", "source: tests/lab/lab_families.py", "file: synthetic.csv",
                   "command: `jturbo compare test`", "![quadratic_test](map_quadratic_test.png)",
                   "(map_all_families.png)", "(residuals.png)", "(drop_lowest_errors.png)"):
        assert needle in text, needle
    assert f"jax: {software_versions()['jax']}" in text
    # the broken family is named in the failures and ranked last
    fail = text.split("## Failures")[1].split("## Protocols")[0]
    assert "**broken_test**" in fail and "quadratic_test" not in fail
    ranking = text.split("## Ranking")[1].split("Rule:")[0]
    lines = [ln for ln in ranking.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert lines[0].startswith("| 1 | quadratic_test | ok") and lines[-1].startswith("| 2 | broken_test | FAILED")
    for f in ("map_quadratic_test.png", "residuals.png"):
        assert (folder / f).stat().st_size > 10_000


def test_markdown_table_formatting():
    df = pd.DataFrame({"name": ["a|b", "c"], "x": [1.23456, np.nan], "n": [3, 4], "big": [1.5e7, 2e-6],
                       "ok": [True, False]})
    t = markdown_table(df, 2).splitlines()
    assert t[0] == "| name | x | n | big | ok |" and t[1] == "| --- | --- | --- | --- | --- |"
    assert t[2] == "| a\\|b | 1.23 | 3 | 1.50e+07 | yes |"
    assert t[3] == "| c | – | 4 | 2.00e-06 | no |"


def test_report_for_a_real_map_names_its_provenance(comparison):
    from jturbo.io import read_map

    m = read_map(CANONICAL / "gt35v_compressor.csv")
    c = comparison
    c2 = type(c)(m, c.metrics.iloc[:0], c.sanity.iloc[:0], c.residuals.iloc[:0], {}, {}, [], c.settings,
                 {"families": {}, "total_s": 0.0})
    text = report_markdown(c2)
    assert "Gertrud-Violett/TurboTools" in text and "T_ref 298 K" in text and "7 speed lines, 51 points" in text
