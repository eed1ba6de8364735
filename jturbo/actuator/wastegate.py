"""Vacuum wastegate actuator: solenoid valve, actuator chamber, vacuum tank, membrane/rod mechanics.

Pure JAX model of thesis chapter 4.3 (spec section 5), integrated with diffrax.

States ``y = [p_t, p_a, x, v, s, z]`` in well-scaled units:
tank pressure ``p_t`` [kPa], chamber pressure ``p_a`` [kPa], rod position ``x`` [mm] (0 = wastegate
closed, ``stroke_mm`` = fully open), rod velocity ``v`` [mm/s], vacuum-pump switch state ``s`` [-]
(0 off, 1 on), normalised Dahl friction state ``z = F_f / F_c`` [-] (stays 0 without Dahl).

Inputs (time series, linearly interpolated): PWM duty cycle [%], supply voltage U [V], ambient
pressure [Pa].

Equations
---------
- Supply voltage (spec 5.5): the plunger follows ``U/12 * PWM``: ``u = clip(U/12 * PWM/100, 0, 1)``.
- Valve (spec (4.9)-(4.11)): effective area ``CdA(u) = c0 + c1 u + c2 u^2`` [mm^2] and static chamber
  pressure ``p_PWM(u) = b0 + b1 u + b2 u^2 + b3 u^3`` [kPa]. Flow runs chamber -> tank while
  ``p_a > p_PWM`` and ambient -> chamber while ``p_a < p_PWM``, and stops at ``p_a = p_PWM`` (4.11).
  The on/off switch of (4.11) is regularised (the plunger opens in proportion to the pressure error
  until fully open): with ``z = tanh((p_a - p_PWM)/dp_reg)`` the open areas are
  ``CdA * sp(z)`` to the tank and ``CdA * sp(-z)`` from ambient, ``sp(z) = (z + sqrt(z^2 + eps^2))/2``
  (``eps`` = ``VALVE_EPS``; at ``p_a = p_PWM`` both passages keep ``eps/2 * CdA``, a small valve leak).
  Each passage is the compressible orifice (4.3)-(4.4) of :mod:`jturbo.actuator.orifice`.
- Leaks (fixed effective areas, spec 5.4): ambient -> chamber, chamber -> tank, ambient -> tank (ducts).
- Vacuum pump: constant mass flow ``pump_flow`` [g/s] out of the tank while on; the 30/35 kPa switch
  controller (on above 35 kPa, off below 30 kPa) is a hysteresis relay with memory, written as a
  smooth Schmitt trigger: ``tau ds/dt = S(z) - s`` with ``S`` logistic and
  ``z = (p_t - p_on)/w - c + (K + 2c) s``, ``K = (p_on - p_off)/w``, ``c = ln K + 1``, ``w`` = 10 Pa,
  ``tau`` = 5 ms (:func:`relay_argument`). The positive feedback of ``s`` on its own threshold (35 kPa
  while off, 30 kPa while on) makes ``s ~ 0`` and ``s ~ 1`` the only stable states between the
  thresholds (the memory), and the off state ceases to exist when ``p_t`` reaches 35 kPa (the on
  state when it falls to 30 kPa; ``c`` places the fold there, to within ~10 Pa), so the pump
  switches crisply, within ~20 ms, while the right-hand side stays differentiable.
- Volumes (4.5), isothermal: ``d(p V)/dt = m R T``; tank ``V_t`` constant, chamber
  ``V_a = V_0 - A_m x`` (the membrane moves into the chamber as it opens), so
  ``dp_a/dt = (R T m_a + p_a A_m dx/dt) / V_a``.
- Mechanics (4.6)-(4.8): ``m x'' = (p_amb - p_a) A_m - F_spring(x) - b x' - F_f + F_stop(x)``, the
  vacuum pulling the rod open against the spring; exhaust force on the plate neglected (as measured,
  Figure 4.10). Nonlinear spring ``F_spring = f0 + k1 x + k2 x^2`` [N, x in mm]. Smooth end stops
  ``F_stop = k_s d (softplus(-x/d) - softplus((x - stroke)/d))``.
- Dahl friction (4.8), optional: ``dF_f/dx = sigma (1 - F_f/F_c sgn(x'))^alpha``, written for the
  normalised state ``z = F_f/F_c`` as ``dz/dt = x'/x_s (1 - z sgn(x'))^alpha`` with the presliding
  displacement ``x_s = F_c/sigma`` [mm] and ``sgn(v) ~ tanh(v / v_s)``; friction force ``F_f = F_c z``.
  Parameters ``dahl_fc`` [N], ``dahl_xs`` [mm], ``dahl_alpha`` [-] (``sigma = F_c/x_s``, see
  :func:`dahl_sigma`). With this form ``F_c = 0`` is a regular point where friction vanishes: the
  model without Dahl is nested in the model with it, which the hysteresis test uses.

``params`` is a dict of float scalars (identified quantities, units in :data:`PARAM_UNITS`);
``consts`` an :class:`ActuatorConstants` (geometry and controller settings, measured, not identified:
the data identify only the flow/volume and force/area ratios, so areas and volumes must be given).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import diffrax
import jax
import jax.numpy as jnp

from jturbo.actuator.orifice import R_AIR, mass_flow_bidirectional

VALVE_EPS = 0.02

PARAM_UNITS: dict[str, str] = {
    "cda_0": "mm^2", "cda_1": "mm^2", "cda_2": "mm^2",
    "ppwm_0": "kPa", "ppwm_1": "kPa", "ppwm_2": "kPa", "ppwm_3": "kPa",
    "dp_reg": "kPa",
    "leak_amb_act": "mm^2", "leak_act_tank": "mm^2", "leak_amb_tank": "mm^2",
    "pump_flow": "g/s",
    "spring_f0": "N", "spring_k1": "N/mm", "spring_k2": "N/mm^2",
    "damping": "N s/m",
    "dahl_fc": "N", "dahl_xs": "mm", "dahl_alpha": "-",
}
BASE_PARAMS: tuple[str, ...] = tuple(k for k in PARAM_UNITS if not k.startswith("dahl_"))
DAHL_PARAMS: tuple[str, ...] = ("dahl_fc", "dahl_xs", "dahl_alpha")
STATE_NAMES = ("p_tank_kPa", "p_act_kPa", "x_mm", "v_mm_s", "pump_on", "dahl_z")


def dahl_sigma(params):
    """Dahl stiffness ``sigma = F_c / x_s`` [N/mm] of spec (4.8) from the fitted parameters."""
    return params["dahl_fc"] / params["dahl_xs"]


class ActuatorConstants(NamedTuple):
    """Known (measured/design) constants of the actuator installation; SI unless the name says."""

    membrane_area_m2: float = 3.0e-3  # effective membrane area A_m (62 mm diameter)
    chamber_volume_m3: float = 150e-6  # chamber + hose volume at x = 0
    tank_volume_m3: float = 2.0e-3  # vacuum reservoir
    moving_mass_kg: float = 0.15  # membrane, rod and wastegate linkage
    stroke_mm: float = 10.0  # rod travel between the end stops
    stop_stiffness_N_mm: float = 100.0  # end-stop (seat/linkage) stiffness
    stop_width_mm: float = 0.05  # softplus width of the end-stop contact
    gas_temperature_K: float = 293.15
    pump_on_kPa: float = 35.0  # switch controller: pump on above this tank pressure
    pump_off_kPa: float = 30.0  # ... and off below this one
    relay_width_kPa: float = 0.01
    relay_time_s: float = 0.005
    dahl_velocity_mm_s: float = 0.5  # velocity scale of the smoothed sign in Dahl's model
    voltage_ref_V: float = 12.0  # spec (4.12): the plunger follows U/12 * PWM
    p_ambient_default_Pa: float = 100e3  # used when a series has no ambient-pressure channel


def effective_duty(pwm_pct, supply_V, consts: ActuatorConstants):
    """Duty seen by the plunger, ``u = clip(U/12 * PWM/100, 0, 1)`` (spec 5.5), dimensionless."""
    return jnp.clip(supply_V / consts.voltage_ref_V * pwm_pct / 100.0, 0.0, 1.0)


#: knots of the flexible ("spline") valve laws on the effective duty u in [0, 1], and the number of
#: spring knots (spread uniformly over the stroke) -- see :func:`monotone_spline`
SPLINE_KNOTS = 6
FLEX_VALVE_NAMES: tuple[str, ...] = (tuple(f"cda_n{k}" for k in range(SPLINE_KNOTS)) + ("ppwm_0",)
                                     + tuple(f"ppwm_s{k}" for k in range(SPLINE_KNOTS)))
FLEX_SPRING_NAMES: tuple[str, ...] = ("spring_f0",) + tuple(f"spring_s{k}" for k in range(SPLINE_KNOTS))
#: parameters of the flexible model (``model="flexible"`` in :mod:`jturbo.actuator.identify`)
FLEX_PARAMS: tuple[str, ...] = (FLEX_VALVE_NAMES + ("dp_reg", "leak_amb_act", "leak_act_tank", "leak_amb_tank",
                                                    "pump_flow", "pump_slope") + FLEX_SPRING_NAMES + ("damping",))
PARAM_UNITS.update({f"cda_n{k}": "mm^2" for k in range(SPLINE_KNOTS)})
PARAM_UNITS.update({f"ppwm_s{k}": "kPa" for k in range(SPLINE_KNOTS)})
PARAM_UNITS.update({f"spring_s{k}": "N/mm" for k in range(SPLINE_KNOTS)})
PARAM_UNITS["pump_slope"] = "g/(s kPa)"


def monotone_spline(xi, lo, hi, slopes):
    """``G(xi) = integral from lo to xi of g``, ``g`` the piecewise-linear interpolant of the knot
    ``slopes`` (K+1 values on uniform knots lo..hi, held constant outside): a C1 quadratic spline,
    non-decreasing wherever all slopes are >= 0 (the monotonicity constraint is a sign constraint on
    the parameters). ``xi`` any shape; ``slopes`` a sequence of scalars."""
    s = jnp.stack([jnp.asarray(v, float) for v in slopes])
    K = s.shape[0] - 1
    h = (hi - lo) / K
    cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (s[:-1] + s[1:]) * h)])
    xi = jnp.asarray(xi, float)
    i = jnp.clip(jnp.floor((xi - lo) / h).astype(int), 0, K - 1)
    d = jnp.clip(xi - (lo + i * h), 0.0, h)
    g = cum[i] + s[i] * d + (s[i + 1] - s[i]) * d * d / (2 * h)
    return g + s[0] * jnp.minimum(xi - lo, 0.0) + s[K] * jnp.maximum(xi - hi, 0.0)


def _knot_values(params, prefix):
    return [params[f"{prefix}{k}"] for k in range(SPLINE_KNOTS)]


def valve_cda_mm2(params, u):
    """Effective valve area [mm^2], floored at 1e-6 mm^2: spec (4.9) ``CdA(u) = c0 + c1 u + c2 u^2``, or,
    for the flexible model (keys ``cda_n0..``), the piecewise-linear interpolant of the (positive) knot
    values on ``u = 0, 0.2, ..., 1``."""
    if "cda_n0" in params:
        nodes = jnp.stack(_knot_values(params, "cda_n"))
        return jnp.maximum(jnp.interp(u, jnp.linspace(0.0, 1.0, SPLINE_KNOTS), nodes), 1e-6)
    return jnp.maximum(params["cda_0"] + params["cda_1"] * u + params["cda_2"] * u**2, 1e-6)


def valve_p_pwm_kPa(params, u):
    """Static chamber pressure [kPa]: spec (4.10) ``p_PWM(u) = b0 + b1 u + b2 u^2 + b3 u^3``, or, for the
    flexible model (keys ``ppwm_s0..``), the monotone decreasing spline
    ``p_PWM(u) = ppwm_0 - G(u)`` (:func:`monotone_spline`, slopes ``ppwm_s* >= 0`` kPa per unit duty)."""
    if "ppwm_s0" in params:
        return params["ppwm_0"] - monotone_spline(u, 0.0, 1.0, _knot_values(params, "ppwm_s"))
    return params["ppwm_0"] + u * (params["ppwm_1"] + u * (params["ppwm_2"] + u * params["ppwm_3"]))


def spring_force_N(params, x_mm, consts: "ActuatorConstants | None" = None):
    """Nonlinear spring [N], x in mm (spec (4.7), Figure 4.11): ``F = f0 + k1 x + k2 x^2``, or, for the
    flexible model (keys ``spring_s0..``), the monotone spline ``F = f0 + G(x)`` whose stiffness
    ``dF/dx`` is the piecewise-linear interpolant of ``spring_s* >= 0`` [N/mm] on knots spread
    uniformly over ``[0, consts.stroke_mm]`` (so ``consts`` is required then)."""
    if "spring_s0" in params:
        if consts is None:
            raise ValueError("the flexible spring needs the actuator constants (its knots span the stroke)")
        return params["spring_f0"] + monotone_spline(x_mm, 0.0, consts.stroke_mm, _knot_values(params, "spring_s"))
    return params["spring_f0"] + x_mm * (params["spring_k1"] + x_mm * params["spring_k2"])


def pump_flow_g_s(params, p_tank_kPa, consts: "ActuatorConstants"):
    """Vacuum-pump mass flow while on [g/s]: constant ``pump_flow`` (spec 5.4), or, with ``pump_slope``
    (flexible model), ``pump_flow + pump_slope (p_t - p_mid)``, ``p_mid`` the middle of the switch band
    (a displacement pump's flow falls as the vacuum deepens)."""
    if "pump_slope" in params:
        p_mid = 0.5 * (consts.pump_on_kPa + consts.pump_off_kPa)
        return params["pump_flow"] + params["pump_slope"] * (p_tank_kPa - p_mid)
    return params["pump_flow"]


def stop_force_N(x_mm, consts: ActuatorConstants):
    """Smooth end stops at 0 and ``stroke_mm`` (positive = towards open) [N]."""
    d = consts.stop_width_mm
    return consts.stop_stiffness_N_mm * d * (jax.nn.softplus(-x_mm / d)
                                             - jax.nn.softplus((x_mm - consts.stroke_mm) / d))


def _sp(z):
    return 0.5 * (z + jnp.sqrt(z * z + VALVE_EPS**2))


def chamber_flows(params, consts: ActuatorConstants, p_t_kPa, p_a_kPa, u, p_amb_Pa):
    """Mass flows [kg/s]: (into chamber, into tank) excluding the pump, spec (4.3), (4.11)."""
    T = consts.gas_temperature_K
    pt, pa = p_t_kPa * 1e3, p_a_kPa * 1e3
    cda = valve_cda_mm2(params, u) * 1e-6
    z = jnp.tanh((p_a_kPa - valve_p_pwm_kPa(params, u)) / params["dp_reg"])
    m_v_tank = cda * _sp(z) * mass_flow_bidirectional(pa, pt, T, 1.0)  # chamber -> tank
    m_v_amb = cda * _sp(-z) * mass_flow_bidirectional(p_amb_Pa, pa, T, 1.0)  # ambient -> chamber
    m_l_aa = mass_flow_bidirectional(p_amb_Pa, pa, T, params["leak_amb_act"] * 1e-6)
    m_l_at = mass_flow_bidirectional(pa, pt, T, params["leak_act_tank"] * 1e-6)
    m_l_t = mass_flow_bidirectional(p_amb_Pa, pt, T, params["leak_amb_tank"] * 1e-6)
    m_act = m_v_amb + m_l_aa - m_v_tank - m_l_at
    m_tank = m_v_tank + m_l_at + m_l_t
    return m_act, m_tank


def relay_argument(p_tank_kPa, s, consts: ActuatorConstants):
    """Argument ``z`` of the pump relay's logistic (see module docstring), dimensionless."""
    w = consts.relay_width_kPa
    K = (consts.pump_on_kPa - consts.pump_off_kPa) / w
    c = math.log(K) + 1.0
    return (p_tank_kPa - consts.pump_on_kPa) / w - c + (K + 2.0 * c) * s


def vector_field(t, y, args, dahl: bool = False):
    """dy/dt of the actuator (see module docstring); ``args = (params, consts, inputs)``."""
    params, consts, inputs = args
    pwm, volt, p_amb = inputs.evaluate(t)
    u = effective_duty(pwm, volt, consts)
    p_t, p_a, x, v, s, z = y
    T = consts.gas_temperature_K
    A = consts.membrane_area_m2
    m_act, m_tank = chamber_flows(params, consts, p_t, p_a, u, p_amb)
    m_tank = m_tank - pump_flow_g_s(params, p_t, consts) * 1e-3 * s
    dp_t = R_AIR * T * m_tank / consts.tank_volume_m3 * 1e-3
    V_a = consts.chamber_volume_m3 - A * x * 1e-3
    dp_a = (R_AIR * T * m_act + p_a * 1e3 * A * v * 1e-3) / V_a * 1e-3
    F = ((p_amb - p_a * 1e3) * A - spring_force_N(params, x, consts) - params["damping"] * v * 1e-3
         + stop_force_N(x, consts))
    if dahl:
        F = F - params["dahl_fc"] * z
        sgn = jnp.tanh(v / consts.dahl_velocity_mm_s)
        base = jnp.clip(1.0 - z * sgn, 0.0, 2.0)
        dz = v / params["dahl_xs"] * base ** params["dahl_alpha"]
    else:
        dz = jnp.zeros_like(z)
    dv = F / consts.moving_mass_kg * 1e3
    tau = consts.relay_time_s
    ds = (jax.nn.sigmoid(relay_argument(p_t, s, consts)) - s) / tau
    return jnp.stack([dp_t, dp_a, v, dv, ds, dz])


class SolverOptions(NamedTuple):
    """Integration settings (explicit adaptive Runge-Kutta; see docs in :func:`simulate`)."""

    rtol: float = 1e-6
    atol: float = 1e-6
    dt0: float = 1e-3
    dtmax: float = 0.02
    stability: float = 2.0  # dt <= stability / (fastest rate), see :func:`stable_dtmax`
    max_steps: int = 100_000
    adjoint: str = "forward"  # "forward" (jax.jvp/jacfwd) or "reverse" (RecursiveCheckpointAdjoint)
    solver: str = "tsit5"  # "tsit5", "dopri5", "bosh3" (explicit) or "kvaerno5" (implicit, for comparison)
    fixed_step: float = 0.0  # > 0: constant steps of min(fixed_step, stable_dtmax) [s] instead of adaptive ones


_SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "bosh3": diffrax.Bosh3,
    "heun": diffrax.Heun,
    "ralston": diffrax.Ralston,
    "kvaerno5": diffrax.Kvaerno5,
}


def stable_dtmax(params, consts: ActuatorConstants, options: "SolverOptions", dahl: bool):
    """Largest step keeping the fastest linear modes inside the explicit solver's stability region [s].

    The step-size controller only sees the error of the solution, not of its forward-mode tangents:
    a mode that the solution does not excite (the overdamped rod mode ``b/m``, the end-stop contact
    ``sqrt(k_stop/m)``, the relay ``1/tau``, Dahl's presliding ``v/x_s`` with v = 100 mm/s) can be
    stepped past its stability limit without any visible error while the tangents (the Jacobian
    columns) blow up. Capping ``dt`` at ``stability / rate`` (2.0 for Tsit5, whose stability region
    reaches about -3.5 on the real axis) keeps them bounded (tested against finite differences).
    """
    m = consts.moving_mass_kg
    k_spring = (jnp.max(jnp.abs(jnp.stack(_knot_values(params, "spring_s")))) if "spring_s0" in params
                else jnp.abs(params["spring_k1"]))
    rates = [params["damping"] / m,
             jnp.sqrt((consts.stop_stiffness_N_mm + k_spring) * 1e3 / m),
             jnp.asarray(1.0 / consts.relay_time_s)]
    if dahl:
        rates.append(100.0 / params["dahl_xs"])
    lam = jnp.max(jnp.stack([jnp.asarray(r, float) for r in rates]))
    return jax.lax.stop_gradient(jnp.minimum(options.dtmax, options.stability / lam))


def make_inputs(t_in, pwm_pct, supply_V, p_amb_Pa):
    """Linear interpolation of the input time series, columns (PWM %, U V, p_amb Pa)."""
    ys = jnp.stack([jnp.asarray(pwm_pct, float), jnp.asarray(supply_V, float),
                    jnp.asarray(p_amb_Pa, float)], axis=-1)
    return diffrax.LinearInterpolation(ts=jnp.asarray(t_in, float), ys=ys)


def simulate(params, consts: ActuatorConstants, t_in, pwm_pct, supply_V, p_amb_Pa, y0, t_out, *,
             dahl: bool = False, options: SolverOptions = SolverOptions()):
    """Integrate the actuator from ``y0`` at ``t_out[0]``; return states (len(t_out), 6).

    Explicit Tsit5 with a PID step-size controller by default: the fastest eigenvalues (end-stop contact,
    ~820 rad/s; the overdamped rod mode, ~800 1/s) sit inside its stability region at the ~2.5 ms
    steps the accuracy needs anyway (``dt`` is capped by :func:`stable_dtmax`), so an implicit solver
    gains nothing: Kvaerno5 needs as many or more steps, each far dearer, and fails on the switching
    experiments (measured in ``identification/wastegate_identify.py --solver-study``).
    ``options.adjoint='forward'`` makes the solve forward-mode differentiable (``jax.jacfwd``), the
    natural choice for Levenberg-Marquardt Jacobians of few parameters; ``'reverse'`` supports
    ``jax.grad``.
    """
    inputs = make_inputs(t_in, pwm_pct, supply_V, p_amb_Pa)
    t_out = jnp.asarray(t_out, float)
    adjoint = diffrax.ForwardMode() if options.adjoint == "forward" else diffrax.RecursiveCheckpointAdjoint()
    solver = _SOLVERS[options.solver]()
    dt_stable = stable_dtmax(params, consts, options, dahl)
    if options.fixed_step > 0:
        dt0 = jnp.minimum(options.fixed_step, dt_stable)
        controller = diffrax.ConstantStepSize()
    else:
        dt0 = options.dt0
        controller = diffrax.PIDController(rtol=options.rtol, atol=options.atol, dtmax=dt_stable)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(functools.partial(vector_field, dahl=dahl)), solver, t0=t_out[0], t1=t_out[-1], dt0=dt0,
        y0=jnp.asarray(y0, float), args=(params, consts, inputs),
        saveat=diffrax.SaveAt(ts=t_out),
        stepsize_controller=controller,
        adjoint=adjoint, max_steps=options.max_steps, throw=False,
    )
    bad = sol.result != diffrax.RESULTS.successful
    return jnp.where(bad, jnp.nan, sol.ys), sol.stats["num_steps"]


def outputs_from_states(ys):
    """Measured channels from states: dict p_tank_Pa, p_actuator_Pa, position_mm."""
    return {"p_tank_Pa": ys[:, 0] * 1e3, "p_actuator_Pa": ys[:, 1] * 1e3, "position_mm": ys[:, 2]}


# --- statics -------------------------------------------------------------------------------------------

def _bisect(f, lo, hi, n=60):
    """Root of a decreasing function on [lo, hi] by ``n`` bisection steps (pure, jittable)."""

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        pos = f(mid) > 0
        return jnp.where(pos, mid, lo), jnp.where(pos, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n, body, (jnp.asarray(lo, float), jnp.asarray(hi, float)))
    return 0.5 * (lo + hi)


def static_chamber_pressure_kPa(params, consts, u, p_tank_kPa, p_amb_Pa):
    """Steady chamber pressure [kPa] at duty ``u``: zero net chamber flow (with valve leaks), spec (4.11)."""

    def f(pa):
        return chamber_flows(params, consts, p_tank_kPa, pa, u, p_amb_Pa)[0]

    return _bisect(f, p_tank_kPa, p_amb_Pa * 1e-3)


def static_position_mm(params, consts, p_act_kPa, p_amb_Pa):
    """Steady rod position [mm]: pressure force = spring - end stops (no friction), spec (4.6)-(4.7)."""

    def f(x):
        return ((p_amb_Pa - p_act_kPa * 1e3) * consts.membrane_area_m2 - spring_force_N(params, x, consts)
                + stop_force_N(x, consts))

    return _bisect(f, -2.0, consts.stroke_mm + 2.0)


def static_state(params, consts, pwm_pct, supply_V, p_amb_Pa, p_tank_kPa, pump_on=0.0):
    """Steady state vector (6,) for constant inputs and a given tank pressure."""
    u = effective_duty(pwm_pct, supply_V, consts)
    pa = static_chamber_pressure_kPa(params, consts, u, p_tank_kPa, p_amb_Pa)
    x = static_position_mm(params, consts, pa, p_amb_Pa)
    return jnp.stack([jnp.asarray(p_tank_kPa, float), pa, x, 0.0 * x, jnp.asarray(pump_on, float), 0.0 * x])
