"""The SYNTHETIC VGT map generator: labelled synthetic, reproducible, physically sensible, documented noise."""

from __future__ import annotations

import numpy as np
import pytest

from jturbo import thermo
from jturbo.turbine.synthetic import SyntheticVGT, synthetic_vgt_map


def test_synthetic_map_says_synthetic_and_is_reproducible(synthetic_noisy):
    m, truth = synthetic_noisy
    for text in (m.meta.name, m.meta.source, m.meta.note("synthetic")):
        assert "SYNTHETIC" in text
    again, _ = synthetic_vgt_map(seed=0)
    assert again == m
    other, _ = synthetic_vgt_map(seed=1)
    assert not np.array_equal(other.mass_flow, m.mass_flow)
    assert m.meta.T_ref_K == 873.15 and m.meta.diameter_m == 0.039 and m.warnings == []


def test_layout_and_physical_ranges(synthetic_exact):
    m, truth = synthetic_exact
    assert m.vane_positions.tolist() == [0.1, 0.4, 0.7, 1.0]
    assert m.n_lines == 20 and set(m.line_sizes) == {7}
    beta = np.asarray(m.expansion_ratio)
    assert beta.min() >= 1.08 - 1e-12 and beta.max() <= 3.6 + 1e-12
    # the expansion-ratio range moves up with speed (gas-stand maps)
    lines = [(m.line_speeds[i], beta[m.line_points(i)].max()) for i in range(m.n_lines) if m.line_vanes[i] == 0.4]
    tops = [b for _, b in sorted(lines)]
    assert np.all(np.diff(tops) >= 0) and tops[-1] > tops[0] + 1.5  # (the top lines reach the 3.6 clip)
    # flow in kg/s of a small automotive VGT, rising with vane opening at every point pair
    q = np.asarray(m.mass_flow)
    assert 0.005 < q.min() and q.max() < 0.06
    per_vane = [q[np.asarray(m.vane_position) == v] for v in m.vane_positions]
    assert all(np.all(b > a) for a, b in zip(per_vane, per_vane[1:]))
    # efficiency peaks 0.64-0.70 near U/C ~ 0.62-0.66 and stays in (0, 1)
    eta = np.asarray(m.efficiency)
    assert 0.5 < eta.min() and eta.max() < 0.72
    t = truth.turbine
    x = np.linspace(0.2, 1.2, 501)
    for xi in (0.1, 1.0):
        s_rpm = 2e5
        beta_x = thermo.expansion_ratio_from_blade_speed_ratio(x, s_rpm, t.radius_m, t.T_ref_K, t.gas)
        e = t.efficiency(np.full_like(x, s_rpm), np.asarray(beta_x), np.full_like(x, xi))
        assert 0.6 < x[np.argmax(e)] < 0.7


def test_noise_is_as_documented():
    exact, truth = synthetic_vgt_map(flow_noise=0.0, efficiency_noise=0.0, seed=3)
    noisy, _ = synthetic_vgt_map(flow_noise=0.01, efficiency_noise=0.02, seed=3)
    np.testing.assert_allclose(exact.mass_flow, truth.mass_flow, rtol=0, atol=0)
    rel = noisy.mass_flow / exact.mass_flow - 1.0
    d_eta = noisy.efficiency - exact.efficiency
    assert 0.007 < np.std(rel) < 0.013 and abs(np.mean(rel)) < 0.003
    assert 0.014 < np.std(d_eta) < 0.026


def test_low_ratio_artefact_lowers_low_ratio_efficiency_only():
    plain, _ = synthetic_vgt_map(flow_noise=0.0, efficiency_noise=0.0)
    art, _ = synthetic_vgt_map(flow_noise=0.0, efficiency_noise=0.0, low_ratio_artefact=0.05)
    d = plain.efficiency - art.efficiency
    beta = np.asarray(plain.expansion_ratio)
    np.testing.assert_allclose(d, 0.05 * np.exp(-(beta - 1.0) / 0.15), rtol=1e-6, atol=1e-15)
    assert d[beta > 2.5].max() < 1e-5 < d[beta < 1.2].min()


def test_generator_rejects_bad_layouts():
    with pytest.raises(ValueError, match="vane positions"):
        synthetic_vgt_map(vanes=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    with pytest.raises(ValueError, match="exponent"):
        synthetic_vgt_map(SyntheticVGT(exponent="median"))
