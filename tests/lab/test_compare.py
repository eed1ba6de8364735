"""jturbo.lab.compare on tiny analytic families: bookkeeping, metric arithmetic, failures, batching.

The families (tests/lab/lab_families.py) are closed-form, so every number has an independent truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
import pytest
from lab_families import SEEN, TRUE, Broken, Quadratic, Spy, synthetic_map

from jturbo.compressor.base import CompressorFit
from jturbo.compressor.scales import scales_for
from jturbo.lab import judge
from jturbo.lab.compare import METRIC_COLUMNS, CompareError, compare
from jturbo.lab.metrics import error_stats, errors_pct
from jturbo.lab.protocols import POINT_PROTOCOLS, plan

N_LINES = 5


@dataclass(frozen=True)
class Raiser(Quadratic):
    name: ClassVar[str] = "raiser_test"
    batched_refit: ClassVar[bool] = False

    def fit_procedure(self, m, direction="II", **options):
        raise RuntimeError("this family always fails to fit")


@dataclass(frozen=True)
class OnlyII(Quadratic):
    name: ClassVar[str] = "only_ii_test"
    directions: ClassVar[tuple[str, ...]] = ("II",)


@pytest.fixture(scope="module")
def synth():
    return synthetic_map()


#: NaN below 55 krpm: outside the synthetic map (60-140 krpm), inside ``synth_low``'s (50-140 krpm)
BROKEN = Broken(nan_below=55000.0)


@pytest.fixture(scope="module")
def comparison(synth):
    SEEN.clear()
    c = compare(synth, families=[Quadratic(), Spy(), BROKEN])
    c.seen = list(SEEN)
    return c


@pytest.fixture(scope="module")
def comparison_low():
    """The broken family on a map whose lowest line (50 krpm) it returns NaN on."""
    return compare(synthetic_map(speeds=(50000.0, 80000.0, 100000.0, 120000.0, 140000.0)), families=[BROKEN])


def rows(c, family, protocol=None, output=None):
    mt = c.metrics
    sel = mt.family == family
    if protocol:
        sel &= mt.protocol == protocol
    if output:
        sel &= mt.output == output
    return mt[sel]


def test_every_family_protocol_and_output_has_a_row(comparison):
    mt = comparison.metrics
    assert list(mt.columns) == list(METRIC_COLUMNS)
    assert len(mt[mt.output.isin(judge.OUTPUTS)]) == 3 * len(POINT_PROTOCOLS) * len(judge.OUTPUTS)
    assert set(mt.status) <= {"ok", "failed", "not_applicable"}
    assert set(comparison.sanity.family) == {"quadratic_test", "spy_test", "broken_test"}
    loso = rows(comparison, "quadratic_test", "loso", "pressure_ratio").iloc[0]
    assert loso.n == 30 and loso.n_fits == N_LINES


def test_an_exact_family_is_judged_exact_under_every_protocol(comparison):
    for fam in ("quadratic_test", "spy_test"):
        r = rows(comparison, fam)
        assert (r.status == "ok").all() and r.converged.all()
        for out in ("pressure_ratio", "mass_flow", "efficiency"):
            assert rows(comparison, fam, output=out).max_pct.max() < 1e-8
        # the polyline through 513 samples of a curved line: chord error only
        assert rows(comparison, fam, output="orthogonal_distance").max_pct.max() < 1e-3
    assert comparison.runs["quadratic_test"].mode.startswith("batched")
    # its own fit: not batchable; drop_lowest / drop_highest train on the loso folds of the end lines
    assert comparison.runs["spy_test"].mode == "loop (7 fits; 2 equal training sets reused)"


def test_the_judged_points_were_never_fitted(synth, comparison):
    """Spy records the maps its fit was given, in split order (in_map, drop_*, every loso fold); a
    training set equal to an earlier one (drop_lowest = the loso fold of the lowest line, drop_highest
    that of the top line) is not fitted again (jturbo.compressor.memo)."""
    splits = [s for p in POINT_PROTOCOLS for s in plan(synth, p).splits]
    assert len(splits) == 4 + N_LINES
    distinct = []
    for s in splits:
        if not any(np.array_equal(s.fit, d) for d in distinct):
            distinct.append(s.fit)
    assert len(comparison.seen) == len(distinct) == 2 + N_LINES
    pts = np.column_stack([synth.speed, synth.mass_flow, synth.pressure_ratio])
    seen_sets = [{tuple(r) for r in np.column_stack([m.speed, m.mass_flow, m.pressure_ratio])}
                 for m in comparison.seen]
    assert seen_sets == [{tuple(r) for r in pts[d]} for d in distinct]
    for s in splits:
        fitted = {tuple(r) for r in pts[s.fit]}
        judged = {tuple(r) for r in pts[s.judge]}
        assert seen_sets.count(fitted) == 1
        if s.protocol != "in_map":
            assert not (fitted & judged) and judged


@pytest.mark.parametrize("batch", [True, False])
def test_a_corrupted_judged_line_cannot_change_the_fit(synth, batch):
    """Line 0 gets wrong pressure ratios and efficiencies: the fits that do not see it recover the true
    parameters exactly, the fits that see it do not (batched and one-by-one alike)."""
    bad = synth.replace(pressure_ratio=np.where(np.asarray(synth.line) == 0, 1.3 * synth.pressure_ratio,
                                                synth.pressure_ratio),
                        efficiency=np.where(np.asarray(synth.line) == 0, 0.5, synth.efficiency))
    c = compare(bad, families=[Quadratic()], batch=batch, sanity=None)
    run = c.runs["quadratic_test"]
    assert run.mode.startswith("batched") == batch

    def close(fit):
        return (np.allclose(fit.params["flow"]["a"], TRUE["flow"]["a"], rtol=1e-7)
                and np.allclose(fit.params["eff"]["c"], TRUE["eff"]["c"], rtol=1e-7))

    assert close(c.fit("quadratic_test", "drop_lowest"))
    assert close(c.fit("quadratic_test", "loso", 0))
    assert not any(close(c.fit("quadratic_test", "loso", k)) for k in range(1, N_LINES))
    dl = rows(c, "quadratic_test", "drop_lowest", "pressure_ratio").iloc[0]
    # judged on the corrupted line: the error is exactly the corruption, 1/1.3 - 1
    assert dl.mean_pct == pytest.approx(100 * (1 / 1.3 - 1), rel=1e-9) and dl.std_pct < 1e-8


def test_batched_and_looped_fits_agree(synth, comparison):
    c = compare(synth.replace(pressure_ratio=synth.pressure_ratio * (1 + 0.01 * np.sin(np.arange(30)))),
                families=[Quadratic()], batch=False, sanity=None)
    cb = compare(synth.replace(pressure_ratio=synth.pressure_ratio * (1 + 0.01 * np.sin(np.arange(30)))),
                 families=[Quadratic()], batch=True, sanity=None)
    for p, k in [("in_map", 0)] + [("loso", k) for k in range(N_LINES)]:
        a, b = c.fit("quadratic_test", p, k).params, cb.fit("quadratic_test", p, k).params
        assert np.allclose(a["flow"]["a"], b["flow"]["a"], rtol=1e-7, atol=1e-10)
        assert np.allclose(a["eff"]["c"], b["eff"]["c"], rtol=1e-7, atol=1e-10)
    assert c.metrics.rms_pct.to_numpy() == pytest.approx(cb.metrics.rms_pct.to_numpy(), rel=1e-6, abs=1e-9,
                                                         nan_ok=True)
    assert c.metrics.value.to_numpy() == pytest.approx(cb.metrics.value.to_numpy(), rel=1e-6, abs=1e-9, nan_ok=True)


def test_metric_arithmetic_against_hand_computed_values():
    """Known model, known perturbations: every pointwise error and statistic by hand."""
    fam = Quadratic(power=1)
    m0 = synthetic_map(power=1)
    rng = np.random.default_rng(3)
    d_pr, d_eff = 0.02 * rng.standard_normal(m0.n_points), 0.03 * rng.standard_normal(m0.n_points)
    m = m0.replace(pressure_ratio=m0.pressure_ratio * (1 + d_pr), efficiency=m0.efficiency + d_eff)
    scales, _ = scales_for(m)
    fit = CompressorFit(fam, TRUE, scales, "II")
    errs = judge.compressor_errors(fit, m)
    pr, q, eta = np.asarray(m.pressure_ratio), np.asarray(m.mass_flow), np.asarray(m.efficiency)
    ma = np.asarray(jnp.asarray(m.speed) * scales.rpm_per_unit * np.pi * scales.radius_m / 30.0
                    / np.sqrt(scales.k * scales.R * scales.T_ref_K))
    h = ma**2 * (TRUE["flow"]["a"][0] + TRUE["flow"]["a"][1] * ma)
    b = float(TRUE["flow"]["b"])
    pr_true = 1 + h - b * q / 0.1
    e_pr = 100 * (pr_true - pr) / pr
    assert errs["pressure_ratio"][0] == pytest.approx(e_pr, rel=1e-10)
    assert errs["pressure_ratio"][0] == pytest.approx(100 * (1 / (1 + d_pr) - 1), rel=1e-9)
    q_true = 0.1 * (h + 1 - pr) / b
    assert errs["mass_flow"][0] == pytest.approx(100 * (q_true - q) / q, rel=1e-9)
    assert errs["efficiency"][0] == pytest.approx(-100 * d_eff, rel=1e-9, abs=1e-12)
    # straight speed lines in normalised (x = q/dq, y = Pi/dPi): distance = |residual in y| / sqrt(1 + slope^2)
    dq, dpi = np.ptp(q), np.ptp(pr)
    slope = -(b / 0.1) * dq / dpi
    dist = (pr_true - pr) / dpi / np.sqrt(1 + slope**2)
    assert errs["orthogonal_distance"][0] == pytest.approx(100 * dist, rel=1e-8)
    e = errs["pressure_ratio"][0]
    stats = judge.summarize(e)
    assert stats == {"mean_pct": pytest.approx(np.mean(e_pr)), "std_pct": pytest.approx(np.sqrt(np.mean((e_pr - e_pr.mean()) ** 2))),
                     "rms_pct": pytest.approx(np.sqrt(np.mean(e_pr**2))), "max_pct": pytest.approx(np.max(np.abs(e_pr))),
                     "n": 30}
    assert stats == pytest.approx(error_stats(pr_true, pr, "relative"))
    assert judge.summarize(errors_pct(q_true, q)) == pytest.approx(error_stats(q_true, q))


def test_a_family_returning_nan_outside_the_map_fails_loudly(comparison):
    # NaN only below 55 krpm: in-map and every point protocol fine, the physics grid is not
    assert (rows(comparison, "broken_test").status == "ok").all()
    s = comparison.sanity[comparison.sanity.family == "broken_test"]
    finite_checks = ("non_finite", "grid_finite")  # jturbo.lab.sanity's, or the lab's own without it
    g = s[s.check.isin(finite_checks)].iloc[0]
    assert g.passed == False and g.value > 0  # noqa: E712
    assert ("non-finite" in g.message or "NaN/inf" in g.message)
    ok = comparison.sanity[comparison.sanity.family == "quadratic_test"]
    assert (ok[ok.check.isin(finite_checks)].passed == True).all()  # noqa: E712
    assert any(f["family"] == "broken_test" and f["what"] in finite_checks for f in comparison.failures)
    rk = comparison.ranking()
    assert rk.family.iloc[-1] == "broken_test" and rk.status.iloc[-1] == "FAILED"
    assert (rk.status.iloc[:-1] == "ok").all() and rk["rank"].tolist() == [1, 2, 3]


def test_nan_on_judged_points_is_a_failed_metric_not_a_crash(comparison_low):
    c = comparison_low
    dl = rows(c, "broken_test", "drop_lowest", "pressure_ratio").iloc[0]
    assert dl.status == "failed" and "NaN/inf" in dl.message and dl.n == 6
    # judged above 55 krpm: finite predictions, never "failed"; the fit saw the NaN line (50 krpm), so its
    # Model I inverse is off by more than the measured flow on the top line: degenerate, not "ok"
    dh = rows(c, "broken_test", "drop_highest")
    dh = dh[dh.output.isin(judge.OUTPUTS)]  # its band rows fail: the training points' residuals are NaN
    assert (dh.status != "failed").all() and dh[dh.output == "pressure_ratio"].status.iloc[0] == "ok"
    flow = dh[dh.output == "mass_flow"].iloc[0]
    assert flow.status == "ok" or (flow.status == "degenerate" and flow.rms_pct > 100.0)
    # the fit on all points saw NaN residuals: it failed or its predictions are NaN; never "ok"
    assert (rows(c, "broken_test", "in_map").status != "ok").any()
    assert c.ranking().status.iloc[0] == "FAILED"
    d = c.to_json_dict()
    bad = [r for r in d["metrics"] if r["status"] == "failed"]
    assert bad and all(r["rms_pct"] is None or np.isfinite(r["rms_pct"]) for r in bad)


def test_a_family_that_raises_is_reported(synth):
    c = compare(synth, families=[Raiser()], protocols="in_map,drop_lowest,physics")
    r = rows(c, "raiser_test")
    assert (r.status == "failed").all() and r.message.str.contains("always fails to fit").all()
    assert (c.sanity.passed == False).all() and c.failures  # noqa: E712


def test_a_registered_family_that_cannot_be_built_is_reported(synth, monkeypatch):
    from jturbo.compressor import registry

    monkeypatch.setitem(registry.REGISTRY._families, "ghost", "jturbo.no_such_module:Ghost")
    c = compare(synth, families="ghost", protocols="in_map")
    r = rows(c, "ghost")
    assert (r.status == "failed").all() and r.message.str.contains("could not build").all()


def test_bad_arguments_raise_clear_errors(synth):
    with pytest.raises(CompareError, match="unknown compressor family 'nope'"):
        compare(synth, families="nope")
    with pytest.raises(CompareError, match="direction"):
        compare(synth, families=[Quadratic()], direction="III")


def test_model_i_direction_and_families_without_it(synth):
    c = compare(synth, families=[Quadratic(), OnlyII()], protocols="in_map", direction="I", sanity=None)
    q = rows(c, "quadratic_test", "in_map")
    bands = q[~q.output.isin(judge.OUTPUTS)]
    assert (bands.status == "not_applicable").all() and bands.message.str.contains("Model II fits only").all()
    q = q[q.output.isin(judge.OUTPUTS)]
    assert c.runs["quadratic_test"].direction == "I"
    assert (q.status == "ok").all() and q[q.output == "mass_flow"].max_pct.iloc[0] < 1e-8
    # Model I lines are sampled in pressure ratio; the flow is steep in Pi near zero flow: chord error
    assert q[q.output == "orthogonal_distance"].max_pct.iloc[0] < 1e-2
    o = rows(c, "only_ii_test")
    assert (o.status == "not_applicable").all() and o.message.str.contains("Model II only").all()


def test_a_map_too_small_gets_not_applicable_rows():
    m = synthetic_map(speeds=(80000.0, 120000.0), n=15)  # 30 points: reuses the compiled solver
    c = compare(m, families=[Quadratic()], protocols="all", sanity=None)
    for p in ("drop_lowest", "drop_two_lowest", "drop_highest", "loso"):
        r = rows(c, "quadratic_test", p)
        assert (r.status == "not_applicable").all() and r.message.str.contains("needs >= ").all()
    assert (rows(c, "quadratic_test", "in_map").status == "ok").all()


def test_figures_have_content(comparison, tmp_path):
    from matplotlib.image import imread

    from jturbo.lab.figures import write_figures

    paths = write_figures(comparison, tmp_path, dpi=60)
    names = {p.name for p in paths}
    assert {"map_quadratic_test.png", "map_broken_test.png", "map_all_families.png", "residuals.png",
            "drop_lowest_errors.png"} <= names
    for p in paths:
        assert p.stat().st_size > 15_000, p
        img = imread(p)
        colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
        assert len(colours) > 200, (p, len(colours))


def test_parallel_comparison_equals_the_single_process_one(synth, comparison):
    """One family per spawned worker (jturbo.lab.parallel): same rows, same numbers, same order."""
    c2 = compare(synth, families=[Quadratic(), BROKEN], workers=2)
    ref = comparison.metrics[comparison.metrics.family.isin(["quadratic_test", "broken_test"])].reset_index(drop=True)
    assert list(c2.families) == ["quadratic_test", "broken_test"]
    assert list(c2.metrics.family) == list(ref.family) and list(c2.metrics.status) == list(ref.status)
    assert c2.metrics.rms_pct.to_numpy() == pytest.approx(ref.rms_pct.to_numpy(), rel=1e-9, abs=1e-12, nan_ok=True)
    assert [f["family"] for f in c2.failures] == ["broken_test"] * len(c2.failures) and c2.failures
    assert set(c2.curves) == {"quadratic_test", "broken_test"}


def test_lab_family_options_apply_to_families_built_by_name_only():
    from jturbo.compressor.mlp import CompressorMLP, CompressorMLPModel1
    from jturbo.lab.compare import resolve_families

    (by_name,) = resolve_families("compressor", "mlp_model1")
    assert by_name.by_name and by_name.family.n_starts == CompressorMLPModel1.lab_options["n_starts"] == 64
    assert by_name.options == {"n_starts": 64}
    (default,) = resolve_families("compressor", "mlp")
    assert default.by_name and default.family.n_starts == CompressorMLP().n_starts
    mine = CompressorMLP(n_starts=300)
    (given,) = resolve_families("compressor", [mine])
    assert given.family is mine and given.family.n_starts == 300


def test_shared_figure_rendering_draws_everything_even_if_the_helper_process_died(comparison, tmp_path):
    """jturbo compare's figure process (jturbo.lab.parallel.render_figures(share=True)): with its worker
    gone, every figure is still drawn here."""
    import os
    from concurrent.futures.process import BrokenProcessPool

    from jturbo.lab.figures import figure_names
    from jturbo.lab.parallel import make_executor, render_figures

    names = figure_names(comparison)
    ex = make_executor(1)
    try:
        with pytest.raises(BrokenProcessPool):
            ex.submit(os._exit, 1).result()
        paths = render_figures(comparison, tmp_path, names, executor=ex, dpi=50, share=True)
    finally:
        ex.shutdown(wait=True)
    assert [p.name for p in paths] == names
    assert all(p.stat().st_size > 3000 for p in paths)
