"""Automatic map scale factors for an engine (issue 21: "the turbomachines are scaled to the engine
automatically unless scale factors are given"). Numpy, on the measured maps; a documented heuristic.

Design point: engine speed N, intake pressure p_d (the engine file's, else 2 bar), intake temperature
T_im = T_coolant + 15 K, volumetric efficiency 0.9, exhaust temperature ``T_exhaust_K`` (850 K), exhaust
pressure = p_d, exhaust flow = air flow x 1.05 (fuel):

- compressor flow factor = engine air flow (corrected to the map's reference) / the flow of the map's
  peak-efficiency point; compressor speed factor 1;
- turbine flow factor = exhaust flow (corrected) / the flow of the turbine map's peak-efficiency point;
  turbine speed factor such that the turbine's peak-efficiency point turns at the same physical speed as the
  compressor's (one shaft), with the turbine inlet at ``T_exhaust_K``.

A map without an efficiency column uses its middle point. The result is a starting scale, reported by the
CLI; give factors explicitly to match a known boost pressure.
"""

from __future__ import annotations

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
    """(compressor MapScaling, turbine MapScaling) of the module docstring."""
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
