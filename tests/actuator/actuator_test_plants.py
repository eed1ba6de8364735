"""Two vacuum wastegate actuators that are NOT the spec-05 model: independent test plants (tests only).

The identification (:mod:`jturbo.actuator.identify`) must generalise to hardware whose laws it does not
know (issue 27). These plants are written from scratch in NumPy and integrated with SciPy's LSODA
(a different integrator, a true discontinuous pump relay with event location instead of the model's
smooth Schmitt trigger); nothing here calls the library's model. They share only what a user would
measure and give as :class:`~jturbo.actuator.wastegate.ActuatorConstants` (membrane area at x = 0,
volumes, mass, stroke, end stops, pump switch thresholds) and the solenoid's supply-voltage law
``u = clip(U/12 * PWM/100, 0, 1)`` (spec 5.5, which the compensator relies on).

Plant A -- "EPW with exponential characteristic, two-rate spring, rotary-vane pump, LuGre friction"
    - static pressure of the electro-pneumatic pressure converter with a dead zone (u < 0.08) and an
      exponentially saturating law, ``p_set = p_amb - 42 kPa (1 - exp(-3 w))/(1 - exp(-3))``,
      ``w = max(u - 0.08, 0)/0.92`` (instead of the cubic (4.10));
    - valve passages open *linearly* with the pressure error (``clip(e/3 kPa, 0, 1)``, not a tanh) with a
      square-root area law ``CdA = 0.4 + 1.0 sqrt(u)`` mm^2 (instead of the quadratic (4.9));
    - two-rate spring (8 N/mm below 4 mm, 14 N/mm above, blended over 0.5 mm), preload 15 N;
    - rotary-vane pump whose flow falls linearly with depth of vacuum towards an ultimate pressure of
      10 kPa (``m = 0.2 g/s (p_t - 10 kPa)/(p_amb - 10 kPa)``), not constant;
    - LuGre friction (bristle state, Stribeck curve: F_c = 0.15 N, F_s = 0.25 N, v_s = 2 mm/s), not Dahl.

Plant B -- "poppet regulator with power law, exponentially stiffening spring, spinning-up pump"
    - static pressure ``p_set = p_amb - 45 kPa u^1.6`` (convex);
    - passages open quadratically with the error (``e^2/(e^2 + (2 kPa)^2)``), area *decreasing* with
      duty ``CdA = 1.5 (1 - 0.55 u)`` mm^2;
    - spring ``F = 10 N + 5 N/mm * 8 mm (exp(x/8 mm) - 1)`` (exponentially stiffening);
    - rolling diaphragm: effective area shrinks with stroke, ``A(x) = A_0 (1 - 0.015 x/mm)``;
    - viscous + quadratic damping ``60 v + 500 v|v|`` (N, v in m/s);
    - constant-flow pump (0.07 g/s) whose motor spins up and down with a 0.3 s lag; no friction.

Experiments: the three kinds of the issue (PWM steps, a slow up-down ramp, a supply-voltage drop;
inputs of :func:`jturbo.actuator.reference.input_profile`), sampled at 1 kHz, with white Gaussian
sensor noise of 0.02 mm (position) and 150 Pa (both pressures) and a fine quantisation (0.005 mm, 25 Pa).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from jturbo.actuator.reference import REFERENCE_CONSTANTS, input_profile
from jturbo.timeseries import TimeSeries

R_AIR = 287.05
GAMMA = 1.4
T_GAS = 293.15
P_AMB = 100e3
NOISE = {"position_mm": 0.02, "p_actuator_Pa": 150.0, "p_tank_Pa": 150.0}
QUANT = {"position_mm": 0.005, "p_actuator_Pa": 25.0, "p_tank_Pa": 25.0}
KINDS = ("pwm_steps", "updown_ramp", "voltage_drop")


def _psi(pi):
    """Flow function of an isentropic nozzle, linearised for pi > 0.995 (finite slope at no flow)."""
    pc = (2 / (GAMMA + 1)) ** (GAMMA / (GAMMA - 1))
    pi = min(max(pi, 0.0), 1.0)
    if pi <= pc:
        return math.sqrt(GAMMA * (2 / (GAMMA + 1)) ** ((GAMMA + 1) / (GAMMA - 1)))
    pl = 0.995
    if pi > pl:
        f = math.sqrt(2 * GAMMA / (GAMMA - 1) * (pl ** (2 / GAMMA) - pl ** ((GAMMA + 1) / GAMMA)))
        return f * (1.0 - pi) / (1.0 - pl)
    return math.sqrt(2 * GAMMA / (GAMMA - 1) * (pi ** (2 / GAMMA) - pi ** ((GAMMA + 1) / GAMMA)))


def _orifice(p1, p2, cda_m2):
    """Signed mass flow [kg/s] from 1 to 2 through an effective area."""
    if p1 >= p2:
        return cda_m2 * p1 / math.sqrt(R_AIR * T_GAS) * _psi(p2 / p1)
    return -cda_m2 * p2 / math.sqrt(R_AIR * T_GAS) * _psi(p1 / p2)


def _softplus(z):
    return max(z, 0.0) + math.log1p(math.exp(-abs(z)))


class PlantA:
    name = "A"
    n_extra = 1  # LuGre bristle state

    def p_set(self, u):
        w = max(u - 0.08, 0.0) / 0.92
        return P_AMB - 42e3 * (1 - math.exp(-3 * w)) / (1 - math.exp(-3))

    def cda(self, u):
        return (0.4 + 1.0 * math.sqrt(max(u, 0.0))) * 1e-6

    def openings(self, e):
        o = min(max(e / 3e3, 0.0), 1.0)
        c = min(max(-e / 3e3, 0.0), 1.0)
        return o, c

    def spring(self, x):
        return 15.0 + 8.0 * x + 6.0 * 0.5 * _softplus((x - 4.0) / 0.5)

    def area(self, x, c):
        return c.membrane_area_m2

    def damping(self, v_ms):
        return 100.0 * v_ms

    leaks = (0.02e-6, 0.03e-6, 0.01e-6)  # amb->act, act->tank, amb->tank [m^2]

    def pump(self, pt, on, extra):
        return on * 0.2e-3 * max(pt - 10e3, 0.0) / (P_AMB - 10e3), []

    def friction(self, v_mms, extra):
        z = extra[0]  # bristle deflection [mm]
        s0, s1 = 400.0, 2.0  # N/mm, N s/mm
        fc, fs, vs = 0.15, 0.25, 2.0
        g = (fc + (fs - fc) * math.exp(-(v_mms / vs) ** 2)) / s0
        dz = v_mms - abs(v_mms) / g * z
        return s0 * z + s1 * dz * 1e-3, [dz]


class PlantB:
    name = "B"
    n_extra = 1  # pump motor speed (0..1)

    def p_set(self, u):
        return P_AMB - 45e3 * max(u, 0.0) ** 1.6

    def cda(self, u):
        return 1.5 * (1 - 0.55 * u) * 1e-6

    def openings(self, e):
        b2 = 2e3**2
        return (e * e / (e * e + b2) if e > 0 else 0.0), (e * e / (e * e + b2) if e < 0 else 0.0)

    def spring(self, x):
        return 10.0 + 5.0 * 8.0 * (math.exp(x / 8.0) - 1.0)

    def area(self, x, c):
        return c.membrane_area_m2 * (1.0 - 0.015 * x)

    def damping(self, v_ms):
        return 60.0 * v_ms + 500.0 * v_ms * abs(v_ms)

    leaks = (0.025e-6, 0.015e-6, 0.012e-6)

    def pump(self, pt, on, extra):
        w = extra[0]
        return 0.07e-3 * w, [(on - w) / 0.3]

    def friction(self, v_mms, extra):
        return 0.0, []


PLANTS = {"A": PlantA(), "B": PlantB()}


def _rhs(plant, c, inputs, on):
    tt, pwm, volt = inputs

    def f(t, y):
        pt, pa, x, v = y[:4]
        extra = y[4:]
        P = np.interp(t, tt, pwm)
        U = np.interp(t, tt, volt)
        u = min(max(U / 12.0 * P / 100.0, 0.0), 1.0)
        cda = plant.cda(u)
        o_t, o_a = plant.openings(pa - plant.p_set(u))
        l_aa, l_at, l_t = plant.leaks
        m_to_tank = cda * o_t * _orifice(pa, pt, 1.0) + _orifice(pa, pt, l_at)
        m_from_amb = cda * o_a * _orifice(P_AMB, pa, 1.0) + _orifice(P_AMB, pa, l_aa)
        m_pump, d_pump = plant.pump(pt, on, extra[plant.n_extra - 1:] if plant.name == "B" else [])
        m_tank = m_to_tank + _orifice(P_AMB, pt, l_t) - m_pump
        A = plant.area(x, c)
        Va = c.chamber_volume_m3 - A * x * 1e-3
        dpt = R_AIR * T_GAS * m_tank / c.tank_volume_m3
        dpa = (R_AIR * T_GAS * (m_from_amb - m_to_tank) + pa * A * v * 1e-3) / Va
        d = c.stop_width_mm
        stop = c.stop_stiffness_N_mm * d * (_softplus(-x / d) - _softplus((x - c.stroke_mm) / d))
        ff, d_fric = plant.friction(v, extra[:1] if plant.name == "A" else [])
        F = (P_AMB - pa) * A - plant.spring(x) - plant.damping(v * 1e-3) - ff + stop
        dv = F / c.moving_mass_kg * 1e3
        return np.array([dpt, dpa, v, dv, *d_fric, *d_pump])

    return f


def static_position(name, p_act_Pa, *, consts=REFERENCE_CONSTANTS):
    """Rod position [mm] where the pressure force balances spring and end stops (bisection)."""
    plant, c = PLANTS[name], consts
    lo, hi = -1.0, c.stroke_mm + 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        d = c.stop_width_mm
        stop = c.stop_stiffness_N_mm * d * (_softplus(-mid / d) - _softplus((mid - c.stroke_mm) / d))
        if (P_AMB - p_act_Pa) * plant.area(mid, c) - plant.spring(mid) + stop > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def simulate_plant(name, t, pwm, volt, *, p_tank0=32e3, consts=REFERENCE_CONSTANTS):
    """Noise-free (p_tank_Pa, p_actuator_Pa, position_mm) of plant ``name`` at the times ``t``.

    Starts at rest at the static chamber pressure of the first input (found by a 1 s settling run
    with the tank frozen), pump off; the relay switches exactly at the thresholds (events)."""
    plant = PLANTS[name]
    c = consts
    u0 = min(max(volt[0] / 12.0 * pwm[0] / 100.0, 0.0), 1.0)
    pa0 = min(plant.p_set(u0), P_AMB)
    x0 = static_position(name, pa0, consts=c)
    y = np.array([p_tank0, pa0, x0, 0.0] + [0.0] * plant.n_extra)
    on = 0.0
    inputs = (np.asarray(t), np.asarray(pwm, float), np.asarray(volt, float))
    out = np.empty((t.size, 4 + plant.n_extra))
    t0, i0 = float(t[0]), 0
    while True:
        def ev(_t, yy):
            return yy[0] - (c.pump_off_kPa * 1e3 if on else c.pump_on_kPa * 1e3)

        ev.terminal = True
        ev.direction = -1 if on else 1
        sol = solve_ivp(_rhs(plant, c, inputs, on), (t0, float(t[-1])), y, method="LSODA", t_eval=t[i0:],
                        events=ev, rtol=1e-7, atol=np.array([0.1, 0.1, 1e-5, 1e-3] + [1e-7] * plant.n_extra),
                        max_step=2e-3)
        if not sol.success:
            raise RuntimeError(f"plant {name}: {sol.message}")
        n = sol.t.size
        out[i0:i0 + n] = sol.y.T
        i0 += n
        if sol.status != 1 or i0 >= t.size:
            break
        t0 = float(sol.t_events[0][0])
        y = sol.y_events[0][0]
        on = 1.0 - on
    return out[:, 0], out[:, 1], out[:, 2]


def plant_experiment(name, kind, *, duration_s, seed=0, fs_hz=1000.0, noise=True):
    """A noisy experiment of plant ``name`` as a :class:`TimeSeries` (channels as measured)."""
    t, pwm, volt = input_profile(kind, duration_s, fs_hz)
    pt, pa, x = simulate_plant(name, t, pwm, volt)
    rng = np.random.default_rng(seed)
    clean = {"p_tank_Pa": pt, "p_actuator_Pa": pa, "position_mm": x}
    meas = {}
    for k, v in clean.items():
        y = v + (NOISE[k] * rng.standard_normal(v.size) if noise else 0.0)
        meas[k] = np.round(y / QUANT[k]) * QUANT[k] if noise else y
    meta = {"source": f"test plant {name} (tests/actuator/actuator_test_plants.py; not the spec-05 model)",
            "experiment": kind, "seed": str(seed), "sampling_hz": f"{fs_hz:g}"}
    return TimeSeries(t, {"pwm_pct": pwm, "supply_voltage_V": volt, "p_ambient_Pa": np.full(t.size, P_AMB),
                          **meas}, meta)


def plant_experiments(name, *, duration_s, seed=0, kinds=KINDS):
    return [plant_experiment(name, k, duration_s=duration_s, seed=seed + i) for i, k in enumerate(kinds)]
