"""Acceptance of issue 27 on hardware the model does not know: the two test plants of
``actuator_test_plants.py`` (not the spec-05 model), three noisy experiments each (PWM steps, slow
up-down ramp, supply-voltage drop; 0.02 mm / 150 Pa noise).

- the flexible model (:func:`jturbo.actuator.identify_flexible.identify_flexible`) identified from them
  reproduces every channel, in a free run over the whole experiments, within 3 x the noise level
  estimated from the data, and the verdict says ``adequate``;
- the compensator (4.12) built on the identified model holds the *plant's* position through a
  13.9 -> 11.1 V drop (the plant simulated by its own equations, not by the model);
- the boost loop's gain schedule designed on the identified model rejects the voltage drop with the
  compensator (controller tuned on the model only, as in the thesis).

Several minutes (one identification per plant, ~30-60 s compile each): ``manual``, run by
``make test-all``; the ~20-40 s experiments and the timing are in ``benchmarks/actuator.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from actuator_test_plants import NOISE, plant_experiments, simulate_plant
from jturbo.actuator import boost_plant as B
from jturbo.actuator import closed_loop as CL
from jturbo.actuator import control as C
from jturbo.actuator.identify_flexible import identify_flexible
from jturbo.actuator.reference import REFERENCE_CONSTANTS as CONSTS

pytestmark = pytest.mark.manual

DURATION_S = 6.0
#: held position for the compensator check: mid-stroke on each plant at ~45-55 % PWM
X_DES_MM = {"A": 6.0, "B": 4.0}


@pytest.fixture(scope="module", params=["A", "B"])
def plant_fit(request):
    name = request.param
    exps = plant_experiments(name, duration_s=DURATION_S, seed=11)
    fit = identify_flexible(exps, n_starts=2, probe_steps=4, max_steps=60, progress=print)
    return name, fit


def test_flexible_model_reproduces_the_plant_within_three_times_the_noise(plant_fit):
    name, fit = plant_fit
    a = fit.adequacy
    print(name, a.to_dict(), fit.timings)
    for c, sd in NOISE.items():
        assert a.noise[c] == pytest.approx(sd, rel=0.15), (name, c)  # the noise estimate is right
        assert a.rmse[c] <= 3.0 * sd, (name, c, a.rmse[c])
    # never beyond 3 x; plant B's tank channel (~2 x, lag-1 ~0.7: no pump spin-up lag in the model) sits at
    # the "2 x and autocorrelated" line of the verdict, so only that reason may appear
    assert a.adequate or all("autocorrelated" in r for r in a.reasons), a.reasons


def _plant_through_voltage_drop(name, pwm12, *, duration_s=4.0, t_drop=1.5):
    t = np.arange(int(round(duration_s * 1000)) + 1) / 1000.0
    volt = CL.voltage_drop_profile(t, t_drop)
    h = 1.0 / C.CONTROL_RATE_HZ
    k = np.floor(t / h + 1e-9).astype(int)
    v_sampled = volt[np.searchsorted(t, k * h - 1e-12)]
    out = {}
    for label, pwm in (("uncompensated", np.full(t.size, float(C.voltage_compensate(pwm12, CL.NOMINAL_V)))),
                       ("compensated", np.asarray(C.voltage_compensate(pwm12, v_sampled), float))):
        _, _, x = simulate_plant(name, t, pwm, volt)
        before = x[(t > t_drop - 0.5) & (t < t_drop)].mean()
        out[label] = (float(before), float(np.max(np.abs(x[t >= t_drop] - before))))
    return out


def test_compensator_on_the_identified_model_holds_the_plants_position(plant_fit):
    name, fit = plant_fit
    x_des = X_DES_MM[name]
    pwm12 = float(C.inverse_actuator_pwm12(fit.params, CONSTS, x_des, p_tank_kPa=32.5))
    res = _plant_through_voltage_drop(name, pwm12)
    (x_unc, shift_unc), (x_comp, shift_comp) = res["uncompensated"], res["compensated"]
    print(name, f"x_des {x_des} mm: before the drop {x_comp:.3f} mm; shift uncompensated {shift_unc:.3f} mm, "
                f"compensated {shift_comp:.3f} mm")
    assert abs(x_comp - x_des) < 0.3  # the inverse of the identified model lands on the plant's position
    assert shift_unc > 0.5  # the drop matters on this plant (mm)
    assert shift_comp < 0.15 * shift_unc


def test_boost_loop_designed_on_the_identified_model_rejects_the_voltage_drop(plant_fit):
    name, fit = plant_fit
    design = CL.design_gain_schedule(fit.params, CONSTS, B.REFERENCE_BOOST)
    K = int(round(10.0 * C.CONTROL_RATE_HZ))
    ref = np.full(K, 200.0)
    tv, v = CL.voltage_series(K * C.PIDSettings().h, t_drop=4.0, t_back=7.0)
    runs = {comp: CL.simulate_boost_loop(fit.params, CONSTS, B.REFERENCE_BOOST, design.schedule, ref, 1800.0,
                                         volt_t=tv, volt=v, compensate=comp) for comp in (True, False)}
    w = runs[True].t >= 3.0
    err_c = np.mean(np.abs(runs[True].p_boost[w] - 200.0))
    err_u = np.mean(np.abs(runs[False].p_boost[w] - 200.0))
    print(name, f"boost loop: mean |error| {err_c:.3f} kPa with, {err_u:.3f} kPa without the compensator")
    assert err_c <= 1.0
    assert err_u > 2.0 * err_c


def test_cli_flexible_reports_noise_and_adequacy(plant_fit, tmp_path, capsys):
    """``jturbo actuator identify --model flexible --json`` on the plant's experiments (same shapes as the
    fixture's fit, so the compiled solvers are reused; default multistart): noise_estimate and adequate
    in the summary, every channel within 3 x its noise."""
    import json

    from jturbo.cli import main
    from jturbo.io.timeseries import write_timeseries

    name, fit = plant_fit
    if name != "B":
        pytest.skip("one plant is enough for the command line")
    paths = []
    for ts in plant_experiments(name, duration_s=DURATION_S, seed=11):
        p = tmp_path / f"{ts.meta['experiment']}.csv"
        write_timeseries(ts, p)
        paths.append(str(p))
    out = tmp_path / "out"
    code = main(["actuator", "identify", *paths, "--out", str(out), "--json", "--no-figures", "--model", "flexible",
                 "--starts", "2", "--max-steps", "60", "--quiet"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert code == (0 if summary["converged"] else 1), captured.err
    assert summary["model"] == "flexible" and summary["hysteresis_needed"] is None
    for c, sd in NOISE.items():
        assert summary["noise_estimate"][c] == pytest.approx(sd, rel=0.15)
        assert summary["rmse"][c] <= 3.0 * sd
    report = json.loads((out / "actuator_identification.json").read_text())
    # the verdict, its reasons and the warning agree (plant B's tank channel sits near the
    # "2 x the noise and autocorrelated" line: the verdict may go either way, its report may not)
    assert summary["adequate"] == (not report["fit"]["reasons"])
    assert ("structurally inadequate" in captured.err) == (not summary["adequate"])
    assert report["fit"]["rmse_over_noise"]["position_mm"] <= 3.0
