"""Acceptance 1 and 3 of issue 21: a 10 x 10 speed x load grid of the HD diesel in one vmapped call; every
point converged or flagged; mass and shaft-power balances closed to 1e-8 (recomputed here from the fits'
numpy predict path and the engine geometry, independently of the solver's graph); the data set's point
reproduces its intake pressure (1.73 bar, 5 %) and BSFC (224 g/kWh, 10 %).

What was tuned (engine_setup): turbine map scale factors flow 0.8 / speed 1.8, cylinder gamma 1.32 and
wall-heat scale 1.5, Chen-Flynn A from the data set's own friction (IMEP_net of the trace minus BMEP).
"""

from __future__ import annotations

import numpy as np
import pytest

import engine_setup as es
from jturbo import thermo
from jturbo.combustion import geometry as geo
from jturbo.engine.air_path import ETA_MAX, ETA_MIN
from jturbo.engine.cylinder import Controls
from jturbo.thermo.flow import orifice_mass_flow_regularized


@pytest.fixture(scope="module")
def grid():
    m = es.diesel_model()
    _, op = es.hd_engine()
    fuel = op.fuel_mass_kg * 1e6 * es.GRID_LOADS
    S, F = np.meshgrid(es.GRID_SPEEDS, fuel, indexing="ij")
    return m, S, F, m.solve(Controls(fuel_mg=F, timing_deg=-8.0), S, pad_to=es.BATCH)


def test_every_point_converges_or_says_why(grid):
    m, S, F, r = grid
    assert r.converged.shape == (10, 10)
    for ok, why in zip(r.converged.ravel(), r.reason.ravel()):
        assert ok == (why == "")
    conv = r.converged
    assert conv.sum() >= 50, f"only {conv.sum()} of 100 points converged: {set(r.reason[~conv].ravel())}"
    for k in ("boost_Pa", "torque_Nm", "bsfc_g_kWh", "T_turbine_out_K"):
        assert np.all(np.isfinite(r.values[k][conv])) and np.all(np.isnan(r.values[k][~conv]))
    assert np.all(r.values["max_balance_residual"][conv] <= 1e-10)


def test_mass_and_shaft_balances_close_independently(grid):
    m, S, F, r = grid
    v = r.values
    ok = r.converged
    mc, mt, fcomp, fturb = es.fits()
    air, e = m.air, m.engine
    # cylinder air flow from the solved boost, T_IVC and residual fraction (geometry in numpy)
    V_ivc = float(geo.volume(e.theta_ivc_deg, e.geometry))
    W_cyl = e.n_cylinders * S / 120 * (1 - v["residual_fraction"]) * v["boost_Pa"] * V_ivc / (e.R * v["T_ivc_K"])
    np.testing.assert_allclose(v["air_flow_kg_s"][ok], W_cyl[ok], rtol=1e-12)
    # compressor map at that flow: its pressure ratio is the solved one
    th = air.T_amb_K / fcomp.scales.T_ref_K
    n_map = v["turbo_rpm"] / np.sqrt(th) / fcomp.scales.rpm_per_unit / es.COMPRESSOR_SCALING.speed
    w_map = W_cyl * np.sqrt(th) / (air.p_amb_Pa / fcomp.scales.p_ref_Pa) / es.COMPRESSOR_SCALING.flow
    Pi = v["p_compressor_out_Pa"] / air.p_amb_Pa
    assert np.max(np.abs(fcomp.predict_pressure_ratio(n_map[ok], w_map[ok]) / Pi[ok] - 1)) < 1e-8
    # the model holds efficiencies in [ETA_MIN, ETA_MAX] (far below the map a fit's efficiency can be anything)
    eta_c = np.clip(fcomp.predict_efficiency(n_map[ok], w_map[ok]), ETA_MIN, ETA_MAX)
    # turbine + wastegate pass the exhaust (air + injected fuel, no EGR here)
    Tt, pe, pto = v["T_turbine_in_K"][ok], v["p_exhaust_Pa"][ok], v["p_turbine_out_Pa"][ok]
    tht = Tt / fturb.scales.T_ref_K
    nt = v["turbo_rpm"][ok] / np.sqrt(tht) / fturb.scales.rpm_per_unit / es.TURBINE_SCALING.speed
    beta = pe / pto
    W_t = fturb.predict_mass_flow(nt, beta) * es.TURBINE_SCALING.flow * (pe / fturb.scales.p_ref_Pa) / np.sqrt(tht)
    W_wg = np.asarray(orifice_mass_flow_regularized(pe, Tt, pto, air.wg_Cd, 0.0, thermo.EXHAUST))
    W_exh = W_cyl[ok] + e.n_cylinders * S[ok] / 120 * F[ok] * 1e-6
    assert np.max(np.abs((W_t + W_wg) / W_exh - 1)) < 1e-8
    # shaft: eta_m P_t = P_c with the maps' efficiencies
    k_a, k_e = thermo.AIR.k, thermo.EXHAUST.k
    P_c = W_cyl[ok] * thermo.AIR.cp * air.T_amb_K * (Pi[ok] ** ((k_a - 1) / k_a) - 1) / eta_c
    eta_t = np.clip(fturb.predict_efficiency(nt, beta), ETA_MIN, ETA_MAX)
    P_t = W_t * thermo.EXHAUST.cp * eta_t * Tt * (1 - beta ** (-(k_e - 1) / k_e))
    assert np.max(np.abs(air.eta_mech * P_t / P_c - 1)) < 1e-8


def test_data_set_point_reproduces_boost_and_bsfc(grid):
    m, S, F, r = grid
    _, op = es.hd_engine()
    i = int(np.argmin(np.abs(es.GRID_SPEEDS - op.speed_rpm)))
    j = int(np.argmin(np.abs(es.GRID_LOADS - 1.0)))
    assert r.converged[i, j], r.reason[i, j]
    boost, bsfc = r.values["boost_Pa"][i, j], r.values["bsfc_g_kWh"][i, j]
    assert abs(boost / op.intake_pressure_Pa - 1) < 0.05, boost
    assert abs(bsfc / (op.extra("bsfc") * 3.6e9) - 1) < 0.10, bsfc  # kg/J -> g/kWh
    # the solved point lies inside both measured maps
    assert not r.compressor_extrapolated[i, j] and not r.turbine_extrapolated[i, j], (
        r.where("compressor", (i, j)), r.where("turbine", (i, j)))


def test_more_fuel_more_torque_and_boost_along_the_data_set_speed(grid):
    m, S, F, r = grid
    i = int(np.argmin(np.abs(es.GRID_SPEEDS - 1500.0)))
    ok = r.converged[i]
    tq, pb = r.values["torque_Nm"][i][ok], r.values["boost_Pa"][i][ok]
    assert ok.sum() >= 5 and np.all(np.diff(tq) > 0) and np.all(np.diff(pb) > 0)
