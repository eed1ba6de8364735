"""Combustion plots draw the expected artists (no pyplot state, Agg-safe)."""

from __future__ import annotations

import numpy as np
from testpaths import ENGINE

from jturbo.combustion import heat_release as hr
from jturbo.combustion import plot as cplot
from jturbo.combustion.fit import WiebeCurveFit
from jturbo.combustion.wiebe import SingleWiebe, burned_fraction
from jturbo.io.traces import read_trace

HD = ENGINE / "hd_diesel_6cyl_1500rpm"


def test_pressure_logpv_and_heat_release_plots():
    t = read_trace(HD / "pressure_trace.csv", engine=HD / "engine.csv")
    ax = cplot.plot_trace(t)
    line = ax.get_lines()[0]
    assert np.allclose(line.get_ydata(), np.asarray(t.pressure_Pa) / 1e5) and "as_measured" in ax.get_title()
    ax2 = cplot.plot_log_pv(t.crank_angle_deg, t.pressure_Pa, t.geometry)
    assert ax2.get_xscale() == "log" and ax2.get_yscale() == "log"
    a = hr.analyze_trace(t)
    w = SingleWiebe(-2.0, 40.0, 2.0)
    fake = WiebeCurveFit("single", "burned", w, 3000.0, 0.0, 1.0, None, a.theta_deg, a.burned_fraction,
                         np.asarray(burned_fraction(w, a.theta_deg)))
    ax3 = cplot.plot_heat_release(a, wiebe_fit=fake)
    labels = [ln.get_label() for ln in ax3.get_lines()] + [ln.get_label() for ln in ax3.figure.axes[1].get_lines()]
    assert {"apparent HRR", "Wiebe rate", "burned fraction (apparent)", "Wiebe fit"} <= set(labels)
    texts = [tx.get_text() for tx in ax3.figure.axes[1].texts]
    assert texts == ["CA10", "CA50", "CA90"]
    ax4 = cplot.plot_burn_fit(fake)
    assert len(ax4.get_lines()) == 2
