"""Parts of the flexible actuator identification (issue 27), each against an independent truth; cheap.

Monotone spline against numerical integration, the non-negative least-squares start against a known
spline, the windows (every residual sample counted once, start states from the data), the anti-alias
decimation (noise falls by sqrt(step)), the adequacy verdict on white noise vs a structural misfit, and
that the test plants really are outside the spec-05 model's laws.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from actuator_test_plants import PLANTS, plant_experiments
from jturbo.actuator import identify_flexible as F
from jturbo.actuator import wastegate as W
from jturbo.actuator.adequacy import adequacy_verdict, lag1_autocorrelation, noise_level
from jturbo.actuator.reference import REFERENCE_CONSTANTS
from jturbo.actuator.segments import boxcar_decimate, segment_windows, windowed_dataset


@pytest.fixture(scope="module")
def plant_b_short():
    return plant_experiments("B", duration_s=3.0, seed=5)


def test_monotone_spline_is_the_integral_of_the_interpolated_slopes():
    slopes = [3.0, 0.5, 0.0, 2.0, 7.0, 1.0]
    xi = np.linspace(-0.3, 1.4, 3401)
    g = np.asarray(W.monotone_spline(xi, 0.0, 1.0, slopes))
    dens = np.interp(xi, np.linspace(0, 1, 6), slopes)  # held constant outside, as np.interp does
    ref = cumulative_trapezoid(dens, xi, initial=0.0)
    ref -= np.interp(0.0, xi, ref)
    np.testing.assert_allclose(g, ref, atol=2e-6)
    assert np.all(np.diff(g) >= -1e-12)  # non-negative slopes: non-decreasing


def test_flexible_laws_dispatch_on_the_parameter_names():
    p = {f"cda_n{k}": 0.5 + 0.1 * k for k in range(6)}
    p.update({"ppwm_0": 100.0, **{f"ppwm_s{k}": 40.0 for k in range(6)}})
    p.update({"spring_f0": 10.0, **{f"spring_s{k}": 5.0 for k in range(6)}})
    u = np.array([0.0, 0.1, 0.5, 1.0])
    np.testing.assert_allclose(np.asarray(W.valve_cda_mm2(p, u)), [0.5, 0.55, 0.75, 1.0], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(W.valve_p_pwm_kPa(p, u)), 100.0 - 40.0 * u, rtol=1e-12)
    x = np.array([0.0, 2.5, 10.0])
    np.testing.assert_allclose(np.asarray(W.spring_force_N(p, x, REFERENCE_CONSTANTS)), 10.0 + 5.0 * x, rtol=1e-12)
    with pytest.raises(ValueError, match="constants"):
        W.spring_force_N(p, x)
    pump = {"pump_flow": 0.05, "pump_slope": 0.002}
    assert float(W.pump_flow_g_s(pump, 30.0, REFERENCE_CONSTANTS)) == pytest.approx(0.05 - 0.005)


def test_nonnegative_start_recovers_a_known_monotone_law():
    rng = np.random.default_rng(3)
    u = rng.uniform(0.05, 0.95, 60)
    true = [10.0, 30.0, 50.0, 40.0, 20.0, 5.0]
    y = 99.0 - np.asarray(W.monotone_spline(u, 0.0, 1.0, true)) + 0.01 * rng.standard_normal(u.size)
    A = np.concatenate([np.ones((u.size, 1)), -F._basis(u, 0.0, 1.0)], axis=1)
    c = F._nnls_ridge(A, y, smooth=slice(1, None), lam=1e-6)
    assert np.all(c[1:] >= 0)
    ug = np.linspace(0.1, 0.9, 9)
    fit = c[0] - np.asarray(W.monotone_spline(ug, 0.0, 1.0, list(c[1:])))
    np.testing.assert_allclose(fit, 99.0 - np.asarray(W.monotone_spline(ug, 0.0, 1.0, true)), atol=0.05)


def test_windows_count_every_residual_sample_once_and_start_from_the_data(plant_b_short):
    exps = plant_b_short
    wins = segment_windows(exps, window_s=1.0, burn_s=0.05)
    assert len(wins) == 3 * 3
    data, info, pt0 = windowed_dataset(exps, window_s=1.0, burn_s=0.05, output_step_s=0.005)
    t_out = np.asarray(data.t_out)
    m = np.asarray(data.mask)[:, :, 2] > 0
    for e, ts in enumerate(exps):
        rows = [k for k, w in enumerate(wins) if w["experiment"] == e]
        counted = np.concatenate([t_out[k][m[k]] for k in rows])
        expected = np.asarray(ts.time_s)[::5]
        # every residual time of the experiment exactly once (the overlaps are masked)
        assert np.unique(np.round(counted, 9)).size == counted.size
        assert counted.size == pytest.approx(expected.size, abs=len(rows))
    # initial states from the measured data: within a few noise levels of the samples there
    for k, w in enumerate(wins):
        ts = w["ts"]
        assert abs(w["x0_mm"] - float(np.asarray(ts["position_mm"])[0])) < 0.1
        assert abs(w["p_tank0_kPa"] * 1e3 - float(np.asarray(ts["p_tank_Pa"])[0])) < 600.0
    # decimated noise levels: the full-rate level / sqrt(5)
    assert float(data.sigma[0, 2]) == pytest.approx(0.02 / np.sqrt(5), rel=0.15)
    assert float(data.sigma[0, 1]) == pytest.approx(0.150 / np.sqrt(5), rel=0.15)  # kPa


def test_boxcar_decimation_divides_white_noise_by_sqrt_step():
    e = np.random.default_rng(0).standard_normal(200_000)
    d = boxcar_decimate(e, 5)[::5]
    assert np.std(d) == pytest.approx(1 / np.sqrt(5), rel=0.02)
    assert noise_level(e) == pytest.approx(1.0, rel=0.02)
    ramp = np.linspace(0, 1, 101)
    np.testing.assert_allclose(boxcar_decimate(ramp, 5)[3:-3], ramp[3:-3], atol=1e-12)


def test_adequacy_verdict_white_noise_vs_structural_misfit():
    rng = np.random.default_rng(1)
    E, M = 3, 2000
    noise = {"a": 2.0, "b": 0.5}
    white = np.stack([2.0 * rng.standard_normal((E, M)), 0.5 * rng.standard_normal((E, M))], axis=-1)
    mask = np.ones((E, M, 2))
    ok = adequacy_verdict(white, mask, noise, ("a", "b"))
    assert ok.adequate and not ok.reasons
    assert ok.ratio["a"] == pytest.approx(1.0, rel=0.03) and abs(ok.rho1["a"]) < 0.05
    t = np.linspace(0, 20, M)
    smooth = white.copy()
    smooth[:, :, 1] += 1.5 * np.sin(t)  # a slow misfit of 3 x the noise: ratio ~ 2.3, lag-1 ~ 0.8
    bad = adequacy_verdict(smooth, mask, noise, ("a", "b"))
    assert not bad.adequate and "b" in bad.reasons[0] and "autocorrelated" in bad.reasons[0]
    assert 2.0 < bad.ratio["b"] < 3.0 and bad.rho1["b"] > 0.5
    mild = white.copy()
    mild[:, :, 1] += 0.3 * np.sin(t)  # ratio ~ 1.2: autocorrelated but not far above the noise
    assert adequacy_verdict(mild, mask, noise, ("a", "b")).adequate
    big = white.copy()
    big[:, :, 0] *= 4.0  # residuals 4 x the estimated noise, white: too large all the same
    assert not adequacy_verdict(big, mask, noise, ("a", "b")).adequate
    # autocorrelation of an AR(1) process with coefficient 0.8
    x = np.zeros(50_000)
    w = rng.standard_normal(x.size)
    for i in range(1, x.size):
        x[i] = 0.8 * x[i - 1] + w[i]
    assert lag1_autocorrelation(x[None, :], np.ones((1, x.size))) == pytest.approx(0.8, abs=0.01)


def test_plants_lie_outside_the_spec05_laws():
    """The best quadratic spring through each plant's force balance leaves position errors far above
    the 0.02 mm noise, and plant A's pressure law is beyond the best cubic (4.10) by far more than the
    150 Pa noise (plant B's power law u^1.6 is within 250 Pa of a cubic: B differs by its area law,
    spring, diaphragm and pump instead)."""
    u = np.linspace(0.0, 1.0, 201)
    x = np.linspace(0.0, 10.0, 201)
    for name, plant in PLANTS.items():
        p = np.array([min(plant.p_set(v), 100e3) for v in u])
        err_p = p - np.polyval(np.polyfit(u, p, 3), u)
        assert np.max(np.abs(err_p)) > (1000.0 if name == "A" else 100.0), name  # Pa
        f = np.array([plant.spring(v) / plant.area(v, REFERENCE_CONSTANTS) * REFERENCE_CONSTANTS.membrane_area_m2
                      for v in x])
        err_x = (f - np.polyval(np.polyfit(x, f, 2), x)) / 8.0  # N / (N/mm): position error
        assert np.max(np.abs(err_x)) > 0.1, name  # mm
