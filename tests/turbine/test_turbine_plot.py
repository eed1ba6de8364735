"""Turbine fit plots: measured map, fitted curves, extrapolated curves to 10 % speed and beta = 1.05."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jturbo.plot import save_figure  # noqa: E402
from jturbo.turbine.plot import plot_efficiency_vs_uc, plot_turbine_fit  # noqa: E402


def _curves(ax):
    return [ln for ln in ax.get_lines() if hasattr(ln, "speed") and ln.get_marker() in ("None", None, "")]


def test_plot_turbine_fit_vgt(canova_synthetic_noisy, synthetic_noisy, tmp_path):
    m = synthetic_noisy[0]
    ax_f, ax_e = plot_turbine_fit(canova_synthetic_noisy, m)
    curves = _curves(ax_f)
    low = 0.1 * m.line_speeds.min()
    extrap = [ln for ln in curves if ln.speed == pytest.approx(low)]
    assert len(extrap) == m.vane_positions.size  # one 10 %-speed line per vane position
    assert all(ln.get_linestyle() == "--" for ln in extrap)
    assert min(np.min(ln.get_xdata()) for ln in extrap) == pytest.approx(1.05)
    # every measured line has a solid fitted curve at its speed
    solid = {round(ln.speed) for ln in curves if ln.get_linestyle() != "--"}
    assert {round(s) for s in m.line_speeds} <= solid
    assert _curves(ax_e)  # efficiency curves too
    path = save_figure(ax_f, tmp_path / "fit.png")
    assert path.stat().st_size > 10_000
    plt.close(ax_f.figure)


def test_plot_efficiency_vs_uc(canova_turbotools, turbotools):
    ax = plot_efficiency_vs_uc(canova_turbotools, turbotools)
    assert "nominal" in ax.get_xlabel()
    xs = np.concatenate([ln.get_xdata() for ln in _curves(ax)])
    assert 0.3 < xs.min() and xs.max() < 1.0
    plt.close(ax.figure)
