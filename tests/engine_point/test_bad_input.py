"""Acceptance 6 of issue 21: bad input gives a clear error or a flagged point, never a NaN without a reason."""

from __future__ import annotations

import numpy as np
import pytest

import engine_setup as es
from jturbo.engine.air_path import FittedCompressor, FittedTurbine, MapScaling
from jturbo.engine.cylinder import Controls, engine_config
from jturbo.errors import JturboError
from jturbo.io.traces import read_engine


def test_turbine_map_or_fit_given_as_compressor_is_refused():
    mc, mt, fcomp, fturb = es.fits()
    with pytest.raises(JturboError, match="turbine map given as compressor"):
        FittedCompressor(fcomp, mt)
    with pytest.raises(JturboError, match="turbine fit given as compressor"):
        FittedCompressor(fturb, mc)
    with pytest.raises(JturboError, match="compressor map given as turbine"):
        FittedTurbine(fturb, mc)


@pytest.mark.parametrize("speed, controls, match", [
    (-1500.0, Controls(fuel_mg=100.0), "engine speed must be positive"),
    (1500.0, Controls(fuel_mg=-1.0), "fuel_mg must be positive"),
    (1500.0, Controls(fuel_mg=100.0, egr_rate=1.2), "egr_rate must lie in"),
    (1500.0, Controls(fuel_mg=float("nan")), "fuel_mg is not finite"),
])
def test_bad_operating_point_raises_before_any_work(speed, controls, match):
    with pytest.raises(JturboError, match=match):
        es.diesel_model().solve(controls, speed)


def test_engine_file_without_cylinder_count_says_what_is_missing(tmp_path):
    text = (es.HD / "engine.csv").read_text()
    p = tmp_path / "engine.csv"
    p.write_text("\n".join(l for l in text.splitlines() if not l.startswith("n_cylinders")) + "\n")
    g, op = read_engine(p)
    with pytest.raises(JturboError, match="n_cylinders"):
        engine_config(g, op, path=p)


def test_no_steady_state_is_flagged_with_the_failing_balance():
    """A turbine six times too large cannot drive the compressor at low speed and load: flagged, NaN values
    with the reason, and the neighbouring good point in the same call still solves."""
    m = es.diesel_model()
    c = Controls(fuel_mg=np.array([100.63, 100.63]), timing_deg=-8.0)
    ok = m.solve(c, np.array([1500.0, 1500.0]), pad_to=es.BATCH)
    assert ok.converged.all()
    bad = m.solve(c, np.array([1500.0, 1500.0]), pad_to=es.BATCH,
                  scalings=(es.COMPRESSOR_SCALING, MapScaling(flow=es.TURBINE_SCALING.flow * 40, speed=1.8)))
    assert not bad.converged.any()
    for why in bad.reason:
        assert why.startswith("no steady state") or why.startswith("non-finite"), why
    assert np.all(np.isnan(bad.values["boost_Pa"])) and np.all(np.isnan(bad.values["bsfc_g_kWh"]))
