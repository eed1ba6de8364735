"""Single-zone closed-cycle cylinder-pressure model driven by a Wiebe burn (spec 04 §4.1-4.2), pure JAX.

Between IVC and EVO the charge is one ideal gas of constant ratio of specific heats gamma and fixed
mass. With the combustion heat Q_c(theta) = Q_tot x(theta) (x a single or double Wiebe, spec (3.1)) and
the wall heat Q_w, the first law of spec 04 §4.2 solved for the pressure is the linear ODE

    dp/dtheta = [(gamma - 1) (dQ_c/dtheta - dQ_w/dtheta) - gamma p dV/dtheta] / V

whose integrating factor V^gamma gives the closed form (the model is *integrated in theta*)

    p(theta) V(theta)^gamma = p_1 V_1^gamma + (gamma - 1) * integral_{theta_1}^{theta} V^(gamma-1) (dQ_c - dQ_w).

The integral is evaluated by the trapezoidal rule on a grid ``oversample`` times finer than the samples
(in Q_c for the burn, so a sharp premixed spike is integrated exactly in heat), as one cumulative sum:
no sequential loop, so a fit's Jacobian costs a few vectorised passes. Wall heat (optional) follows
Hohenberg (SAE 790825):

    h = C_h * 130 V^-0.06 (p/1 bar)^0.8 T^-0.4 (v_p + 1.4)^0.8   [W/(m^2 K)],   T = p V / (m R)
    dQ_w/dtheta = h A(theta) (T - T_w) / (6 n_rpm)               [J/deg]

with m R = p_1 V_1 / T_1 from the state at the first sample. Because Q_w depends on p, the closed form
is iterated (Picard, ``n_picard`` passes from the adiabatic solution; the wall heat is a small
perturbation, each pass gains about one decade). :func:`simulate_pressure_rk4` integrates the same ODE
with classical fixed-step RK4 (``lax.scan``) and serves as the reference in the tests (agreement to a
few Pa).

Parameters (:class:`SingleZoneParams`, physical units):
    wiebe              :class:`~jturbo.combustion.wiebe.SingleWiebe` or ``DoubleWiebe``; angles are TRUE crank angles
    q_total_J          total combustion heat Q_tot [J]
    compression_ratio  effective CR (sets V_c = V_d/(CR - 1))
    p_start_Pa         absolute pressure at the first sample [Pa]
    pegging_offset_Pa  dp with p_measured = p_model - dp (i.e. p_abs = p_meas + dp) [Pa]
    tdc_offset_deg     delta with theta_true = theta_measured - delta [deg]
    heat_transfer_scale C_h (1 = Hohenberg)
    gamma              ratio of specific heats
Inputs (:class:`SingleZoneInputs`, a pytree, batched by stacking): measured angles [deg], geometry,
speed [rpm], T at the first sample [K], wall temperature [K].
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jturbo.combustion import geometry as geo
from jturbo.combustion.wiebe import DoubleWiebe, SingleWiebe, burn_rate, burned_fraction
from jturbo.traces import EngineGeometry

HOHENBERG_C1 = 130.0
HOHENBERG_C2 = 1.4
DEFAULT_OVERSAMPLE = 2
DEFAULT_PICARD = 4


class SingleZoneParams(NamedTuple):
    """Parameters of the single-zone pressure model (module docstring)."""

    wiebe: SingleWiebe | DoubleWiebe
    q_total_J: float
    compression_ratio: float
    p_start_Pa: float
    pegging_offset_Pa: float = 0.0
    tdc_offset_deg: float = 0.0
    heat_transfer_scale: float = 1.0
    gamma: float = 1.35


class SingleZoneInputs(NamedTuple):
    """Inputs: measured angles theta_deg (n,) [deg], geometry, speed_rpm, T_start_K, T_wall_K."""

    theta_deg: jax.Array
    geometry: EngineGeometry
    speed_rpm: float
    T_start_K: float = 300.0
    T_wall_K: float = 450.0


def _fine_grid(theta, oversample: int):
    """Angles with ``oversample`` - 1 points inserted between samples; the samples are every ``oversample``-th."""
    if oversample == 1:
        return theta
    frac = jnp.arange(oversample) / oversample
    inner = (theta[:-1, None] + (theta[1:] - theta[:-1])[:, None] * frac[None, :]).reshape(-1)
    return jnp.concatenate([inner, theta[-1:]])


def _cum_trapz(f, g):
    """Running integral of f dg (trapezoidal), starting at 0."""
    inc = 0.5 * (f[1:] + f[:-1]) * (g[1:] - g[:-1])
    return jnp.concatenate([jnp.zeros((1,), dtype=inc.dtype), jnp.cumsum(inc)])


def hohenberg_coefficient(p, V, T, mean_piston_speed):
    """Hohenberg heat-transfer coefficient [W/(m^2 K)] for p [Pa], V [m^3], T [K], v_p [m/s]."""
    return HOHENBERG_C1 * V**-0.06 * (p / 1e5) ** 0.8 * T**-0.4 * (mean_piston_speed + HOHENBERG_C2) ** 0.8


def wall_heat_rate(p, V, A, T, T_wall, mean_piston_speed, speed_rpm, scale=1.0):
    """dQ_w/dtheta [J/deg] = C_h h A (T - T_w) / (6 n) (Hohenberg)."""
    return scale * hohenberg_coefficient(p, V, T, mean_piston_speed) * A * (T - T_wall) / (6.0 * speed_rpm)


@partial(jax.jit, static_argnames=("oversample", "n_picard", "heat_transfer"))
def simulate_cycle(params: SingleZoneParams, inputs: SingleZoneInputs, *, oversample: int = DEFAULT_OVERSAMPLE,
                   n_picard: int = DEFAULT_PICARD, heat_transfer: bool = True) -> dict:
    """Fine-grid solution: dict of theta_true_deg, p_Pa (absolute), V_m3, T_K, Qc_J, Qw_J (cumulative); the
    measured samples are every ``oversample``-th point (``p_Pa[::oversample]``)."""
    g = inputs.geometry
    th = _fine_grid(jnp.asarray(inputs.theta_deg) - params.tdc_offset_deg, oversample)
    cr, gam = params.compression_ratio, params.gamma
    V = geo.volume(th, g, cr)
    Vg1 = V ** (gam - 1.0)
    Qc = params.q_total_J * burned_fraction(params.wiebe, th)
    Ic = _cum_trapz(Vg1, Qc)
    C = params.p_start_Pa * V[0] ** gam
    p = (C + (gam - 1.0) * Ic) / V**gam
    mR = params.p_start_Pa * V[0] / inputs.T_start_K
    dQw = jnp.zeros_like(th)
    if heat_transfer:
        A = geo.wall_area(th, g, cr)
        vp = geo.mean_piston_speed(g, inputs.speed_rpm)
        def picard(_, p):
            dQw = wall_heat_rate(p, V, A, p * V / mR, inputs.T_wall_K, vp, inputs.speed_rpm,
                                 params.heat_transfer_scale)
            Iw = _cum_trapz(Vg1 * dQw, th)
            return (C + (gam - 1.0) * (Ic - Iw)) / V**gam

        p = jax.lax.fori_loop(0, n_picard, picard, p)
        dQw = wall_heat_rate(p, V, A, p * V / mR, inputs.T_wall_K, vp, inputs.speed_rpm, params.heat_transfer_scale)
    return {"theta_true_deg": th, "p_Pa": p, "V_m3": V, "T_K": p * V / mR, "Qc_J": Qc,
            "Qw_J": _cum_trapz(dQw, th)}


def simulate_pressure(params: SingleZoneParams, inputs: SingleZoneInputs, *, oversample: int = DEFAULT_OVERSAMPLE,
                      n_picard: int = DEFAULT_PICARD, heat_transfer: bool = True):
    """Absolute model pressure [Pa] at the measured sample angles."""
    out = simulate_cycle(params, inputs, oversample=oversample, n_picard=n_picard, heat_transfer=heat_transfer)
    return out["p_Pa"][::oversample]


def predict_measured(params: SingleZoneParams, inputs: SingleZoneInputs, **kw):
    """What the transducer reads: p_model - pegging offset [Pa] at the measured angles."""
    return simulate_pressure(params, inputs, **kw) - params.pegging_offset_Pa


@partial(jax.jit, static_argnames=("substeps", "heat_transfer"))
def simulate_pressure_rk4(params: SingleZoneParams, inputs: SingleZoneInputs, *, substeps: int = 16,
                          heat_transfer: bool = True):
    """Reference solution of the same ODE by fixed-step RK4 (``substeps`` per sample interval), absolute p [Pa]."""
    g = inputs.geometry
    th = jnp.asarray(inputs.theta_deg) - params.tdc_offset_deg
    cr, gam = params.compression_ratio, params.gamma
    V1 = geo.volume(th[0], g, cr)
    mR = params.p_start_Pa * V1 / inputs.T_start_K
    vp = geo.mean_piston_speed(g, inputs.speed_rpm)

    def rhs(t, p):
        V = geo.volume(t, g, cr)
        dV = geo.dvolume_dtheta(t, g)
        dQc = params.q_total_J * burn_rate(params.wiebe, t)
        dQw = 0.0
        if heat_transfer:
            dQw = wall_heat_rate(p, V, geo.wall_area(t, g, cr), p * V / mR, inputs.T_wall_K, vp, inputs.speed_rpm,
                                 params.heat_transfer_scale)
        return ((gam - 1.0) * (dQc - dQw) - gam * p * dV) / V

    def interval(p, ends):
        t0, t1 = ends
        h = (t1 - t0) / substeps

        def step(p, i):
            t = t0 + i * h
            k1 = rhs(t, p)
            k2 = rhs(t + h / 2, p + h / 2 * k1)
            k3 = rhs(t + h / 2, p + h / 2 * k2)
            k4 = rhs(t + h, p + h * k3)
            return p + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None

        p, _ = jax.lax.scan(step, p, jnp.arange(substeps))
        return p, p

    p0 = jnp.asarray(params.p_start_Pa, dtype=jnp.float64)
    _, ps = jax.lax.scan(interval, p0, (th[:-1], th[1:]))
    return jnp.concatenate([p0[None], ps])
