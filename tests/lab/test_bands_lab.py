"""The lab's band calibration (jturbo.lab.calibration): coverage / width / interval-score rows recomputed
by hand from the fold fits, the held-out points never in their own band, ranking by interval score, the
report section, the CLI options of ``jturbo compare`` and ``jturbo fit --bands``."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from lab_families import Quadratic, synthetic_map

from jturbo.cli import main
from jturbo.compressor import bands as bd
from jturbo.lab import calibration
from jturbo.lab.compare import CompareError, compare
from jturbo.lab.report import report_markdown
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"
PROTOCOLS = "in_map,drop_lowest,drop_highest,loso"


@dataclass(frozen=True)
class Linear(Quadratic):
    """The wrong model for data made by Quadratic: Pi falls linearly with flow."""

    name: ClassVar[str] = "linear_test"
    power: int = 1


@pytest.fixture(scope="module")
def noisy():
    return synthetic_map(noise=0.01, seed=11, n=8)


@pytest.fixture(scope="module")
def comparison(noisy):
    return compare(noisy, families=[Quadratic(), Linear()], protocols=PROTOCOLS, sanity=None,
                   curves=False, rank_by="interval")


def value(c, protocol, output, family="quadratic_test"):
    mt = c.metrics
    r = mt[(mt.family == family) & (mt.protocol == protocol) & (mt.output == output)]
    assert len(r) == 1, (protocol, output)
    return r.iloc[0]


def test_band_rows_equal_a_recomputation_from_the_fold_fits(noisy, comparison):
    """drop_lowest: the band of the drop_lowest fit, its discrepancy learnt from the loso residuals of the
    other lines only (computed here from the loso fold fits), judged on the lowest line by hand."""
    run = comparison.runs["quadratic_test"]
    lowest = int(np.argmin(noisy.line_speeds))
    records = []
    for ff in run.folds["loso"]:
        i = ff.split.held_out[0]
        if i == lowest:
            continue
        records.append(bd.held_out(ff.fit, noisy.select(ff.split.fit), noisy.select(ff.split.judge)))
    ff = run.folds["drop_lowest"][0]
    b = bd.base_bands(ff.fit, noisy.select(ff.split.fit), discrepancy=bd.discrepancy_from(records))
    mj = noisy.select(ff.split.judge)
    lo, _, hi = b.pressure_ratio(mj.speed, mj.mass_flow)
    y = np.asarray(mj.pressure_ratio)
    inside = (y >= lo) & (y <= hi)
    score = (hi - lo) + 20 * np.maximum(lo - y, 0) + 20 * np.maximum(y - hi, 0)
    assert value(comparison, "drop_lowest", "coverage_90").value == pytest.approx(inside.mean())
    assert value(comparison, "drop_lowest", "band_width").value == pytest.approx(np.mean(100 * (hi - lo) / y))
    assert value(comparison, "drop_lowest", "interval_score").value == pytest.approx(np.mean(100 * score / y))
    assert value(comparison, "drop_lowest", "coverage_90").n == y.size


def test_the_true_family_is_calibrated_and_the_wrong_one_is_not(comparison):
    """Quadratic made the data: its loso bands cover about 90 % of the 40 held-out points and are narrow;
    the linear model is wrong: its bands are wider (a larger in-map residual and discrepancy)."""
    true_cov = value(comparison, "loso", "coverage_90").value
    assert 0.75 <= true_cov <= 1.0
    assert (value(comparison, "loso", "band_width", "linear_test").value
            > 2 * value(comparison, "loso", "band_width").value)
    # the interval score ranks the true family first
    rk = comparison.ranking()
    assert list(rk.family)[0] == "quadratic_test" and np.isfinite(rk.interval.iloc[0])
    assert rk.interval.iloc[0] < rk.interval.iloc[1]
    assert comparison.settings["rank_by"] == "interval"


def test_report_explains_the_band_metrics(comparison):
    text = report_markdown(comparison)
    assert "## Prediction bands (calibration)" in text and "interval score" in text
    assert "ranking ordered by: `interval`" in text


def test_bad_options_raise_clear_errors(noisy):
    with pytest.raises(CompareError, match="rank_by"):
        compare(noisy, families=[Quadratic()], protocols="in_map", rank_by="nope")
    with pytest.raises(CompareError, match="physics_weight"):
        compare(noisy, families=[Quadratic()], protocols="in_map", physics_weight=-1)


def test_without_loso_the_discrepancy_is_zero_and_said_so(noisy, comparison):
    from jturbo.lab.comparison import _row

    run = comparison.runs["quadratic_test"]
    no_loso = dataclasses.replace(run, folds={k: v for k, v in run.folds.items() if k != "loso"})
    plans = {k: v for k, v in comparison.plans.items() if k != "loso"}
    rows = calibration.band_rows(no_loso, noisy, plans, row=_row)
    r = next(r for r in rows if r["protocol"] == "drop_lowest" and r["output"] == "coverage_90")
    assert r["status"] == "ok" and "no loso protocol" in r["message"]
    assert {r["protocol"] for r in rows} == set(plans)
    c0 = compare(noisy, families=[Quadratic()], protocols="in_map", sanity=None, curves=False, bands=False)
    assert not c0.metrics.output.isin(calibration.band_outputs()).any()


def test_fit_bands_cli_writes_the_bands(tmp_path, capsys):
    out = tmp_path / "fit"
    code = main(["fit", str(GT35V), "--family", "canova", "--bands", "--json", "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    obj = json.loads(stdout)
    b = obj["bands"]
    assert b["level"] == 0.9 and b["method"] == {"pressure_ratio": "delta", "efficiency": "delta"}
    assert set(b["discrepancy"]["pressure_ratio"]) == {"below", "between", "above"}
    assert all(v >= 0 for v in b["discrepancy"]["pressure_ratio"].values())
    assert json.loads((out / "params.json").read_text())["bands"] == b
    assert (out / "fit.png").stat().st_size > 10_000
    code = main(["fit", str(CANONICAL / "turbotools_fixed_turbine.csv"), "--bands"])
    _, err = capsys.readouterr()
    assert code == 2 and "--bands" in err
