"""Wiebe fits (spec 04 §4.3): synthetic recovery for every target, batch fits, and the acceptance
numbers on the real small-diesel trace (double Wiebe through the single-zone model)."""

from __future__ import annotations

import numpy as np
import pytest
from testpaths import ENGINE

from jturbo.combustion.fit import (fit_burned_fraction, fit_heat_release_rate,
                                   fit_pressure, fit_pressure_batch, synthetic_trace)
from jturbo.combustion.single_zone import SingleZoneParams
from jturbo.combustion.wiebe import DoubleWiebe, SingleWiebe, burn_rate, burned_fraction
from jturbo.io.traces import read_trace

SMALL = ENGINE / "small_diesel_3396rpm_wiebepy"
WINDOW = (-114.59, 114.59)   # -2...2 rad, as the provenance's published fits


@pytest.fixture(scope="module")
def small():
    return read_trace(SMALL / "pressure_trace.csv", engine=SMALL / "engine.csv")


@pytest.fixture(scope="module")
def small_fit(small):
    return fit_pressure(small, model="double", window_deg=WINDOW)


def test_acceptance_double_wiebe_pressure_fit_on_small_diesel(small_fit):
    f = small_fit
    d = f.to_dict()
    print(f"\nsmall_diesel double Wiebe + single zone: RMSE {d['rmse_kPa']:.2f} kPa, R2 {d['r2']:.6f}, "
          f"CR_eff {d['compression_ratio_eff']:.3f}, pegging {d['pegging_offset_bar']:+.4f} bar, TDC offset "
          f"{d['tdc_offset_deg']:+.3f} deg, Q_tot {d['q_total_J']:.1f} J, wall heat {d['wall_heat_J']:.1f} J, "
          f"{f.timings['n_starts']} deterministic starts, compile {f.timings['compile_s']:.1f} s, "
          f"run {f.timings['run_s']:.2f} s, {d['n_steps']} LM steps; params {d['params']}")
    assert f.theta_deg.size == 459  # the published window: 459 points
    # docs/identification.md: 8.25 kPa, R2 0.99997 (bounds: 1.2 x the RMSE, docs/notes/2026-12-22-guard-tests.md)
    assert f.rmse_Pa <= 9.9e3 and f.r2 >= 0.99995
    assert f.fit.converged
    p = f.params
    assert 14.0 < p.compression_ratio < 18.0   # published tool: 15.5-15.6 (nominal 17)
    w = p.wiebe
    assert w.delay >= 0 and w.extra >= 0 and 0 < w.beta < 1  # ordering constraint held
    assert all(c[2] for c in f.starts)  # every deterministic start converged ...
    assert max(c[1] for c in f.starts) - min(c[1] for c in f.starts) < 1e-6 * f.fit.cost  # ... to one optimum


def test_pressure_fit_recovers_a_synthetic_double_wiebe(small):
    """Truth fed through the same single-zone model on the same 459-sample grid, 3 kPa noise."""
    true = SingleZoneParams(DoubleWiebe(-2.0, 5.0, 7.0, 45.0, 2.5, 1.4, 0.35), 360.0, 15.6, 1.45e5, 0.3e5, 1.2,
                            1.0, 1.35)
    th = np.asarray(small.window(*WINDOW).crank_angle_deg)
    tr = synthetic_trace(true, small.geometry, 3396.2, th, noise_Pa=3000.0, seed=1, T_start_K=308.15,
                         T_wall_K=440.0)
    f = fit_pressure(tr, model="double", window_deg=WINDOW)
    p, s = f.params, f.fit.param_std
    assert f.fit.converged and f.rmse_Pa == pytest.approx(3000.0, rel=0.15)
    got = [p.compression_ratio, p.pegging_offset_Pa, p.tdc_offset_deg, p.q_total_J, *p.wiebe[:7]]
    want = [15.6, 0.3e5, 1.2, 360.0, *true.wiebe[:7]]
    std = [s.compression_ratio, s.pegging_offset_Pa, s.tdc_offset_deg, s.q_total_J, *s.wiebe[:7]]
    for g, w_, sd in zip(got, want, std):
        assert abs(g - w_) < 4 * float(sd) + 1e-9 * abs(w_), (g, w_, sd)
    assert abs(p.compression_ratio - 15.6) < 0.05 and abs(p.tdc_offset_deg - 1.2) < 0.05


def test_many_traces_in_one_vmapped_batch(small):
    th = np.asarray(small.window(*WINDOW).crank_angle_deg)
    truths = [SingleZoneParams(DoubleWiebe(ts, 4.0 + k, 6.0 + k, 40.0, 2.2, 1.3, b), q, cr, 1.4e5, 0.0, 0.0, 1.0,
                               1.35)
              for k, (ts, b, q, cr) in enumerate([(-4.0, 0.3, 330.0, 15.0), (0.0, 0.4, 360.0, 16.0),
                                                   (3.0, 0.5, 300.0, 17.0), (-1.0, 0.2, 345.0, 15.5)])]
    traces = [synthetic_trace(t, small.geometry, 3396.2, th, noise_Pa=2000.0, seed=k, T_start_K=308.15,
                              T_wall_K=440.0) for k, t in enumerate(truths)]
    res, params, metrics = fit_pressure_batch(traces, model="double", window_deg=WINDOW)
    assert res.batch_shape == (4,)  # 4 traces: the same batch size as fit_pressure's starts (one kernel)
    for t, p, m in zip(truths, params, metrics):
        # one start per trace: the well-identified quantities are recovered; the burn *shape* of a double
        # Wiebe can land in a nearby local minimum (seen for the third truth: RMSE 1.3 x noise)
        assert m["converged"] and m["rmse_Pa"] < 1.5 * 2000.0
        assert abs(p.compression_ratio - t.compression_ratio) < 0.1
        assert abs(p.wiebe.theta_s - t.wiebe.theta_s) < 0.6 and abs(p.q_total_J - t.q_total_J) < 0.01 * t.q_total_J
    assert sorted(m["rmse_Pa"] for m in metrics)[2] < 1.1 * 2000.0  # at least three reach the noise level


def test_burned_fraction_fits_single_and_double():
    rng = np.random.default_rng(0)
    th = np.arange(-40.0, 100.0 + 1e-9, 0.5)  # the CLI test's window: one compiled kernel for both
    w1 = SingleWiebe(-6.0, 48.0, 2.6)
    x1 = np.asarray(burned_fraction(w1, th)) + rng.normal(0, 0.004, th.size)
    f1 = fit_burned_fraction(th, x1, model="single")
    assert f1.fit.converged and f1.rmse == pytest.approx(0.004, rel=0.2)
    assert np.allclose([f1.wiebe.theta_s, f1.wiebe.duration, f1.wiebe.n], [-6.0, 48.0, 2.6], rtol=0.03, atol=0.3)
    w2 = DoubleWiebe(-4.0, 6.0, 7.0, 45.0, 2.8, 1.5, 0.3)
    x2 = np.asarray(burned_fraction(w2, th)) + rng.normal(0, 0.002, th.size)
    f2 = fit_burned_fraction(th, x2, model="double")
    got = f2.wiebe
    assert f2.rmse < 0.0025 and abs(got.beta - 0.3) < 0.03 and abs(got.theta_s - (-4.0)) < 0.5
    assert abs(got.theta_s_d - 2.0) < 1.0 and got.duration_p < got.duration_d


def test_heat_release_rate_fit_recovers_q_and_shape():
    th = np.arange(-30.0, 100.0, 0.5)
    w = SingleWiebe(-3.0, 40.0, 2.2)
    hrr = 2500.0 * np.asarray(burn_rate(w, th)) + np.random.default_rng(2).normal(0, 1.0, th.size)
    f = fit_heat_release_rate(th, hrr, model="single")
    assert f.q_total_J == pytest.approx(2500.0, rel=0.01)
    assert np.allclose([f.wiebe.theta_s, f.wiebe.duration, f.wiebe.n], [-3.0, 40.0, 2.2], rtol=0.02, atol=0.2)
