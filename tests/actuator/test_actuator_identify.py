"""Identification of the actuator from SYNTHETIC noisy experiments with known (reference) parameters.

One joint fit (module fixture, compiled once) serves: parameter recovery within 5 % or 3 standard
errors, the consistency of those standard errors, forward-mode gradients through the ODE against finite
differences, the hysteresis test on data without and with Dahl friction, and the CLI (same shapes, so
the CLI's fit reuses the compiled solver).
"""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.actuator import identify as I
from jturbo.actuator import reference as R
from jturbo.cli import main
from jturbo.io.timeseries import write_timeseries

KINDS = ("pwm_steps", "pwm_ramp", "voltage_drop", "updown_ramp")
DURATION_S = 3.0
OUTPUT_STEP_S = 0.01


@pytest.fixture(scope="module")
def experiments():
    return [R.make_experiment(k, duration_s=DURATION_S, seed=i) for i, k in enumerate(KINDS)]


@pytest.fixture(scope="module")
def fit(experiments):
    return I.identify(experiments, output_step_s=OUTPUT_STEP_S, max_steps=60)


def test_generator_output_is_labelled_synthetic(experiments):
    for ts in experiments:
        assert ts.is_synthetic and "synthetic" in ts.meta["source"]
        assert ts.meta["sampling_hz"] == "1000"
        assert np.allclose(np.diff(ts.time_s), 1e-3)
        # quantised channels
        q = np.asarray(ts["p_actuator_Pa"]) / 25.0
        assert np.allclose(q, np.round(q))


def test_start_values_are_data_driven_not_the_truth(experiments):
    p0 = I.initial_params(experiments)
    far = [k for k in I.BASE_PARAMS if abs(p0[k] - R.REFERENCE_PARAMS[k]) > 0.1 * abs(R.REFERENCE_PARAMS[k])]
    assert len(far) >= 5, far  # cda_*, dp_reg, damping at least start >10 % away


def test_all_parameters_recovered(fit):
    assert fit.converged, fit.termination
    bad = []
    for k, ref in R.REFERENCE_PARAMS.items():
        v, sd = fit.params[k], fit.param_std[k]
        tol = max(0.05 * abs(ref), 3.0 * sd)
        if not abs(v - ref) <= tol:
            bad.append((k, v, ref, sd))
    assert not bad, bad
    # the standard errors are honest: z-scores of the 16 parameters are O(1)
    z = np.array([(fit.params[k] - r) / fit.param_std[k] for k, r in R.REFERENCE_PARAMS.items()])
    assert np.mean(z**2) < 4.0, z
    # and not vacuous: most parameters are determined to better than 5 %
    rel = np.array([fit.param_std[k] / abs(r) for k, r in R.REFERENCE_PARAMS.items()])
    assert np.sum(rel < 0.05) >= 12


def test_residuals_are_at_the_noise_level(fit):
    noise = R.SensorNoise()
    assert fit.rmse["p_actuator_Pa"] == pytest.approx(noise.p_actuator_std_Pa, rel=0.15)
    assert fit.rmse["p_tank_Pa"] == pytest.approx(np.hypot(noise.p_tank_std_Pa, noise.p_tank_step_Pa / np.sqrt(12)),
                                                  rel=0.15)
    assert fit.rmse["position_mm"] == pytest.approx(noise.position_std_mm, rel=0.15)
    assert 0.7 < fit.rss / fit.n_residuals < 1.4


def test_forward_mode_gradients_match_finite_differences(fit, experiments):
    """Jacobian columns (jacfwd through diffrax) against central differences of the same solve.

    The adaptive step sequence changes with the parameters, which puts an O(rtol) noise floor on the
    differences (measured: the error falls like 1/h until truncation takes over); h is 1 % of the value,
    where the agreement is ~1e-3. Parameters that move the pump switching times (leaks, initial tank
    pressure) make the residual strongly curved across a switch, where central differences are
    truncation-dominated (3 % error at h = 5 Pa of initial tank pressure, 20 % at 50 Pa); they are
    checked on an experiment without a pump switch. The pump-flow column agrees to ~3e-5 everywhere.
    """
    f = I.jacobian_function()
    theta = I.theta_vector(fit.params)
    pt = jnp.asarray(fit.p_tank0_kPa)
    _, J = f(theta, pt, fit.data)
    J = np.asarray(J)
    quiet = [k for k, ts in enumerate(experiments)
             if np.ptp(I.pump_state_from_tank(ts.time_s, np.asarray(ts["p_tank_Pa"]) / 1e3)[0]) == 0]
    assert quiet
    k = quiet[0]
    m = J.shape[0] // len(experiments)
    rows_k = slice(k * m, (k + 1) * m)

    def check(col, bump, h, rows=slice(None)):
        rp, _ = f(*bump(+h), fit.data)
        rm, _ = f(*bump(-h), fit.data)
        fd = ((np.asarray(rp) - np.asarray(rm)) / (2 * h))[rows]
        return np.linalg.norm(fd - J[rows, col]) / np.linalg.norm(J[rows, col])

    for name in ("cda_1", "dp_reg", "damping", "pump_flow", "leak_amb_tank"):
        i = I.ALL_PARAMS.index(name)
        rows = rows_k if name.startswith("leak") else slice(None)
        err = check(i, lambda d: (theta.at[i].add(d), pt), 1e-2 * abs(float(theta[i])), rows)
        assert err < 5e-3, (name, err)
    err = check(len(I.ALL_PARAMS) + k, lambda d: (theta, pt.at[k].add(d)), 0.05)  # kPa
    assert err < 5e-3, ("p_tank0", k, err)


def test_no_hysteresis_in_reference_data(fit):
    h = I.hysteresis_test(fit)
    assert not h.needed
    assert h.p_value > 1e-3
    assert abs(h.fc_one_step_N) < 0.1  # N, i.e. < 2 % of the 6 N Dahl force of the counter-example


def test_hysteresis_detected_when_present(fit):
    exps = [R.make_experiment(k, duration_s=DURATION_S, seed=20 + i, dahl=True) for i, k in enumerate(KINDS)]
    fit_d = I.identify(exps, params0=fit.params, output_step_s=OUTPUT_STEP_S, max_steps=15)
    assert fit_d.rmse["position_mm"] > 5 * R.SensorNoise().position_std_mm  # the frictionless model misfits
    h = I.hysteresis_test(fit_d)
    assert h.needed
    assert h.p_value < 1e-12 and h.delta_aic < -100
    assert 2.0 < h.fc_one_step_N < 10.0  # true Coulomb level 6 N (one linearised step)


def test_cli_identify_json(fit, experiments, tmp_path, capsys):
    paths = []
    for ts in experiments:
        p = tmp_path / f"{ts.meta['experiment']}.csv"
        write_timeseries(ts, p)
        paths.append(str(p))
    out = tmp_path / "out"
    code = main(["actuator", "identify", *paths, "--out", str(out), "--json", "--no-figures",
                 "--output-step", str(OUTPUT_STEP_S), "--max-steps", "60"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(summary) == {"converged", "model", "params", "param_std", "rmse", "hysteresis_needed",
                            "noise_estimate", "adequate"}
    assert summary["converged"] is True and summary["hysteresis_needed"] is False
    # the model is its own truth here: residuals at the noise, which is estimated from the data
    # (100 Pa sensor noise with 25 / 50 Pa quantisation; 0.01 mm with 0.005 mm)
    assert summary["adequate"] is True and summary["model"] == "spec05"
    noise = R.SensorNoise()
    assert summary["noise_estimate"]["p_actuator_Pa"] == pytest.approx(
        np.hypot(noise.p_actuator_std_Pa, noise.p_actuator_step_Pa / np.sqrt(12)), rel=0.15)
    assert summary["noise_estimate"]["position_mm"] == pytest.approx(noise.position_std_mm, rel=0.2)
    assert set(summary["rmse"]) == {"p_tank_Pa", "p_actuator_Pa", "position_mm"}
    for k, v in summary["params"].items():  # the CSV round trip changes nothing that matters
        assert v == pytest.approx(fit.params[k], rel=1e-3, abs=3e-3 * max(fit.param_std[k], 1e-12) + 1e-9)
    report = json.loads((out / "actuator_identification.json").read_text())
    assert report["synthetic_inputs"] == [True] * len(KINDS)
    assert report["hysteresis_test"]["hysteresis_needed"] is False
    # refuses to overwrite without --force
    code = main(["actuator", "identify", *paths, "--out", str(out), "--no-figures"])
    assert code == 2


def test_cli_reports_bad_input(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("time_s,pwm_pct,supply_voltage_V,p_tank_Pa\n0.0,10,13.9,30000\n0.001,10,13.9,oops\n")
    code = main(["actuator", "identify", str(p), "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "line 3" in err and "p_tank_Pa" in err


def test_cli_rejects_bad_constants(experiments, tmp_path, capsys):
    data = tmp_path / "a.csv"
    write_timeseries(experiments[0], data)
    c = tmp_path / "c.json"
    c.write_text('{"membrane_area_m2": 0.003, "spring_rate": 5}')
    assert main(["actuator", "identify", str(data), "--out", str(tmp_path / "o"), "--constants", str(c)]) == 2
    assert "unknown constant(s) spring_rate" in capsys.readouterr().err
    c.write_text('{"membrane_area_m2": -1}')
    assert main(["actuator", "identify", str(data), "--out", str(tmp_path / "o"), "--constants", str(c)]) == 2
    assert "must be positive" in capsys.readouterr().err


def test_dataset_pads_ragged_experiments_and_masks_missing_channels(experiments):
    short = experiments[0].slice_time(0.0, 1.5).select(("pwm_pct", "supply_voltage_V", "p_actuator_Pa"))
    data, info = I.prepare_dataset([experiments[1], short], output_step_s=OUTPUT_STEP_S)
    assert data.t_in.shape == (2, 3001) and data.y_meas.shape == (2, 301, 3)
    m = np.asarray(data.mask)
    assert m[0].all()
    assert m[1, :151, 1].all() and not m[1, 151:].any()  # chamber pressure only, 1.5 s of it
    assert not m[1, :, 0].any() and not m[1, :, 2].any()
    assert np.all(np.diff(np.asarray(data.t_in), axis=1) > 0)
    assert np.all(np.diff(np.asarray(data.t_out), axis=1) >= 0)
    assert np.isnan(float(data.x0[1])) and np.isfinite(float(data.p_act0[1]))
    assert info.channels[1] == ("p_actuator_Pa",) and info.n_samples == (301, 151)
    # noise levels are estimated from the data (100 Pa sensor noise, 25 Pa quantisation)
    assert float(data.sigma[0, 1]) == pytest.approx(0.1, rel=0.2)
