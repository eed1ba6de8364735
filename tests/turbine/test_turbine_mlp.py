"""The turbine MLP with physics penalties (spec 03 §3.4, §3.6) on the SYNTHETIC VGT map."""

from __future__ import annotations

import numpy as np

from jturbo.turbine.mlp import TurbineMLP
from jturbo.turbine.sanity import failed_checks, turbine_sanity


def test_mlp_fits_and_extrapolates_sensibly(synthetic_noisy, mlp_synthetic):
    m, truth = synthetic_noisy
    fit = mlp_synthetic
    assert isinstance(fit.family, TurbineMLP) and fit.converged, fit.notes
    ms = fit.extra["multistart"]
    assert len(ms["costs"]) == 3 and ms["best_index"] in (0, 1, 2)
    err = fit.errors(m)
    assert err["flow"]["rms_pct"] < 1.5 and err["efficiency"]["rms_pct"] < 1.5, err
    rep = turbine_sanity(fit, m)
    s = rep["scores"]
    # the penalties' targets: flow ~0 at beta = 1 at low speed, monotone in beta and in vane opening,
    # efficiency inside (0, 1) and not saturated at 1
    assert s["n_nonfinite"] == 0
    assert s["flow_at_beta1_low_speed"] < 0.02
    assert s["frac_lines_nonmonotone"] == 0.0 and s["frac_nonmonotone_vane"] == 0.0
    assert s["frac_eff_outside"] == 0.0 and s["frac_eff_implausible"] == 0.0
    assert {"finite", "monotone_ratio", "monotone_vane", "efficiency_in_unit"}.isdisjoint(failed_checks(rep))
    # extrapolated flow at 10 % of the lowest speed stays close to the truth (within 15 % of the open-vane flow)
    b = np.linspace(1.05, 3.0, 9)
    for xi in m.vane_positions:
        q = fit.predict_mass_flow(np.full_like(b, 8000.0), b, xi)
        q_true = truth.mass_flow_at(np.full_like(b, 8000.0), b, np.full_like(b, xi))
        assert np.max(np.abs(q - q_true)) < 0.15 * np.max(truth.mass_flow), xi
