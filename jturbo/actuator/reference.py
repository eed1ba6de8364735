"""Reference actuator and SYNTHETIC experiment generator (no public measured actuator data exists).

The reference parameter set is invented, not measured: it describes a plausible automotive vacuum
wastegate actuator (62 mm membrane, 10 mm stroke, 150 cm^3 chamber, 2 L vacuum reservoir held at
30-35 kPa by a switched pump) and is chosen to agree with the numbers the thesis reports (spec
section 5): the valve area and static-pressure curves have the shapes of Table 4.1 (CdA concave and
increasing, p_PWM a decreasing cubic from ambient), fixed leak areas of order 1e-8 m^2, and at the
demonstration operating point :data:`DEMO_POSITION_MM` a supply drop 13.9 V -> 11.1 V moves the chamber
pressure by about 2.5 kPa and the wastegate position by about 10 % of its stroke (thesis Figure 4.1).

Everything this module produces carries ``source: synthetic`` in its metadata.

Reference values (units as in :data:`jturbo.actuator.wastegate.PARAM_UNITS`):

================  =========  =====================================================================
parameter         value      meaning
================  =========  =====================================================================
cda_0..cda_2      0.35, 1.6, -0.9 mm^2   valve effective area CdA(u), u = U/12 * PWM/100 (4.9)
ppwm_0..ppwm_3    101, -10, -45, 15 kPa  static chamber pressure p_PWM(u) (4.10): 101 -> 61 kPa
dp_reg            4 kPa      pressure error over which the plunger opens fully
leak_amb_act      0.03 mm^2  ambient -> chamber leak (3e-8 m^2)
leak_act_tank     0.02 mm^2  chamber -> tank leak through the valve (2e-8 m^2)
leak_amb_tank     0.015 mm^2 ambient -> tank leak through ducts (1.5e-8 m^2)
pump_flow         0.08 g/s   vacuum pump mass flow while on (about constant, spec 5.4)
spring_f0/k1/k2   12 N, 6.5 N/mm, 0.3 N/mm^2  preload and stiffening spring (Figure 4.11)
damping           120 N s/m  viscous damping of rod and membrane (overdamped, zeta ~ 1.3)
================  =========  =====================================================================

:data:`REFERENCE_DAHL_PARAMS` adds Dahl friction (F_c = 6 N, x_s = 0.1 mm i.e. sigma = 60 N/mm, alpha = 1) for the
*hysteresis-present* counterpart used to show that the hysteresis test can also answer "yes".
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.actuator.wastegate import (
    ActuatorConstants,
    SolverOptions,
    outputs_from_states,
    simulate,
    static_state,
)
from jturbo.timeseries import TimeSeries

SYNTHETIC = "synthetic (jturbo.actuator.reference; reference parameters, not a measurement)"

REFERENCE_CONSTANTS = ActuatorConstants()

REFERENCE_PARAMS: dict[str, float] = {
    "cda_0": 0.35, "cda_1": 1.6, "cda_2": -0.9,
    "ppwm_0": 101.0, "ppwm_1": -10.0, "ppwm_2": -45.0, "ppwm_3": 15.0,
    "dp_reg": 4.0,
    "leak_amb_act": 0.03, "leak_act_tank": 0.02, "leak_amb_tank": 0.015,
    "pump_flow": 0.08,
    "spring_f0": 12.0, "spring_k1": 6.5, "spring_k2": 0.3,
    "damping": 120.0,
}
REFERENCE_DAHL_PARAMS: dict[str, float] = {**REFERENCE_PARAMS, "dahl_fc": 6.0, "dahl_xs": 0.1,
                                           "dahl_alpha": 1.0}

#: position used for the voltage-disturbance demonstration (thesis Figures 4.1 and 4.13)
DEMO_POSITION_MM = 2.0
NOMINAL_VOLTAGE_V = 13.9
DROPPED_VOLTAGE_V = 11.1
P_AMBIENT_PA = 100e3
P_TANK_START_KPA = 32.0


class SensorNoise(NamedTuple):
    """White Gaussian noise (std) then quantisation (step) of each measured channel."""

    p_actuator_std_Pa: float = 100.0
    p_actuator_step_Pa: float = 25.0
    p_tank_std_Pa: float = 100.0
    p_tank_step_Pa: float = 50.0
    position_std_mm: float = 0.01
    position_step_mm: float = 0.005


NO_NOISE = SensorNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
TRUTH_OPTIONS = SolverOptions(rtol=1e-9, atol=1e-9, adjoint="reverse")


def _profile(t, knots_t, knots_v):
    return np.interp(t, knots_t, knots_v)


def input_profile(kind: str, duration_s: float, fs_hz: float = 1000.0):
    """(t, pwm_pct, supply_V) of one experiment type; ``kind`` in :data:`EXPERIMENT_KINDS`."""
    n = int(round(duration_s * fs_hz)) + 1
    t = np.arange(n) / fs_hz
    D = duration_s
    volt = np.full(n, NOMINAL_VOLTAGE_V)
    if kind == "pwm_steps":
        levels = [20.0, 60.0, 35.0, 80.0, 50.0, 10.0, 70.0, 25.0]
        k = max(1, int(np.ceil(D / 1.0)))
        seg = D / k
        idx = np.minimum((t / seg).astype(int), k - 1)
        pwm = np.asarray([levels[i % len(levels)] for i in idx])
        pwm[t < min(0.3, 0.1 * D)] = levels[0]
    elif kind == "pwm_ramp":
        # thesis Figure 4.12: a ramp followed by a step
        pwm = _profile(t, [0, 0.15 * D, 0.55 * D, 0.55 * D + 1e-3, 0.8 * D, 0.8 * D + 1e-3, D],
                       [15, 15, 85, 85, 85, 30, 30])
        pwm = np.where(t >= 0.8 * D, 30.0, pwm)
    elif kind == "updown_ramp":
        # thesis Figure 4.9: slow up-down ramp for hysteresis
        pwm = _profile(t, [0, 0.05 * D, 0.5 * D, 0.95 * D, D], [10, 10, 90, 10, 10])
    elif kind == "voltage_drop":
        pwm = np.full(n, 45.0)
        volt = _profile(t, [0, D / 3, D / 3 + 0.02, 2 * D / 3, 2 * D / 3 + 0.02, D],
                        [NOMINAL_VOLTAGE_V, NOMINAL_VOLTAGE_V, DROPPED_VOLTAGE_V, DROPPED_VOLTAGE_V,
                         NOMINAL_VOLTAGE_V, NOMINAL_VOLTAGE_V])
    else:
        raise ValueError(f"unknown experiment kind '{kind}' (expected one of {', '.join(EXPERIMENT_KINDS)})")
    return t, pwm.astype(float), volt


EXPERIMENT_KINDS = ("pwm_steps", "pwm_ramp", "updown_ramp", "voltage_drop")


def simulate_truth(params, t, pwm, volt, p_amb, *, dahl=False, consts=REFERENCE_CONSTANTS,
                   p_tank0_kPa=P_TANK_START_KPA, options=TRUTH_OPTIONS):
    """Noise-free outputs (dict of channels) of the model from the static state at the first input."""
    y0 = static_state(params, consts, pwm[0], volt[0], p_amb[0], p_tank0_kPa, 0.0)
    ys, _ = simulate(params, consts, t, pwm, volt, p_amb, y0, t, dahl=dahl, options=options)
    return outputs_from_states(ys)


_simulate_truth_jit = jax.jit(simulate_truth, static_argnames=("dahl", "consts", "options"))


def add_sensor_noise(clean: dict, noise: SensorNoise, rng: np.random.Generator) -> dict:
    """Gaussian noise then quantisation (round to the step) per channel; returns new arrays."""

    def meas(x, std, step):
        y = np.asarray(x) + std * rng.standard_normal(np.shape(x))
        return np.round(y / step) * step if step > 0 else y

    return {
        "p_tank_Pa": meas(clean["p_tank_Pa"], noise.p_tank_std_Pa, noise.p_tank_step_Pa),
        "p_actuator_Pa": meas(clean["p_actuator_Pa"], noise.p_actuator_std_Pa, noise.p_actuator_step_Pa),
        "position_mm": meas(clean["position_mm"], noise.position_std_mm, noise.position_step_mm),
    }


def make_experiment(kind: str, *, duration_s: float = 8.0, fs_hz: float = 1000.0, seed: int = 0,
                    params=None, dahl: bool = False, noise: SensorNoise = SensorNoise(),
                    consts: ActuatorConstants = REFERENCE_CONSTANTS) -> TimeSeries:
    """A SYNTHETIC experiment: reference model response to a standard input, with sensor noise.

    The supply voltage is 13.9 V (engine running) except in ``voltage_drop``; ambient 100 kPa; the tank
    starts at 32 kPa with the pump off and the actuator at rest.
    """
    if params is None:
        params = REFERENCE_DAHL_PARAMS if dahl else REFERENCE_PARAMS
    t, pwm, volt = input_profile(kind, duration_s, fs_hz)
    p_amb = np.full_like(t, P_AMBIENT_PA)
    p = {k: jnp.asarray(v, float) for k, v in params.items()}
    clean = _simulate_truth_jit(p, jnp.asarray(t), jnp.asarray(pwm), jnp.asarray(volt), jnp.asarray(p_amb),
                                dahl=dahl, consts=consts)
    clean = {k: np.asarray(v) for k, v in clean.items()}
    if not all(np.all(np.isfinite(v)) for v in clean.values()):
        raise RuntimeError(f"reference simulation of '{kind}' failed (non-finite states)")
    meas = add_sensor_noise(clean, noise, np.random.default_rng(seed))
    meta = {
        "source": SYNTHETIC,
        "experiment": kind,
        "seed": str(seed),
        "sampling_hz": f"{fs_hz:g}",
        "dahl_friction": "yes" if dahl else "no",
        "noise": ", ".join(f"{k}={v:g}" for k, v in noise._asdict().items()),
    }
    channels = {"pwm_pct": pwm, "supply_voltage_V": volt, "p_ambient_Pa": p_amb, **meas}
    return TimeSeries(t, channels, meta)


def reference_experiments(*, duration_s: float = 8.0, fs_hz: float = 1000.0, seed: int = 0,
                          kinds=EXPERIMENT_KINDS, dahl: bool = False, noise: SensorNoise = SensorNoise()):
    """The standard set of SYNTHETIC identification experiments (one per kind, seeds seed, seed+1, ...)."""
    return [make_experiment(k, duration_s=duration_s, fs_hz=fs_hz, seed=seed + i, dahl=dahl, noise=noise)
            for i, k in enumerate(kinds)]
