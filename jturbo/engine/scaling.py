"""Automatic map scale factors for an engine (issue 21: "the turbomachines are scaled to the engine
automatically unless scale factors are given, and the chosen factors are reported").

Two steps, each checked against a known truth (tests/engine_point/test_scaling.py):

1. :func:`auto_scaling` — sizing from the measured maps alone (numpy, a documented heuristic). Design point:
   engine speed N, intake pressure p_d (the engine file's, else 2 bar), intake temperature
   T_im = T_coolant + 15 K, volumetric efficiency 0.9, exhaust temperature ``T_exhaust_K`` (850 K), exhaust
   pressure = p_d, exhaust flow = air flow x 1.05 (fuel):

   - compressor flow factor = engine air flow (corrected to the map's reference, spec 01 §1.2) / the flow of
     the map's peak-efficiency point; compressor speed factor 1;
   - turbine flow factor = exhaust flow (corrected) / the flow of the turbine map's peak-efficiency point;
     turbine speed factor such that the turbine's peak-efficiency point turns at the same physical speed as
     the compressor's (one shaft), with the turbine inlet at ``T_exhaust_K``.

   A map without an efficiency column uses its middle point. The factors depend on the maps only through the
   physical machine they describe: a map whose flows are a times and speeds b times those of another gives
   factors 1/a and 1/b times the other's (the same engine-side machine).

2. :func:`match_intake_pressure` — the turbine flow factor f_t that makes the solved steady state
   (:class:`~jturbo.engine.operating_point.OperatingPointModel`) reach a known intake pressure p* at one
   operating point (the engine file's), all other factors kept:

       g(u) = p_im(f_t = e^u) / p* - 1 = 0

   solved by the secant method in u = ln f_t with a bracket (p_im falls as f_t grows: a larger turbine
   passes the exhaust at a lower pressure), each evaluation one call of the model's compiled, vmapped
   solve with the scale factors as arguments (no recompilation). A point without a steady state on the way
   halves the step back towards the last good factor; no convergence in ``max_iter`` evaluations is
   reported (``converged=False`` with the reason), never a silent factor.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jturbo import thermo
from jturbo.combustion import geometry as geo
from jturbo.engine.air_path import AirPath, MapScaling

T_EXHAUST_K = 850.0
ETA_V = 0.9


def _peak(m):
    eff = None if m.efficiency is None else np.asarray(m.efficiency, float)
    i = int(np.nanargmax(eff)) if eff is not None and np.any(eff > 0) else m.n_points // 2
    return float(np.asarray(m.speed)[i]), float(np.asarray(m.mass_flow)[i])


def auto_scaling(engine, speed_rpm, compressor_fit, compressor_map, turbine_fit, turbine_map, *,
                 p_intake_Pa=None, air: AirPath = AirPath(), T_exhaust_K: float = T_EXHAUST_K):
    """(compressor MapScaling, turbine MapScaling) of step 1 of the module docstring; the fits give only their
    reference scales (``fit.scales``: T_ref, p_ref, rpm per map speed unit)."""
    p_d = 2.0e5 if p_intake_Pa is None else float(p_intake_Pa)
    T_im = air.T_coolant_K + 15.0
    V_d = float(geo.displacement(engine.geometry))
    W_air = ETA_V * p_d / (thermo.AIR.R * T_im) * V_d * engine.n_cylinders * float(speed_rpm) / 120.0
    sc, st = compressor_fit.scales, turbine_fit.scales
    n_c, w_c = _peak(compressor_map)
    w_air_corr = W_air * np.sqrt(air.T_amb_K / sc.T_ref_K) / (air.p_amb_Pa / sc.p_ref_Pa)
    f_c = w_air_corr / w_c
    n_t, w_t = _peak(turbine_map)
    W_exh = 1.05 * W_air
    w_exh_corr = W_exh * np.sqrt(T_exhaust_K / st.T_ref_K) / (p_d / st.p_ref_Pa)
    f_t = w_exh_corr / w_t
    rpm_c = n_c * sc.rpm_per_unit * np.sqrt(air.T_amb_K / sc.T_ref_K)
    s_t = rpm_c / (n_t * st.rpm_per_unit * np.sqrt(T_exhaust_K / st.T_ref_K))
    return MapScaling(float(f_c), 1.0), MapScaling(float(f_t), float(s_t))


class ScalingMatch(NamedTuple):
    """Result of :func:`match_intake_pressure`: the (compressor, turbine) scalings, the intake pressure
    reached [Pa], evaluations used, converged flag and (when not converged) why."""

    scalings: tuple
    intake_pressure_Pa: float
    evaluations: int
    converged: bool
    reason: str


def match_intake_pressure(model, controls, speed_rpm, p_target_Pa, *, scalings=None, rtol=1e-9, max_iter=30,
                          pad_to=None) -> ScalingMatch:
    """The turbine flow factor for which ``model`` reaches ``p_target_Pa`` at one point (step 2 of the module
    docstring). ``controls``/``speed_rpm`` one point (scalars); ``scalings`` the start (default the model's);
    ``pad_to`` as for :meth:`OperatingPointModel.solve` (share its compiled program)."""
    sc_c, sc_t = model.scalings() if scalings is None else scalings
    if not (np.isfinite(p_target_Pa) and p_target_Pa > model.air.p_amb_Pa):
        return ScalingMatch((sc_c, sc_t), float("nan"), 0, False,
                            f"target intake pressure {p_target_Pa:g} Pa is not above ambient ({model.air.p_amb_Pa:g} Pa)")
    n_eval = 0

    def g(u):
        nonlocal n_eval
        n_eval += 1
        r = model.solve(controls, np.asarray([speed_rpm], float), scalings=(sc_c, sc_t._replace(flow=float(np.exp(u)))),
                        pad_to=pad_to)
        return float(r.values["boost_Pa"][0]) / p_target_Pa - 1.0 if r.converged[0] else float("nan")

    u0 = float(np.log(sc_t.flow))
    g0 = g(u0)
    if not np.isfinite(g0):
        return ScalingMatch((sc_c, sc_t), float("nan"), n_eval, False,
                            f"no steady state at the start turbine flow factor {sc_t.flow:g}")
    # p_im falls as f_t grows: too much boost (g > 0) -> larger turbine; first step 10 %
    u1 = u0 + (0.1 if g0 > 0 else -0.1)
    g1 = g(u1)
    while not np.isfinite(g1) and n_eval < max_iter:
        u1 = 0.5 * (u0 + u1)
        g1 = g(u1)
    while n_eval < max_iter:
        if np.isfinite(g1) and abs(g1) <= rtol:
            p = (1.0 + g1) * p_target_Pa
            return ScalingMatch((sc_c, sc_t._replace(flow=float(np.exp(u1)))), p, n_eval, True, "")
        if not np.isfinite(g1) or g1 == g0:
            break
        step = -g1 * (u1 - u0) / (g1 - g0)
        step = float(np.clip(step, -0.5, 0.5))  # at most a factor e^0.5 per step
        u0, g0 = u1, g1
        u1 = u0 + step
        g1 = g(u1)
        while not np.isfinite(g1) and n_eval < max_iter:
            u1 = 0.5 * (u0 + u1)
            g1 = g(u1)
    p = (1.0 + g1) * p_target_Pa if np.isfinite(g1) else float("nan")
    return ScalingMatch((sc_c, sc_t._replace(flow=float(np.exp(u1)))), p, n_eval, False,
                        f"the turbine flow factor did not reach the intake pressure {p_target_Pa / 1e5:.4g} bar in "
                        f"{n_eval} solves (last relative mismatch {g1:.3g})")
