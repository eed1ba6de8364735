"""Calibration of the multi-zone cycle (issue 20, acceptance 6) on the real hd_diesel trace, and parameter
recovery from a synthetic trace of the model itself (known truth). Both fits share one compiled program
(same configuration and trace grid); the real-trace fit is the expensive part of this module and is made once
(tests/cycle_fit.py, through the CLI, whose ``--calibrate`` output is checked here too)."""

from __future__ import annotations

from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest
from cycle_fit import MAX_STEPS, cli_calibration
from testpaths import ENGINE, JAX_CACHE

from jturbo.combustion import geometry as geo
from jturbo.engine import calibrate as cal
from jturbo.engine.cycle import simulate_cycle
from jturbo.engine.inputs import CalibrationConstants, CycleConfig
from jturbo.engine.io import read_case
from jturbo.io.traces import read_trace

HD = ENGINE / "hd_diesel_6cyl_1500rpm"
CFG = CycleConfig(n_pulses=1, n_axial=2, n_radial=2, step_deg=0.5)  # = the CLI's CycleConfig(n_pulses=1)


@pytest.fixture(scope="module", autouse=True)
def compilation_cache():
    """The suite's persistent compilation cache (testpaths.JAX_CACHE): a second run of this module loads the
    compiled fit instead of compiling it again (minutes on a loaded 2-core machine)."""
    from jturbo.cli.compare import enable_compilation_cache

    enable_compilation_cache(JAX_CACHE)


@pytest.fixture(scope="module")
def case():
    return read_case(HD / "engine.csv", HD / "operating_point.csv", calibrating=True)


@pytest.fixture(scope="module")
def trace():
    t = read_trace(HD / "pressure_trace.csv", engine=HD / "engine.csv")
    return np.asarray(t.crank_angle_deg), np.asarray(t.pressure_Pa)


@pytest.fixture(scope="module")
def real_fit():
    """The calibration to the real trace (``calibrate`` with MAX_STEPS steps, tests/cycle_fit.py): metrics,
    parameters and standard errors as the CLI reports them, the fitted z vector from the parameters."""
    run = cli_calibration()
    c = run.obj["calibration"]
    z = np.asarray(cal.to_z(np.array([c["params"][k] for k in cal.PARAMETERS], float)))
    return SimpleNamespace(metrics=c, params=c["params"], std=c["std"], termination=c["termination"],
                           n_steps=run.summary["calibration_detail"]["n_steps"], z=z, max_steps=MAX_STEPS)


def test_shared_file_is_enough_and_defaults_are_named(case):
    """The shared engine file (geometry, speed, fuel, intake state) suffices; SOI is to be estimated and
    the injector quantities are reported as defaults."""
    assert case.soi_estimated
    assert not case.p_ivc_estimated
    assert {"injector_holes", "hole_diameter", "rail_pressure", "wall_temperature"} <= set(case.defaults_used)
    assert case.fuel_kg == pytest.approx(100.6340741e-6)
    assert case.op.T_ivc_K == pytest.approx(304.32413059 + 70.0)  # intake temperature + the stated heating


def test_acceptance_6_real_trace(real_fit):
    """Acceptance 6: RMSE <= 2.5 % of p_max, |p_max error| <= 3 %, |CA50 error| <= 1.5 deg, |IMEP error| <= 2 %."""
    m = real_fit.metrics
    print({k: v for k, v in m.items() if not isinstance(v, dict)}, real_fit.params, real_fit.termination,
          real_fit.n_steps)
    assert m["pressure_rmse_pct_pmax"] <= 2.5
    assert abs(m["p_max_error_pct"]) <= 3.0
    assert abs(m["ca50_error_deg"]) <= 1.5
    assert abs(m["imep_error_pct"]) <= 2.0
    # the measured numbers of README / docs/engine_cycle.md: RMSE 0.51 % of p_max, p_max -1.36 %, CA50
    # +0.29 deg, IMEP +0.005 %; bounds 1.2 x measured (IMEP: 0.05 %, a tenth of a tenth of its acceptance)
    assert m["pressure_rmse_pct_pmax"] <= 0.62
    assert abs(m["p_max_error_pct"]) <= 1.64
    assert abs(m["ca50_error_deg"]) <= 0.35
    assert abs(m["imep_error_pct"]) <= 0.05
    assert all(s is not None and s > 0 for s in real_fit.std.values()), real_fit.std


def test_fit_improves_on_the_start(real_fit, case, trace):
    """The fitted cycle is closer to the trace than the start values (same metric)."""
    th, p = trace
    z0 = cal.start_values(th, p, case.engine, CalibrationConstants(), case.op)
    c, o, i = cal.apply_parameters(jnp.asarray(z0), CalibrationConstants(), case.op, case.injection)
    r0 = simulate_cycle(case.engine, c, o, i, CFG)
    m = (th > case.op.theta_ivc_deg) & (th < case.op.theta_evo_deg)
    p0 = np.interp(th[m], np.asarray(r0.theta_deg), np.asarray(r0.p_Pa))
    rmse0 = np.sqrt(np.mean((p0 - (p[m] + z0[cal.I_PEG] * 1e5)) ** 2)) / 1e3
    assert real_fit.metrics["pressure_rmse_kPa"] < 0.5 * rmse0


def test_recovers_known_parameters_from_a_synthetic_trace(real_fit, case, trace):
    """Independent truth: a trace made by the model with known constants, a known pegging offset (the
    'measurement' = model pressure - 0.4 bar) and Gaussian noise of 10 kPa on the measured grid, fitted from
    the real fit's result as start: the fit reaches the noise floor and the known SOI, offset, p_IVC and
    heat-transfer scale come back (within 0.2 deg, 0.05 bar, 2 %, 3 %) with finite standard errors."""
    th, _ = trace
    truth = np.array(real_fit.z)
    truth[cal.I_SOI] -= 1.0  # SOI 1 deg earlier
    truth[1] += 0.3  # C4 (sigmoid space)
    truth[2] -= 0.3  # heat transfer (sigmoid space)
    truth[cal.I_PEG] = 0.4  # pegging offset [bar]
    c, o, i = cal.apply_parameters(jnp.asarray(truth), CalibrationConstants(), case.op, case.injection)
    r = simulate_cycle(case.engine, c, o, i, CFG)
    sigma = 10e3
    noise = np.random.default_rng(0).normal(0.0, sigma, th.size)
    p_syn = np.interp(th, np.asarray(r.theta_deg), np.asarray(r.p_Pa)) - 0.4e5 + noise
    fit = cal.calibrate(case.engine, CalibrationConstants(), case.op, case.injection, th, p_syn, CFG,
                        z0=real_fit.z, max_steps=15)
    assert 0.8 * sigma < fit.metrics["pressure_rmse_kPa"] * 1e3 < 1.2 * sigma  # at the noise floor
    true_phys = dict(zip(cal.PARAMETERS, np.asarray(cal.to_physical(jnp.asarray(truth))).tolist()))
    print({k: (fit.params[k], true_phys[k], fit.std[k]) for k in cal.PARAMETERS})
    assert abs(fit.params["soi_deg"] - true_phys["soi_deg"]) < 0.2
    assert abs(fit.params["pegging_offset_bar"] - 0.4) < 0.05
    assert fit.params["p_ivc_bar"] == pytest.approx(true_phys["p_ivc_bar"], rel=0.02)
    assert fit.params["heat_transfer_scale"] == pytest.approx(true_phys["heat_transfer_scale"], rel=0.03)
    # C4 sits on its lower bound and C_mix beyond the rate cap at this optimum (weakly identified): not asserted
    for k in ("soi_deg", "pegging_offset_bar", "p_ivc_bar", "heat_transfer_scale"):
        assert fit.std[k] is not None and 0.0 < fit.std[k] < 0.1 * max(abs(true_phys[k]), 1.0), k


def test_trace_metrics_by_hand():
    """IMEP of a constant pressure p0 between IVC and EVO is p0 (V_EVO - V_IVC)/V_d; CA50 of a trace made of
    a motored polytrope plus a known heat-release step lies at the step's 50 % point."""
    from jturbo.traces import EngineGeometry

    g = EngineGeometry(0.108, 0.13, 0.2097, 16.0)
    th = np.arange(-154.0, 125.0 + 1e-9, 0.5)
    V = np.asarray(geo.volume(th, g))
    from jturbo.combustion.heat_release import cumulative_trapezoid

    k = 1.35
    # burn: Q(theta) linear 0 -> 1500 J over -5...15 deg (CA50 = 5 deg); pressure from the gamma = k first law
    q = np.where((th > -5) & (th < 15), 1500.0 / 20.0, 0.0)
    p = np.empty_like(th)
    p[0] = 2e5
    dV = np.gradient(V, th)
    for j in range(th.size - 1):  # dp/dtheta = ((k-1) q - k p dV/dtheta) / V, small Euler substeps
        pj = p[j]
        for s in range(20):
            t = th[j] + 0.5 * s / 20
            Vj = np.interp(t, th, V)
            pj += 0.5 / 20 * ((k - 1) * np.interp(t, th, q) - k * pj * np.interp(t, th, dV)) / Vj
        p[j + 1] = pj
    met = cal.trace_metrics(th, p, g, -154.0, 125.0)
    assert met["ca50_deg"] == pytest.approx(5.0, abs=0.3)
    w = float(cumulative_trapezoid(p, V)[-1])
    assert met["imep_Pa"] == pytest.approx(w / g.displacement_m3, rel=1e-12)
    const = cal.trace_metrics(th, np.full_like(th, 2e5), g, -154.0, 125.0)
    assert const["imep_Pa"] == pytest.approx(2e5 * (V[-1] - V[0]) / g.displacement_m3, rel=1e-12)


@pytest.mark.slow
def test_cli_calibrate_on_the_shared_trace():
    """``--calibrate``: the shared engine file (no SOI, no injector) is enough; the calibration object has its
    keys and meets acceptance 6; the CSV carries the pegged measured pressure; exit 0 iff converged.
    (The run is this module's ``real_fit``, tests/cycle_fit.py: in this module so that one test process
    makes it once.)"""
    run = cli_calibration()
    code, obj, out = run.code, run.obj, run.out
    assert code in (0, 1), run.stderr
    c = obj["calibration"]
    assert code == (0 if c["converged"] else 1)
    assert set(c) == {"converged", "termination", "params", "std", "pressure_rmse_kPa", "pressure_rmse_pct_pmax",
                      "p_max_error_pct", "ca50_error_deg", "imep_error_pct"}
    assert c["pressure_rmse_pct_pmax"] <= 2.5 and abs(c["p_max_error_pct"]) <= 3.0
    assert abs(c["ca50_error_deg"]) <= 1.5 and abs(c["imep_error_pct"]) <= 2.0
    assert "soi (estimated by the calibration)" in obj["defaults_used"]
    table = np.genfromtxt(out / "cycle.csv", delimiter=",", names=True)
    assert "p_measured_pegged_bar" in table.dtype.names
