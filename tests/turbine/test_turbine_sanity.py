"""Extrapolation to 10 % speed and expansion ratio 1.05 scored against spec 03 §3.6 (jturbo.turbine.sanity)."""

from __future__ import annotations

import numpy as np
import pytest

from jturbo.turbine import get_family
from jturbo.turbine.sanity import THRESHOLDS, failed_checks, sanity_grid, turbine_sanity


def test_grid_reaches_ten_percent_speed_and_beta_1_05(turbotools, canova_turbotools):
    g = sanity_grid(canova_turbotools, turbotools)
    assert g["speeds"][0] == pytest.approx(0.1 * turbotools.line_speeds.min())
    assert g["ratios"][0] == 1.05 and g["ratios"][-1] == pytest.approx(turbotools.expansion_ratio.max())


@pytest.mark.parametrize("which", ["canova_turbotools", "staged_turbotools", "canova_synthetic_noisy"])
def test_canova_families_pass_every_check(request, which, turbotools, synthetic_noisy):
    fit = request.getfixturevalue(which)
    m = turbotools if "turbotools" in which else synthetic_noisy[0]
    rep = turbine_sanity(fit, m)
    s = rep["scores"]
    assert failed_checks(rep) == [], s
    assert s["n_nonfinite"] == 0 and s["frac_lines_nonmonotone"] == 0.0 and s["frac_eff_outside"] == 0.0
    assert s["beta0_low_speed"] < 0.01 and s["zero_flow_at_beta0"] < 1e-9
    assert s["c1_ratio_flow"] > 1.5 and s["c1_ratio_eff"] > 1.5
    assert 0.5 <= s["peak_uc"]["median"] <= 0.8
    if which == "canova_synthetic_noisy":  # VGT: flow rises with vane opening everywhere on the grid
        assert s["frac_nonmonotone_vane"] == 0.0


def test_the_checks_discriminate(turbotools, nozzle_vgt):
    """The scores fail where a family's physics does: J&K's area grows linearly with beta (no choke
    saturation); Moraal's speed-independent nozzle keeps its zero-flow ratio 1/(1 - g) > 1 at 10 % speed."""
    jk = turbine_sanity(get_family("jk_effective_area").fit(turbotools), turbotools)
    assert "choke_saturation" in failed_checks(jk)
    assert jk["scores"]["choke_slope"] > THRESHOLDS["choke_slope"]
    m, _, _, fit = nozzle_vgt
    noz = turbine_sanity(fit, m)
    assert "beta0_low_speed" in failed_checks(noz)
    assert noz["scores"]["beta0_low_speed"] > 2 * THRESHOLDS["beta0_low_speed"]


def test_c1_score_separates_smooth_from_kinked_slopes():
    """The refinement ratio J(2h)/J(h) is ~2 for a continuous slope and ~1 for a slope with a jump."""
    from jturbo.turbine.sanity import _c1_ratio

    x = np.linspace(1.05, 3.5, 801)
    keep = np.ones((1, x.size), bool)
    smooth = 0.5 / np.sqrt(x - 1.0)  # slope of sqrt(beta - 1)
    kinked = np.where(x < 2.0, 1.0, 0.3)  # slope of a piecewise-linear curve
    assert _c1_ratio(smooth[None], keep) > 1.9
    assert _c1_ratio(kinked[None], keep) < 1.1
