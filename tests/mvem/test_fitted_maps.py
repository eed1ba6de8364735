"""FittedCompressor / with_fitted_maps (issue 23): the VEP4 MVEM with its compressor replaced by a canova
fit to the bundled GT35V map (the shared cheap fit of tests/fit_cache.py) runs to a plausible steady state.

"Plausible" here: the root solve converged from the file's initial state; the compressor's operating point
lies inside the envelope of the map the family was fitted to (corrected speed, pressure ratio, corrected
flow and efficiency within the measured ranges: no extrapolation); the MVEM's compressor flow and efficiency
are the fit's own predictions at that point (evaluated independently through the fit's predict API); mass
balance (compressor = throttle = engine air flow); shaft power balance P_t = P_c + xi omega^2; pressures
ordered (boost above ambient, manifold below the intercooler) and the turbo speed within Turbo.omega_min/max.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from fit_cache import bundled_map, family_fit
from jturbo.mvem import evaluate, vep4
from jturbo.mvem.steady import compiled_steady_point

U = (90.0, 0.3, 5000.0)  # wide-open throttle, wastegate 30 % open, 5000 rpm: the GT35V works inside its map


@pytest.fixture(scope="module")
def fitted():
    fit = family_fit("canova")
    model, params, lim = vep4.config("vep4_bounded")
    fm = vep4.with_fitted_maps(model, compressor_fit=fit)
    return fit, fm, params, lim


def test_fitted_models_are_distinct_cache_keys(fitted):
    fit, fm, _, _ = fitted
    model, _, _ = vep4.config("vep4_bounded")
    other = vep4.with_fitted_maps(model, compressor_fit=fit)  # same name, another FittedCompressor object
    assert fm != other and fm != model
    assert [lk.option("model") for lk in fm.links if lk.kind == "compressor"] == ["fitted"]


def test_fitted_compressor_runs_to_a_plausible_steady_state(fitted):
    fit, fm, params, lim = fitted
    u = vep4.inputs(*U)
    o = compiled_steady_point(fm)(params, u, lim["y_init"])
    assert bool(o["converged"])
    o = {k: np.asarray(v) for k, v in o.items()}
    p, T, omega, _ = (np.asarray(x) for x in fm.unpack(jnp.asarray(o["y"])))
    i_in, i_out = fm.volume_index("air_filter"), fm.volume_index("compressor")
    p_in, T_in = p[i_in], T[i_in]
    sc = fit.scales
    theta = T_in / sc.T_ref_K
    n_corr = float(o["omega_tc_rad_s"]) * 30.0 / np.pi / np.sqrt(theta) / sc.rpm_per_unit
    w_corr = float(o["W_c_kg_s"]) * np.sqrt(theta) / (p_in / sc.p_ref_Pa)
    pi_c = p[i_out] / p_in
    m = bundled_map("compressor")
    for name, value, data in (("speed", n_corr, m.speed), ("pressure ratio", pi_c, m.pressure_ratio),
                              ("corrected flow", w_corr, m.mass_flow), ("efficiency", float(o["eta_c"]), m.efficiency)):
        lo, hi = float(np.min(data)), float(np.max(data))
        assert lo <= value <= hi, f"{name} {value:.4g} outside the map's range [{lo:.4g}, {hi:.4g}]"
    # the MVEM's compressor is the fit: its flow and efficiency are the fit's predictions at this point
    np.testing.assert_allclose(w_corr, float(fit.predict_mass_flow(n_corr, pi_c)), rtol=1e-9)
    np.testing.assert_allclose(float(o["eta_c"]), float(fit.predict_efficiency(n_corr, w_corr)), rtol=1e-9)
    # mass and shaft power balance at rest
    np.testing.assert_allclose(o["W_c_kg_s"], o["W_air_kg_s"], rtol=1e-8)
    np.testing.assert_allclose(o["W_throttle_kg_s"], o["W_air_kg_s"], rtol=1e-8)
    _, outs = evaluate(fm, params, jnp.asarray(o["y"]), u)
    P_t, P_c = float(outs["turbine"]["power"]), float(outs["compressor"]["power"])
    xi = params["shafts"]["turbo"]["xi"]
    np.testing.assert_allclose(P_t, P_c + xi * float(omega[0]) ** 2, rtol=1e-8)
    assert P_c > 0.0
    # pressures and speed
    p_amb = params["boundaries"]["ambient"]["p"]
    assert p_amb < o["p_ic_Pa"] < 3.0 * p_amb and o["p_im_Pa"] <= o["p_ic_Pa"] and o["p_em_Pa"] > o["p_im_Pa"]
    assert lim["omega_min"] <= o["omega_tc_rad_s"] <= lim["omega_max"]
    assert o["torque_Nm"] > 0.0


@pytest.fixture(scope="module")
def fitted_turbine():
    fit = family_fit("canova_turbine")
    model, params, lim = vep4.config("vep4_bounded")
    fm = vep4.with_fitted_maps(model, turbine_fit=fit)
    return fit, fm, params, lim


def test_fitted_turbine_runs_to_a_steady_state_that_is_the_fit_and_balances(fitted_turbine):
    """The VEP4 turbine replaced by a canova_turbine fit of the shared TurboTools fixed-geometry map."""
    fit, fm, params, lim = fitted_turbine
    assert [lk.option("model") for lk in fm.links if lk.kind == "turbine"] == ["fitted"]
    u = vep4.inputs(*U)
    o = compiled_steady_point(fm)(params, u, lim["y_init"])
    assert bool(o["converged"])
    o = {k: np.asarray(v) for k, v in o.items()}
    p, T, omega, _ = (np.asarray(x) for x in fm.unpack(jnp.asarray(o["y"])))
    i_in, i_out = fm.volume_index("exhaust_manifold"), fm.volume_index("turbine")
    sc = fit.scales
    theta = T[i_in] / sc.T_ref_K
    n_corr = float(omega[0]) * 30.0 / np.pi / np.sqrt(theta) / sc.rpm_per_unit
    beta = p[i_in] / p[i_out]
    w_corr = float(o["W_t_kg_s"]) * np.sqrt(theta) / (p[i_in] / sc.p_ref_Pa)
    m = bundled_map("turbine")
    print(f"turbine point: n_corr {n_corr:.4g} (map {np.min(m.speed):.4g}..{np.max(m.speed):.4g}), "
          f"ER {beta:.4g} (map {np.min(m.expansion_ratio):.4g}..{np.max(m.expansion_ratio):.4g}), "
          f"w_corr {w_corr:.4g}, eta_t {float(o['eta_t']):.4g}, omega {float(omega[0]):.0f} rad/s")
    # the MVEM's turbine is the fit: flow and efficiency are its predictions (independent predict API)
    np.testing.assert_allclose(w_corr, float(fit.predict_mass_flow(n_corr, beta)), rtol=1e-9)
    np.testing.assert_allclose(float(o["eta_t"]), float(np.clip(fit.predict_efficiency(n_corr, beta), 0.05, 1.0)),
                               rtol=1e-9)
    # mass balance at rest: turbine + wastegate = engine exhaust (air + fuel) = exhaust system
    _, outs = evaluate(fm, params, jnp.asarray(o["y"]), u)
    W_e = float(outs["engine"]["W_air"] + outs["engine"]["W_fuel"])
    np.testing.assert_allclose(float(o["W_t_kg_s"] + o["W_wg_kg_s"]), W_e, rtol=1e-8)
    np.testing.assert_allclose(float(outs["exhaust_system"]["W"]), W_e, rtol=1e-8)
    P_t, P_c = float(outs["turbine"]["power"]), float(outs["compressor"]["power"])
    np.testing.assert_allclose(P_t, P_c + params["shafts"]["turbo"]["xi"] * float(omega[0]) ** 2, rtol=1e-8)
    assert P_t > 0.0 and 0.05 <= float(o["eta_t"]) <= 1.0
    assert p[i_in] > p[i_out] > params["boundaries"]["ambient"]["p"]
    assert lim["omega_min"] <= o["omega_tc_rad_s"] <= lim["omega_max"]
