"""Degenerate protocol results (issue 19): a prediction out of bounds, at a singularity, folded, or off by
more than the degeneracy threshold is never reported ``ok`` — in the metrics, the ranking, the JSON, the
report and the bar chart; ``direction="I"`` lists a Model II-only family as not applicable; families with
one flow law are named.

``Wild`` is the exact ``Quadratic`` model inside the speeds it was fitted on and 4 x its pressure ratio
above them (a model that blows up when extrapolated upward): its ``drop_highest`` pressure-ratio error is
exactly +300 %, every other protocol exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from lab_families import Quadratic, synthetic_map

from jturbo.compressor.base import CompressorFit
from jturbo.lab import judge
from jturbo.lab.compare import (Comparison, FamilyRun, compare, family_status, ranking_records, ranking_table,
                                sanity_status)

BLOW_UP = 4.0


@dataclass(frozen=True)
class Wild(Quadratic):
    name: ClassVar[str] = "wild_test"
    fitted_top: float = np.inf

    def pressure_ratio(self, params, scales, speed, mass_flow):
        pr = super().pressure_ratio(params, scales, speed, mass_flow)
        return jnp.where(speed > 1.01 * self.fitted_top, BLOW_UP * pr, pr)

    batched_refit: ClassVar[bool] = False

    def fit_procedure(self, m, direction="II", **options):
        f = Quadratic().fit(m, direction, **options)
        return CompressorFit(Wild(fitted_top=float(np.max(m.speed))), f.params, f.scales, f.direction, f.results)


@dataclass(frozen=True)
class OnlyII(Quadratic):
    name: ClassVar[str] = "only_ii_test"
    directions: ClassVar[tuple[str, ...]] = ("II",)


@pytest.fixture(scope="module")
def synth():
    return synthetic_map()


@pytest.fixture(scope="module")
def wild(synth):
    return compare(synth, families=[Quadratic(power=1), Wild()], protocols="in_map,drop_lowest,drop_highest,physics")


def row(c, fam, protocol, output):
    mt = c.metrics
    return mt[(mt.family == fam) & (mt.protocol == protocol) & (mt.output == output)].iloc[0]


# ---- the line checks, on hand-made lines ---------------------------------------------------------------
def test_line_validity_on_hand_lines():
    x = np.linspace(1.0, 2.0, 11)
    # Model I: flow falls to 0.2 at Pi = 1.5, then rises by 0.05 (> 1 % of flow_max 1): a fold at index 5
    y = np.concatenate([np.linspace(0.7, 0.2, 6), 0.2 + np.linspace(0.01, 0.05, 5)])
    n, why = judge.line_validity(x, y, "I", flow_max=1.0, ratio_max=3.0)
    assert n == 6 and why.startswith("fold") and "1.5" in why
    # the same rise relative to a 10x larger map flow is 0.5 % of it: not a fold
    assert judge.line_validity(x, y, "I", flow_max=10.0, ratio_max=3.0) == (11, "")
    # reverse flow at index 3 (then a rise back to 0, a fold at index 4): the first event ends the valid part
    n, why = judge.line_validity(x, np.array([0.9, 0.8, 0.7, -0.1, 0, 0, 0, 0, 0, 0, 0]), "I", 1.0, 3.0)
    assert n == 3 and "reverse flow" in why
    # flow above 1.5 x the largest mapped (1.0) from the start: nothing valid
    assert judge.line_validity(x, np.linspace(1.6, 1.0, 11), "I", 1.0, 3.0)[0] == 0
    # Model II: Pi above 1.5 x the largest mapped (3.0) at index 4; non-finite at index 7
    p = np.array([2.0, 2.5, 3.0, 4.0, 4.6, 5.0, 5.0, np.nan, 1.0, 1.0, 1.0])
    n, why = judge.line_validity(x, p, "II", 1.0, 3.0)
    assert n == 4 and "out of bounds" in why and "4.5" in why
    assert judge.line_validity(x, np.full(11, 2.0), "II", 1.0, 3.0) == (11, "")


# ---- a family that blows up when extrapolated upward ----------------------------------------------------
def test_a_blow_up_is_degenerate_with_its_reasons(wild):
    pr = row(wild, "wild_test", "drop_highest", "pressure_ratio")
    # 4 x the true pressure ratio on the top line: every error exactly +300 %
    assert pr.mean_pct == pytest.approx(100.0 * (BLOW_UP - 1.0), rel=1e-9) and pr.std_pct < 1e-6
    assert pr.status == "degenerate"
    assert "RMS 300 % > 100 %" in pr.message and "out of bounds" in pr.message
    od = row(wild, "wild_test", "drop_highest", "orthogonal_distance")
    assert od.status == "degenerate" and "the predicted line is degenerate" in od.message
    # the inverse (Model I flow) never sees the factor: exact, ok
    assert row(wild, "wild_test", "drop_highest", "mass_flow").status == "ok"
    for p in ("in_map", "drop_lowest"):  # inside the fitted speeds: exact, ok
        r = wild.metrics[(wild.metrics.family == "wild_test") & (wild.metrics.protocol == p)]
        assert (r.status == "ok").all() and r.max_pct.max() < 1e-3  # the distance: chord error of the polyline
    # the sound (if wrong: linear) family is never degenerate
    sound = wild.metrics[wild.metrics.family == "quadratic_test"]
    assert (sound.status == "ok").all() and sound.rms_pct.max() > 0.1


def test_degenerate_results_rank_after_the_sound_ones_and_reach_json_and_report(wild):
    rk = wild.ranking()
    assert list(rk.family) == ["quadratic_test", "wild_test"]
    assert list(rk.status) == ["ok", "degenerate"] and rk["rank"].tolist() == [1, 2]
    assert "drop_highest: pressure_ratio, orthogonal_distance" in rk.reason.iloc[1]
    d = wild.to_json_dict()
    assert [(r["rank"], r["family"], r["status"]) for r in d["ranking"]] == [(1, "quadratic_test", "ok"),
                                                                             (2, "wild_test", "degenerate")]
    assert d["ranking"][1]["score"] == pytest.approx(rk.score.iloc[1])
    assert {r["status"] for r in d["metrics"]} >= {"degenerate"}
    from jturbo.lab.report import report_markdown

    text = report_markdown(wild)
    section = text.split("## Failures and degenerate results")[1].split("## Protocols")[0]
    assert "None:" not in section and "**Degenerate results**" in section
    assert "**wild_test** / drop_highest / pressure_ratio" in section and "quadratic_test" not in section
    assert "- **wild_test** (degenerate):" in text.split("## Ranking")[1]


def test_a_huge_outlier_is_clipped_in_the_bar_chart(synth):
    """drop_lowest RMS of 3, 4, 5 % and one of 4014 %: the panel ends at 6 x the median, the value is
    printed, the degenerate bar is tagged."""
    fams = ["a", "b", "c", "d"]
    rms = {"a": 3.0, "b": 4.0, "c": 5.0, "d": 4014.0}
    rows = []
    for f in fams:
        for p, v in (("in_map", 1.0), ("drop_lowest", rms[f])):
            for o in judge.OUTPUTS:
                rows.append({"family": f, "protocol": p, "output": o, "mean_pct": v, "std_pct": 0.0, "rms_pct": v,
                             "max_pct": v, "n": 6, "status": "degenerate" if (f == "d" and p != "in_map") else "ok",
                             "message": "", "converged": True, "n_fits": 1})
    c = Comparison(synth, pd.DataFrame(rows), pd.DataFrame(columns=["family", "check", "value", "passed", "status",
                                                                     "message"]),
                   pd.DataFrame(), {f: FamilyRun(f, None, "II") for f in fams}, {}, [], {}, {"families": {}})
    from jturbo.lab.figures import BAR_CLIP_MEDIANS, drop_lowest_figure

    fig = drop_lowest_figure(c)
    ax = fig.axes[0]
    med = np.median([1.0] * 4 + [3.0, 4.0, 5.0, 4014.0] * 2)
    assert ax.get_ylim()[1] == pytest.approx(1.15 * BAR_CLIP_MEDIANS * med)
    texts = [t.get_text() for t in ax.texts]
    assert "4.01e+03" in texts and "degenerate" in texts


# ---- ranking rules on hand-made results ----------------------------------------------------------------
def test_ranking_order_ok_degenerate_failed_not_applicable(synth):
    """A degenerate family with the best score still ranks after a sound one; a failed one after both; a
    family that does not apply gets no rank."""
    scores = {"sound": 5.0, "bad": 1.0, "broken": 0.5, "absent": np.nan}
    status = {"sound": "ok", "bad": "degenerate", "broken": "ok", "absent": "not_applicable"}
    rows = [{"family": f, "protocol": p, "output": "orthogonal_distance", "mean_pct": v, "std_pct": 0.0,
             "rms_pct": v, "max_pct": v, "n": 3, "status": status[f], "message": "m", "converged": True, "n_fits": 1}
            for f, v in scores.items() for p in ("in_map", "drop_lowest")]
    runs = {f: FamilyRun(f, Quadratic(), "II") for f in scores}
    runs["absent"] = FamilyRun("absent", OnlyII(), None, error="the family supports Model II only, not Model I")
    c = Comparison(synth, pd.DataFrame(rows), pd.DataFrame(columns=["family", "check", "value", "passed", "status",
                                                                     "message"]),
                   pd.DataFrame(), runs, {"in_map": None, "drop_lowest": None},
                   [{"family": "broken", "protocol": "in_map", "what": "fit", "message": "it raised"}], {},
                   {"families": {}})
    rk = ranking_table(c)
    assert list(rk.family) == ["sound", "bad", "broken", "absent"]
    assert list(rk.status) == ["ok", "degenerate", "FAILED", "not_applicable"]
    assert rk["rank"].tolist() == [1, 2, 3, None]
    assert rk.score.tolist()[:3] == [5.0, 1.0, 0.5]
    assert family_status(c, "absent") == ("not_applicable", "the family supports Model II only, not Model I")
    assert [r["rank"] for r in ranking_records(c)] == [1, 2, 3, None]


def test_sanity_statuses():
    assert sanity_status("line_fold", False) == "degenerate"
    assert sanity_status("pressure_ratio_bounded", False) == "degenerate"
    assert sanity_status("speed_line_crossings", False) == "violated"
    assert sanity_status("non_finite", False) == "failed" and sanity_status("fit", False) == "failed"
    assert sanity_status("c1_slope_jump", True) == "ok" and sanity_status("physics", None) == "not_applicable"


def test_direction_i_lists_a_model_ii_only_family_as_not_applicable(synth):
    c = compare(synth, families=[Quadratic(), OnlyII()], protocols="in_map", direction="I", sanity=None)
    rk = c.ranking()
    assert list(rk.family) == ["quadratic_test", "only_ii_test"]
    assert list(rk.status) == ["ok", "not_applicable"] and rk["rank"].tolist() == [1, None]
    assert "Model II only" in rk.reason.iloc[1]
    j = c.to_json_dict()["ranking"][1]
    assert j["status"] == "not_applicable" and j["rank"] is None and j["score"] is None


# ---- one flow law, two families --------------------------------------------------------------------------
def test_families_note_names_canova_and_jensen_kristensen():
    from jturbo.cli.families import family_rows, flow_law_notes

    rows = {r["name"]: r for r in family_rows()}
    assert rows["canova"]["same_flow_predictions_as"] == ["jensen_kristensen"]
    assert set(rows["canova"]["shares_flow_law_with"]) == {"canova_staged", "jensen_kristensen"}
    assert rows["canova_staged"]["same_flow_predictions_as"] == []  # same law, its own staged fit
    assert rows["mueller"]["shares_flow_law_with"] == []
    notes = flow_law_notes(list(rows.values()))
    assert any("canova, jensen_kristensen also fit it the same way: identical pressure-ratio" in n for n in notes)


def test_report_names_families_with_identical_flow_results(synth):
    """Quadratic and a subclass with its own efficiency law: one flow law, identical flow numbers."""

    @dataclass(frozen=True)
    class OtherEff(Quadratic):
        name: ClassVar[str] = "other_eff_test"

        def efficiency(self, params, scales, speed, mass_flow):
            return 0.9 * super().efficiency(params, scales, speed, mass_flow)

    c = compare(synth, families=[Quadratic(), OtherEff()], protocols="in_map", sanity=None, curves=False)
    from jturbo.lab.report import identical_flow_laws

    (note,) = identical_flow_laws(c)
    assert "`quadratic_test`, `other_eff_test` give identical" in note and "Quadratic.pressure_ratio" in note
