"""jturbo.mvem.plot: both figures share one panel layout (4 stacked panels, time axis, grids, title) and
plot the given series unchanged (synthetic series, values checked on the drawn lines)."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jturbo.mvem.plot import plot_boost_loop, plot_transient  # noqa: E402

T = np.linspace(0.0, 2.0, 5)


def _common(fig, title):
    ax = fig.axes
    assert len(ax) == 4 and ax[-1].get_xlabel() == "time [s]" and ax[0].get_title() == title
    assert all(a.get_xgridlines() and all(g.get_visible() for g in a.get_xgridlines()) for a in ax)
    plt.close(fig)


def test_transient_figure():
    res = {"t": T, "outputs": {"p_ic_Pa": 1e5 + 1e3 * T, "omega_tc_rad_s": 100 * T, "torque_Nm": 10 + T},
           "inputs": {"wastegate": 0.5 + 0 * T}}
    fig = plot_transient(res, title="run")
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), 100.0 + T)  # Pa -> kPa
    np.testing.assert_allclose(fig.axes[3].lines[0].get_ydata(), 10 + T)
    assert fig.axes[3].get_ylabel() == "torque [N m]"
    _common(fig, "run")


def test_boost_loop_figure():
    r = SimpleNamespace(t=T, p_ref=150 + 0 * T, p_boost=140 + T, wastegate=0.3 + 0 * T, pwm12=40 + T, pwm=41 + T,
                        volt=12.5 + 0 * T)
    fig = plot_boost_loop(r, title="loop")
    np.testing.assert_allclose(fig.axes[0].lines[1].get_ydata(), 140 + T)
    assert fig.axes[3].get_ylabel() == "supply [V]"
    _common(fig, "loop")
