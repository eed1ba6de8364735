"""Grey-box families on real maps: GT35V accuracy, every canonical compressor map, extrapolation (spec 02 §2.8)."""

from __future__ import annotations

import numpy as np
import pytest

import greybox_cache as cache
import greybox_checks as checks
import every_map
from testpaths import COMPRESSOR_MAPS, load_script
from jturbo.api import in_map_metrics
from jturbo.compressor import scales as sc
from jturbo.compressor.mueller import line_coefficients
from jturbo.lab.accuracy_table import accuracy_rows, markdown_table
from jturbo.lab.sanity import checks_for_items, sanity_scores

#: the jturbo.lab.sanity checks that score spec 02 §2.8 items 1, 2, 4, 5, 6
SANITY_ITEMS = checks_for_items(1, 2, 4, 5, 6)  # spec 02 §2.8 items 1, 2, 4, 5, 6

FAMILIES = ("canova", "canova_staged", "jensen_kristensen", "mueller")


def metrics(family):
    return {mt["output"]: mt for mt in in_map_metrics(cache.gt35v_fit(family), cache.gt35v())}


@pytest.mark.parametrize("family", ["canova", "jensen_kristensen"])
def test_gt35v_accuracy_of_the_joint_rational_families(family):
    """Acceptance (issue): all 7 lines, Model II pressure-ratio RMS <= 2.0 %, efficiency RMS <= 2.5 points."""
    mt = metrics(family)
    assert cache.gt35v_fit(family).converged
    assert mt["pressure_ratio"]["n"] == 51 and mt["efficiency"]["n"] == 51
    assert mt["pressure_ratio"]["rms_pct"] <= 2.0
    assert mt["efficiency"]["rms_pct"] <= 2.5


def test_every_canonical_compressor_map_with_every_family(tmp_path):
    """No NaN anywhere, nominal scales reported where the map lacks them; every one of the 18 canonical maps
    (the list asserted by name) with every grey-box family: convergence and in-map errors against
    tests/expected/every_map_compressor.json (ceiling 1.2 x measured; the fits that do not converge are
    named there). The table is written to a file and printed (shown with ``pytest -s``)."""
    names = every_map.map_names()
    rows = accuracy_rows(COMPRESSOR_MAPS, FAMILIES)
    text = markdown_table(rows)
    out = tmp_path / "greybox_accuracy.md"
    out.write_text(text + "\n")
    print(f"\n{text}\n(written to {out})")
    assert len(rows) == len(COMPRESSOR_MAPS) * len(FAMILIES)
    for r in rows:
        assert r["error"] is None, r
        assert r["nan"] is False, r
        assert np.isfinite(r["ratio_rms_pct"]), r
    gas_turbine = [r for r in rows if r["map"].startswith(("npss_", "gspy_"))]
    assert gas_turbine and all("radius_m" in r["nominal"] for r in gas_turbine)
    assert all(any("nominal scales" in n for n in r["notes"]) for r in gas_turbine)
    gt35 = [r for r in rows if r["map"] == "gt35v_compressor"]
    assert all(r["nominal"] == [] for r in gt35)
    bad = []
    for fam in FAMILIES:
        per = {r["map"]: every_map.accuracy_table_row(r) for r in rows if r["family"] == fam}
        assert list(per) == names, fam
        bad += every_map.mismatches(fam, per)
    assert not bad, "\n".join(bad)


@pytest.fixture(scope="module")
def speeds():
    return checks.extrapolation_speeds(cache.gt35v())


@pytest.mark.parametrize("family", FAMILIES)
def test_extrapolation_to_20_krpm_and_zero_flow_is_physical(family, speeds):
    """spec 02 §2.8 items 1, 2, 4, 5, 6 on GT35V, from 20 krpm to the top speed and from zero flow: by the
    lab's sanity scores (jturbo.lab.sanity) and by this file's own, stricter checks (greybox_checks:
    single-peaked efficiency, JAX derivatives continuous beyond the flow limit and at zero speed)."""
    m = cache.gt35v()
    fit = cache.gt35v_fit(family)
    right_of = None
    if family == "mueller":  # item 2 holds right of the zero-slope line (the top of each parabola)
        def right_of(s):
            return float(line_coefficients(fit.params["flow"], sc.mach(fit.scales, s))[0])
    results = {
        1: checks.item1_zero_flow_zero_speed(fit, m),
        2: checks.item2_non_increasing(fit, speeds, right_of),
        4: checks.item4_no_crossing(fit, speeds),
        5: checks.item5_efficiency(fit, speeds),
        6: checks.item6_bounded_c1(fit, speeds, flow_scale=float(np.max(m.mass_flow))),
    }
    failed = {k: v[1] for k, v in results.items() if not v[0]}
    rows = {r["check"]: r for r in sanity_scores(fit, m, speed_min=20000.0)}
    failed.update({c: rows[c]["message"] for c in SANITY_ITEMS if rows[c]["passed"] is not True})
    assert not failed, failed


def test_greybox_table_script_writes_only_a_new_file(tmp_path, gt35v_path, capsys):
    """fits/compressor_greybox_table.py: an existing --out is refused before any fit (exit 2, file kept); a
    new one gets the printed table, one row per family, for the maps of --maps."""
    script = load_script("fits/compressor_greybox_table.py")
    kept = tmp_path / "mine.md"
    kept.write_text("my notes\n")
    assert script.main(["--out", str(kept)]) == 2
    assert kept.read_text() == "my notes\n" and "exists" in capsys.readouterr().err
    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / gt35v_path.name).write_bytes(gt35v_path.read_bytes())
    out = tmp_path / "table.md"
    assert script.main(["--maps", str(maps), "--out", str(out)]) == 0
    rows = [ln for ln in out.read_text().splitlines() if ln.startswith("| gt35v_compressor |")]
    assert [ln.split("|")[2].strip() for ln in rows] == list(FAMILIES)
    assert out.read_text() in capsys.readouterr().out
