"""Acceptance 5 of issue 21: the family-sensitivity study (jturbo.engine.family_study).

- fast (every run): the study's code path with the same fit under two names: one compiled solve, shared
  with the grid tests (the HD diesel of engine_setup); the spread between identical families is exactly 0,
  and the inside/outside split agrees with every point's extrapolation flags;
- manual (``make test-all``; ~9 min wall on the loaded CI box: five fits, two of them data-driven, and five
  compiled solves): the GT35V map with canova, jensen_kristensen, mls, mlp and ellipse, the spread of boost
  and BSFC at points inside and below the measured map.
"""

from __future__ import annotations

import numpy as np
import pytest

import engine_setup as es
import fit_cache as fc
from jturbo.engine.air_path import FittedTurbine
from jturbo.engine.cylinder import Controls
from jturbo.engine.family_study import STUDY_OUTPUTS, family_sensitivity
from jturbo.errors import JturboError

FAMILIES = ("canova", "jensen_kristensen", "mls", "mlp", "ellipse")


def _sweep():
    _, op = es.hd_engine()
    S, L = np.meshgrid([1000.0, 1500.0, 1900.0], [0.15, 0.5, 1.0], indexing="ij")
    return S, Controls(fuel_mg=op.fuel_mass_kg * 1e6 * L, timing_deg=-8.0)


def test_identical_families_have_zero_spread_and_the_split_follows_the_flags():
    m = es.diesel_model()
    mc, mt, fcomp, _ = es.fits()
    e, _ = es.hd_engine()
    S, c = _sweep()
    with pytest.raises(JturboError, match="at least two"):
        family_sensitivity({"canova": fcomp}, mc, m.turbine, e, es.DIESEL_CYLINDER, c, S)
    study = family_sensitivity({"a": fcomp, "b": fcomp}, mc, m.turbine, e, es.DIESEL_CYLINDER, c, S, air=m.air,
                               friction=m.friction, scaling=es.COMPRESSOR_SCALING, pad_to=es.BATCH)
    pa = study["points"]["a"]
    assert study["families"] == ["a", "b"] and study["n_failed"]["a"] == int((~pa.converged).sum())
    np.testing.assert_array_equal(study["inside"], pa.converged & ~pa.compressor_extrapolated)
    np.testing.assert_array_equal(study["outside"], pa.converged & pa.compressor_extrapolated)
    assert study["inside"].any() and study["outside"].any()  # the sweep's low-speed, low-load corner lies below the map
    for k in STUDY_OUTPUTS:
        s = study["spread"][k]
        assert np.all(s[pa.converged] == 0.0) and np.all(np.isnan(s[~pa.converged]))
        for lab in ("inside", "outside"):
            assert study["summary"][lab][k]["max_pct"] == 0.0


@pytest.mark.manual
def test_family_spread_inside_and_below_the_map():
    mc, mt, _, fturb = es.fits()
    e, op = es.hd_engine()
    S, c = _sweep()
    study = family_sensitivity({n: fc.family_fit(n) for n in FAMILIES}, mc, FittedTurbine(fturb, mt, es.TURBINE_SCALING),
                               e, es.DIESEL_CYLINDER, c, S, friction=es.diesel_friction(), pad_to=16)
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
