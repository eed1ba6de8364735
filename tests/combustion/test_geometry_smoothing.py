"""Slider-crank kinematics (spec 04 §4.2) and the Savitzky-Golay filter."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from scipy.signal import savgol_filter as scipy_savgol

from jturbo.combustion import geometry as geo
from jturbo.combustion.smoothing import savgol_coefficients, savgol_filter
from jturbo.errors import JturboError
from jturbo.traces import EngineGeometry

G = EngineGeometry(0.108, 0.13, 0.2097, 16.0)


def test_volume_at_dead_centres_and_displacement():
    vd = np.pi * 0.108**2 / 4 * 0.13
    vc = vd / 15.0
    assert float(geo.displacement(G)) == pytest.approx(vd)
    assert float(geo.volume(0.0, G)) == pytest.approx(vc, rel=1e-14)
    assert float(geo.volume(180.0, G)) == pytest.approx(vc + vd, rel=1e-14)
    assert float(geo.volume(-360.0, G)) == pytest.approx(vc, rel=1e-12)
    # piston position at 90 deg: l + a - sqrt(l^2 - a^2) (exact slider-crank)
    a, l = 0.065, 0.2097
    assert float(geo.piston_position(90.0, G)) == pytest.approx(l + a - np.sqrt(l * l - a * a), rel=1e-14)
    assert float(geo.volume(0.0, G, compression_ratio=11.0)) == pytest.approx(vd / 10.0)


def test_dvolume_matches_autodiff_and_wall_area_at_tdc():
    th = np.linspace(-350, 350, 37)
    dv = np.asarray(geo.dvolume_dtheta(th, G))
    ad = np.asarray(jax.vmap(jax.grad(lambda t: geo.volume(t, G)))(th))
    assert np.allclose(dv, ad, rtol=1e-12, atol=1e-18)
    ap = np.pi * 0.108**2 / 4
    assert float(geo.wall_area(0.0, G)) == pytest.approx(2 * ap + np.pi * 0.108 * float(geo.clearance_volume(G)) / ap)


def test_savgol_matches_scipy_and_is_exact_on_polynomials():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(size=300))
    for w, o, d in [(7, 2, 0), (11, 3, 1), (9, 4, 2), (21, 3, 1)]:
        assert np.allclose(savgol_filter(y, w, o, d, 0.5), scipy_savgol(y, w, o, d, 0.5, mode="interp"),
                           atol=1e-10)
    x = np.arange(50) * 0.25
    cubic = 2 - x + 0.3 * x**2 - 0.01 * x**3
    assert np.allclose(savgol_filter(cubic, 9, 3, 1, 0.25), -1 + 0.6 * x - 0.03 * x**2, atol=1e-10)
    assert savgol_coefficients(5, 2).sum() == pytest.approx(1.0)
    with pytest.raises(JturboError, match="odd integer"):
        savgol_filter(y, 8, 2)
    with pytest.raises(JturboError, match="shorter than"):
        savgol_filter(y[:5], 7, 2)
