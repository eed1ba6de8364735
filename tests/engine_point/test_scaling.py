"""Automatic map scaling (jturbo.engine.scaling, issue 21) against known truths:

1. sizing from the maps: a compressor and a turbine map whose flows and speeds are known multiples of the
   bundled maps' give scale factors that are exactly those multiples' inverses (the same engine-side machine);
2. matching the intake pressure: the boost that the HD diesel reaches with a known turbine flow factor (the
   tests' 0.8) is handed to :func:`match_intake_pressure` started from another factor; it recovers 0.8.
"""

from __future__ import annotations

import numpy as np
import pytest

import engine_setup as es
from jturbo import thermo
from jturbo.engine.air_path import AirPath, MapScaling
from jturbo.engine.cylinder import Controls
from jturbo.engine.scaling import auto_scaling, match_intake_pressure


@pytest.mark.parametrize("a_c, b_c, a_t, b_t", [(1.7, 0.6, 0.5, 2.0), (0.8, 1.3, 1.25, 0.9)])
def test_maps_scaled_by_known_factors_give_the_inverse_factors(a_c, b_c, a_t, b_t):
    mc, mt, fcomp, fturb = es.fits()
    e, op = es.hd_engine()
    mc2 = mc.replace(mass_flow=np.asarray(mc.mass_flow) * a_c, speed=np.asarray(mc.speed) * b_c)
    mt2 = mt.replace(mass_flow=np.asarray(mt.mass_flow) * a_t, speed=np.asarray(mt.speed) * b_t)
    air = AirPath()
    c1, t1 = auto_scaling(e, op.speed_rpm, fcomp, mc, fturb, mt, p_intake_Pa=op.intake_pressure_Pa, air=air)
    c2, t2 = auto_scaling(e, op.speed_rpm, fcomp, mc2, fturb, mt2, p_intake_Pa=op.intake_pressure_Pa, air=air)
    np.testing.assert_allclose([c2.flow * a_c, t2.flow * a_t], [c1.flow, t1.flow], rtol=1e-12)
    # compressor speed factor stays 1; the turbine's follows the compressor's peak speed through the shaft
    assert c1.speed == c2.speed == 1.0
    np.testing.assert_allclose(t2.speed * b_t / b_c, t1.speed, rtol=1e-12)
    # the design air flow (eta_v 0.9, T_coolant + 15 K, 1 bar / 298 K ambient corrected to the map's
    # reference) lands on the compressor map's peak-efficiency flow: recomputed by hand
    i = int(np.nanargmax(mc.efficiency))
    s = fcomp.scales
    W = 0.9 * op.intake_pressure_Pa / (thermo.AIR.R * (air.T_coolant_K + 15.0)) * e.displacement_m3 * 6 * op.speed_rpm / 120
    w_corr = W * np.sqrt(air.T_amb_K / s.T_ref_K) / (air.p_amb_Pa / s.p_ref_Pa)
    np.testing.assert_allclose(w_corr / c1.flow, np.asarray(mc.mass_flow)[i], rtol=1e-12)


def test_match_intake_pressure_recovers_a_known_turbine_flow_factor():
    m = es.diesel_model()
    _, op = es.hd_engine()
    c = Controls(fuel_mg=np.array([op.fuel_mass_kg * 1e6]), timing_deg=-8.0)
    truth = m.solve(c, np.array([op.speed_rpm]), pad_to=es.BATCH)
    assert truth.converged[0]
    p_star = float(truth.values["boost_Pa"][0])
    start = (es.COMPRESSOR_SCALING, MapScaling(flow=0.6, speed=es.TURBINE_SCALING.speed))
    r = match_intake_pressure(m, c, op.speed_rpm, p_star, scalings=start, pad_to=es.BATCH)
    assert r.converged, r.reason
    assert abs(r.scalings[1].flow / es.TURBINE_SCALING.flow - 1) < 1e-7, r
    assert r.scalings[1].speed == es.TURBINE_SCALING.speed and r.scalings[0] == es.COMPRESSOR_SCALING
    assert abs(r.intake_pressure_Pa / p_star - 1) < 1e-9 and r.evaluations <= 12
    # an unreachable target (below ambient) is refused with the reason, not a silent factor
    bad = match_intake_pressure(m, c, op.speed_rpm, 0.5e5, scalings=start, pad_to=es.BATCH)
    assert not bad.converged and "not above ambient" in bad.reason
