"""The docs' tables of measured results are the results files' numbers (tools/results_tables.py).

The results files of ``tests/expected/`` are what the suite asserts (compare on GT35V, every canonical map,
the data-driven study); the docs render their tables from them and state some of their numbers in prose.
These tests fail when a page's table differs from its rendering (a file was re-measured and the docs were
not re-rendered, or a table was edited by hand) or a number in the prose differs from the file.
"""

from __future__ import annotations

import re
import sys

import pytest
from testpaths import REPO

sys.path.insert(0, str(REPO / "tools"))
import results_tables as rt  # noqa: E402

sys.path.insert(0, str(REPO / "tests" / "compressor"))
import data_driven_numbers as dd  # noqa: E402


def test_every_results_table_in_the_docs_is_rendered_from_its_file():
    stale = [str(p.relative_to(REPO)) for p in rt.stale()]
    assert not stale, f"tables differ from tests/expected/ in {stale}: run python tools/results_tables.py --write"


def test_every_table_is_shown_on_a_page_and_the_pages_are_the_expected_ones():
    used = {m["name"] for p in rt.pages() for m in rt.BLOCK.finditer(p.read_text())}
    assert used == set(rt.TABLES)
    assert {str(p.relative_to(REPO)) for p in rt.pages()} == {
        "docs/compressor_greybox_accuracy.md", "docs/families.md", "docs/guide/compare.md"}


def test_the_rendered_tables_hold_every_row_of_their_files():
    body = {name: [ln for ln in fn().splitlines()[2:]] for name, fn in rt.TABLES.items()}
    grey = rt.load("every_map_compressor")
    assert rt.greybox_families(grey) == ["canova", "canova_staged", "jensen_kristensen", "mueller"]
    assert len(body["greybox_accuracy"]) == len(grey["maps"]) * 4 == 72
    row = next(ln for ln in body["greybox_accuracy"] if ln.startswith("| gt35v_compressor | canova |"))
    want = grey["families"]["canova"]["gt35v_compressor"]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == str(want["n_points"]) and cells[5] == f"{want['ratio_rms_pct']:.2f}"
    assert cells[8] == f"{want['eff_rms_pts']:.2f}"
    compare = rt.load("compare_gt35v")
    assert [ln.split("|")[2].strip() for ln in body["compare_gt35v"]] == [r["family"] for r in compare["ranking"]]
    assert len(body["penalised_gt35v"]) == len(dd.FAMILIES)


def test_an_unknown_results_block_is_named():
    text = "<!-- results: no_such_table -->\n<!-- /results: no_such_table -->\n"
    with pytest.raises(KeyError, match="no_such_table"):
        rt.render(text, "page.md")


def test_the_numbers_in_the_families_page_prose_are_the_files():
    text = re.sub(r"\s+", " ", (REPO / "docs" / "families.md").read_text())
    want = dd.load()
    d_pr, d_eff = dd.mlp_penalty_change(want)
    assert f"at {d_pr:+.2f} % pressure-ratio and {d_eff:.2f} points efficiency RMS" in text
    loso = want["mls_loso"]
    assert f"all lines {loso['all_pct']:.2f} %, interior lines {loso['interior_pct']:.2f} %" in text
    m1 = want["mlp_model1_flow_rms_pct"]
    assert f"reaches {m1['0.0']:.2f} % flow RMS plain" in text and f"and {m1['3.0']:.2f} % with penalties" in text
