"""Simple turbo/intake model for closed-loop boost-control studies (a stand-in for the MVEM, spec 5.7).

The boost pressure ``p_b`` [kPa] (upstream of the throttle, throttle fully open, HP stage active at low
engine speed as in the thesis' strategy) answers the wastegate with first-order dynamics:

    tau(N) dp_b/dt = p_ss(x, N) - p_b
    p_ss(x, N)     = p_amb + dp_max(N) * (1 - xi)^q,        xi = clip(x / stroke, 0, 1)
    dp_max(N)      = dp_ref * (N / N_ref)^e_p                (boost rise with the wastegate closed)
    tau(N)         = tau_ref * (N_ref / N)^e_tau             (turbocharger lag: slower at low speed)

so the static gain ``dp_ss/dx = -q dp_max(N) (1 - xi)^(q-1) / stroke`` depends on both the wastegate
position and the engine speed, which is why the controller is gain-scheduled over (desired boost,
engine speed). The reference values (dp_ref = 190 kPa and tau_ref = 0.35 s at 2000 rpm, q = 2,
e_p = 1.5, e_tau = 1) give 240 kPa (the thesis' maximum) with the wastegate 14 % open at 2000 rpm
and at most 223 kPa (wastegate closed) at 1500 rpm. The model is invented for this purpose (documented,
not fitted to an engine); the full mean-value engine model comes later.

:func:`plant_vector_field` couples it to the actuator ODE of :mod:`jturbo.actuator.wastegate`
(state ``[actuator (6), p_b]``).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from jturbo.actuator.wastegate import vector_field as actuator_vector_field


class BoostPlantParams(NamedTuple):
    p_ambient_kPa: float = 100.0
    dp_ref_kPa: float = 190.0
    n_ref_rpm: float = 2000.0
    speed_exponent: float = 1.5
    wastegate_exponent: float = 2.0
    tau_ref_s: float = 0.35
    tau_speed_exponent: float = 1.0
    stroke_mm: float = 10.0


REFERENCE_BOOST = BoostPlantParams()


def boost_rise_kPa(bp: BoostPlantParams, n_rpm):
    """``dp_max(N)`` [kPa]: boost above ambient with the wastegate closed."""
    return bp.dp_ref_kPa * (n_rpm / bp.n_ref_rpm) ** bp.speed_exponent


def boost_time_constant_s(bp: BoostPlantParams, n_rpm):
    """``tau(N)`` [s]."""
    return bp.tau_ref_s * (bp.n_ref_rpm / n_rpm) ** bp.tau_speed_exponent


def boost_steady_kPa(bp: BoostPlantParams, x_mm, n_rpm):
    """Steady boost pressure ``p_ss(x, N)`` [kPa] for wastegate rod position ``x_mm``."""
    xi = jnp.clip(x_mm / bp.stroke_mm, 0.0, 1.0)
    return bp.p_ambient_kPa + boost_rise_kPa(bp, n_rpm) * (1.0 - xi) ** bp.wastegate_exponent


def wastegate_for_boost_mm(bp: BoostPlantParams, p_kPa, n_rpm):
    """Inverse statics: rod position [mm] giving steady boost ``p_kPa`` at ``n_rpm`` (clipped to the stroke)."""
    frac = jnp.clip((p_kPa - bp.p_ambient_kPa) / boost_rise_kPa(bp, n_rpm), 0.0, 1.0)
    return bp.stroke_mm * (1.0 - frac ** (1.0 / bp.wastegate_exponent))


def boost_derivative(bp: BoostPlantParams, p_b, x_mm, n_rpm):
    """``dp_b/dt`` [kPa/s]."""
    return (boost_steady_kPa(bp, x_mm, n_rpm) - p_b) / boost_time_constant_s(bp, n_rpm)


class HeldInputs(eqx.Module):
    """Actuator inputs within one controller period: PWM held (zero-order hold at 80 Hz), the supply
    voltage a linear interpolation of its time series, ambient pressure constant."""

    pwm_pct: jax.Array
    p_ambient_Pa: jax.Array
    ts: jax.Array
    volt: jax.Array

    def evaluate(self, t):
        return jnp.stack([self.pwm_pct, jnp.interp(t, self.ts, self.volt), self.p_ambient_Pa])


def plant_vector_field(t, y, args):
    """d/dt of ``[actuator states (6), p_b]``; ``args = (act_params, consts, boost, inputs, n_rpm)``."""
    act_params, consts, bp, inputs, n_rpm = args
    dy = actuator_vector_field(t, y[:6], (act_params, consts, inputs))
    dpb = boost_derivative(bp, y[6], y[2], n_rpm)
    return jnp.concatenate([dy, dpb[None]])
