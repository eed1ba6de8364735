"""Prediction bands (jturbo.compressor.bands): coverage on synthetic maps drawn from a known grey-box law
with known noise (issue 24, acceptance 1), the delta method against the analytic covariance of a model
linear in its parameters, the discrepancy and interval-score arithmetic by hand, differentiability
(jax.grad against central differences) and cost (acceptance 4)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.cli.compare import enable_compilation_cache
from jturbo.compressor import CompressorFit, get_family
from jturbo.compressor import bands as bd
from jturbo.compressor.scales import mach
from testpaths import JAX_CACHE

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "lab"))
from greybox_truth import SPEEDS, synthetic_map, truth  # noqa: E402
from lab_families import M0, Quadratic  # noqa: E402
from lab_families import synthetic_map as quadratic_map  # noqa: E402

enable_compilation_cache(JAX_CACHE)

NOISE_PR, NOISE_EFF = 0.01, 0.005
SEEDS = (1, 2, 3)
HELD = 3
N_FRESH = 1500


def _fresh(truefit, speed, frac, rng):
    q = frac * truefit.flow_limits(speed)[1]
    pr = truefit.predict_pressure_ratio(speed, q) * (1 + NOISE_PR * rng.standard_normal(speed.size))
    eta = truefit.predict_efficiency(speed, q) + NOISE_EFF * rng.standard_normal(speed.size)
    return q, pr, eta


def _coverage(b, s, q, pr, eta):
    lo, _, hi = b.pressure_ratio(s, q)
    elo, _, ehi = b.efficiency(s, q)
    return np.mean((pr >= lo) & (pr <= hi)), np.mean((eta >= elo) & (eta <= ehi))


@pytest.fixture(scope="module")
def canova_runs():
    """Per seed: a Canova fit of a noisy synthetic Canova map with its calibrated bands, and the same for
    the map without its line HELD (an interior line); fresh noisy points inside the map and on that line."""
    fam = get_family("canova")
    out = []
    for seed in SEEDS:
        m = synthetic_map("canova", n_per_line=12, noise_pr=NOISE_PR, noise_eff=NOISE_EFF, seed=seed)
        fit = fam.fit(m, "II")
        truefit = CompressorFit(fam, truth("canova"), fit.scales, "II")
        b = bd.prediction_bands(fit, m)
        held = np.asarray(m.line) == HELD
        m_fit = m.select(~held)
        b_held = bd.prediction_bands(fam.fit(m_fit, "II"), m_fit)
        rng = np.random.default_rng(100 + seed)
        s_in = rng.uniform(SPEEDS[0], SPEEDS[-1], N_FRESH)
        q_in, pr_in, eta_in = _fresh(truefit, s_in, rng.uniform(0.3, 0.9, N_FRESH), rng)
        s_top = np.full(N_FRESH, SPEEDS[HELD])
        q_top, pr_top, eta_top = _fresh(truefit, s_top, rng.uniform(0.3, 0.9, N_FRESH), rng)
        out.append({"bands": b, "held": b_held, "inside": (s_in, q_in, pr_in, eta_in),
                    "top": (s_top, q_top, pr_top, eta_top)})
    return out


def test_bands_of_the_true_family_cover_90_percent_of_fresh_points_inside_the_map(canova_runs):
    cov = np.array([_coverage(r["bands"], *r["inside"]) for r in canova_runs])
    assert all(r["bands"].method == {"pressure_ratio": "delta", "efficiency": "delta"} for r in canova_runs)
    pr, eff = cov.mean(axis=0)
    assert 0.85 <= pr <= 0.95, cov
    assert 0.85 <= eff <= 0.95, cov


def test_bands_of_the_true_family_cover_90_percent_of_a_held_out_line(canova_runs):
    cov = np.array([_coverage(r["held"], *r["top"]) for r in canova_runs])
    pr, eff = cov.mean(axis=0)
    assert 0.85 <= pr <= 0.95, cov
    assert 0.85 <= eff <= 0.95, cov
    # the band widens away from the measured lines: wider on the held-out line and above the map than on
    # a fitted line
    b = canova_runs[0]["held"]
    q = np.full(50, 0.09)
    _, sig_fitted = b.sigma(np.full(50, SPEEDS[HELD + 1]), q)
    _, sig_held = b.sigma(np.full(50, SPEEDS[HELD]), q)
    _, sig_above = b.sigma(np.full(50, 1.1 * SPEEDS[-1]), q)
    assert np.all(sig_held > sig_fitted) and np.all(sig_above > sig_fitted)


def test_delta_method_equals_the_analytic_covariance_of_a_linear_model():
    """Quadratic's pressure ratio is linear in (a0, a1, b): the residual Pi_pred/Pi - 1 is linear least
    squares with rows x/Pi, so C = s² (Xᵀ X)⁻¹ exactly and var(Pi_pred) = x C xᵀ (numpy, by hand)."""
    m = quadratic_map(noise=0.01, seed=4)
    fam = Quadratic()
    fit = fam.fit(m, "II")
    sc = fit.scales
    ma = np.asarray(mach(sc, np.asarray(m.speed)))
    q, pr = np.asarray(m.mass_flow), np.asarray(m.pressure_ratio)
    X = np.column_stack([ma**2, ma**3, -(q / M0) ** 2]) / pr[:, None]
    r = fit.predict_pressure_ratio(m.speed, q) / pr - 1.0
    s2 = float(r @ r / (q.size - 3))
    C = s2 * np.linalg.inv(X.T @ X)
    b = bd.base_bands(fit, m)
    s_new, q_new = np.array([70000.0, 150000.0]), np.array([0.05, 0.08])
    y, sig = b.sigma(s_new, q_new)
    ma_n = np.asarray(mach(sc, s_new))
    x = np.column_stack([ma_n**2, ma_n**3, -(q_new / M0) ** 2])
    want = np.sqrt(np.einsum("ij,jk,ik->i", x, C, x) / y**2 + s2)
    np.testing.assert_allclose(sig, want, rtol=1e-6)
    lo, mid, hi = b.pressure_ratio(s_new, q_new)
    np.testing.assert_allclose((hi - lo) / (2 * mid), 1.6448536 * want, rtol=1e-6)


def test_discrepancy_and_interval_score_by_hand():
    from jturbo.lab.calibration import band_stats, interval_score

    z = bd.z_of(0.9)
    assert z == pytest.approx(1.6448536, rel=1e-7)
    # mean(e² / (v² + c² d²)) = 1: one point, error 0.1 at distance 1, no own variance: c = 0.1
    assert bd.calibrate_discrepancy([0.1], [0.0], [1.0]) == pytest.approx(0.1, rel=1e-9)
    # errors explained by the band's own sigma: no discrepancy
    assert bd.calibrate_discrepancy([0.01, -0.01], [0.1, 0.1], [1.0, 4.0]) == 0.0
    # no own variance: c² = mean(e²/d²) = (0.09/0.01 + 0.64/0.04)/2 = 12.5
    c = bd.calibrate_discrepancy([0.3, 0.8], [0.0, 0.0], [0.01, 0.04])
    assert c == pytest.approx(np.sqrt(12.5), rel=1e-9)
    # own variance v² = 0.01, d² = 1: e² = 0.01 + c² -> c = sqrt(0.04 - 0.01)
    assert bd.calibrate_discrepancy([0.2], [0.1], [1.0]) == pytest.approx(np.sqrt(0.03), rel=1e-9)
    # interval score: inside -> width; below -> width + 2/alpha * miss
    np.testing.assert_allclose(interval_score([1.0, 1.0], [2.0, 2.0], [1.5, 0.5], 0.1), [1.0, 1.0 + 20 * 0.5])
    st = band_stats([1.0, 1.0], [2.0, 2.0], [1.5, 2.5], [2.0, 2.0])
    assert st["coverage"] == 0.5 and st["width"] == pytest.approx(50.0)
    assert st["score"] == pytest.approx(100 * (1.0 + (1.0 + 20 * 0.5)) / 2 / 2.0)
    with pytest.raises(bd.BandError, match="level"):
        bd.z_of(1.5)


def test_a_band_edge_is_differentiable_and_cheap(canova_runs):
    b = canova_runs[0]["bands"]
    s0, q0 = 140000.0, 0.11  # above the top line: the discrepancy term is active

    def upper(s, q):
        return b.pressure_ratio(s, q)[2]

    gs, gq = jax.grad(upper, argnums=(0, 1))(jnp.asarray(s0), jnp.asarray(q0))
    hs, hq = 1.0, 1e-6
    fs = (b.pressure_ratio(s0 + hs, q0)[2] - b.pressure_ratio(s0 - hs, q0)[2]) / (2 * hs)
    fq = (b.pressure_ratio(s0, q0 + hq)[2] - b.pressure_ratio(s0, q0 - hq)[2]) / (2 * hq)
    np.testing.assert_allclose([float(gs), float(gq)], [fs, fq], rtol=1e-5)
    fit = b.fit
    s, q = np.full(4096, 100000.0), np.linspace(0.03, 0.14, 4096)
    b.pressure_ratio(s, q), fit.predict_pressure_ratio(s, q)  # compiled

    def best(f, k=30):
        times = []
        for _ in range(k):
            t = time.perf_counter()
            f()
            times.append(time.perf_counter() - t)
        return min(times)

    t_band, t_pred = best(lambda: b.pressure_ratio(s, q)), best(lambda: fit.predict_pressure_ratio(s, q))
    assert t_band <= 3.0 * t_pred, (t_band, t_pred)


def test_a_map_too_small_for_calibrated_bands_says_why():
    m = quadratic_map(speeds=(60000.0, 80000.0), noise=0.01)
    fit = Quadratic().fit(m, "II")
    with pytest.raises(bd.BandError, match=">= 3 speed lines"):
        bd.prediction_bands(fit, m)
