"""Acceptance 5 of issue 21: the family-sensitivity study on the GT35V map with canova, jensen_kristensen,
mls, mlp and ellipse (the HD diesel of engine_setup): spread of boost and BSFC at points inside and below the
measured map. Slow (five fits and five compiled solves)."""

from __future__ import annotations

import numpy as np
import pytest

import engine_setup as es
import fit_cache as fc
from jturbo.engine.air_path import FittedTurbine
from jturbo.engine.cylinder import Controls
from jturbo.engine.family_study import family_sensitivity

FAMILIES = ("canova", "jensen_kristensen", "mls", "mlp", "ellipse")


@pytest.mark.slow
def test_family_spread_inside_and_below_the_map():
    mc, mt, _, fturb = es.fits()
    e, op = es.hd_engine()
    S, L = np.meshgrid([1000.0, 1500.0, 1900.0], [0.15, 0.5, 1.0], indexing="ij")
    study = family_sensitivity({n: fc.family_fit(n) for n in FAMILIES}, mc, FittedTurbine(fturb, mt, es.TURBINE_SCALING),
                               e, es.DIESEL_CYLINDER, Controls(fuel_mg=op.fuel_mass_kg * 1e6 * L, timing_deg=-8.0), S,
                               friction=es.diesel_friction(), pad_to=16)
    assert study["families"] == list(FAMILIES)
    s = study["summary"]
    for k in ("boost_Pa", "bsfc_g_kWh"):
        assert s["inside"][k]["n"] >= 1 and s["outside"][k]["n"] >= 1, s
    # the spread is (max - min)/mean over the converged families: recomputed at one inside point
    i = np.argwhere(study["inside"])[0]
    v = np.array([study["points"][n].values["boost_Pa"][tuple(i)] for n in FAMILIES])
    assert np.isclose(study["spread"]["boost_Pa"][tuple(i)], (v.max() - v.min()) / v.mean(), rtol=1e-12)
    # below the map: the low-load, low-speed corner runs the compressor below its lowest speed line
    below = [study["points"][n].where("compressor", (0, 0)) for n in FAMILIES if study["points"][n].converged[0, 0]]
    assert any("below the lowest speed line" in w for w in below), below
    # inside the measured map the (cheaply fitted, 20-step) families agree on boost within 10 % (measured: 5.2 %)
    print({lab: {k: s[lab][k] for k in ("boost_Pa", "bsfc_g_kWh")} for lab in s}, study["n_failed"])
    assert s["inside"]["boost_Pa"]["max_pct"] < 10.0, s
