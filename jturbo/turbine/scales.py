"""Reference scales that turn a turbine map's variables into the groups of the turbine models.

The turbine families need (spec 01 §1.3–1.4, spec 03): the reference state (T_ref, p_ref) of the
correction, the rotor inlet radius r_t,in and the speed in rpm (for the blade tip speed U and so for the
blade-speed ratio U/C (2.45) and the zero-flow expansion ratio beta_0(N) (2.52)), and the exhaust gas
properties (:data:`jturbo.thermo.EXHAUST`). Maps often lack some of them (percent-speed gas-turbine maps,
maps without a diameter or reference state, flows "as given"). The groups then only need a *consistent*
scale (spec 01 §1.4): :func:`scales_for` picks a documented nominal one and records which quantities
are nominal, so that every fit report says so.

Nominal-scale rule (the turbine counterpart of :mod:`jturbo.compressor.scales`):

- T_ref, p_ref absent: ``NOMINAL_T_REF_K`` = 873.15 K (a hot-gas-stand turbine inlet temperature) and
  101325 Pa. U/C uses T_ref, so this only fixes the scale of the spouting velocity C.
- speed not in rpm, or rotor radius absent: only the tip speed U = pi N r / 30 enters the models, so the
  product (rpm per map unit) x r is chosen such that the **median blade-speed ratio of the map's points
  is** ``NOMINAL_UC`` = 0.65 (turbine maps are measured around the efficiency peak, which lies at
  U/C ~ 0.6–0.7, spec 03 §3.6). With rpm speeds this fixes r; with a known radius it fixes the rpm
  scale; with neither, r = ``NOMINAL_RADIUS_M`` (20 mm, a small automotive turbine) and the rule fixes
  the rpm scale. The efficiency model (2.46) is a polynomial in U/C, so the fitted curve is the same
  for any such scale (its coefficients are re-scaled); beta_0 depends on U^2 times a fitted geometry
  factor, which absorbs the scale as well.
- flow units: the families predict the flow in the map's own unit (corrected kg/s, or "as given");
  ``flow_ref`` (the largest mapped flow) only normalises parameters. An inlet area in m^2 is reported
  only when the flow is a corrected mass flow with a stated reference state (:func:`area_m2_per_unit`).

Also recorded (not nominal, from the data): ``speed_ref`` (the top mapped speed line, the speed unit of
the speed-linear efficiency coefficients), ``speed_min`` (the lowest mapped speed), ``ratio_ref`` (the largest mapped expansion ratio, where the
discharge coefficient is normalised) and ``vanes`` (the distinct vane positions, ``[0.]`` for fixed
geometry). ``TurbineScales`` is a pytree of floats and one small array: maps with other scales but the
same number of vane positions reuse the same compiled fits.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jturbo import thermo
from jturbo.maps import TurbineMap

NOMINAL_T_REF_K = 873.15
NOMINAL_P_REF_PA = 101325.0
NOMINAL_UC = 0.65
NOMINAL_RADIUS_M = 0.02


class TurbineScales(NamedTuple):
    """Reference scales of one turbine map (a JAX pytree; see module docstring).

    T_ref_K [K], p_ref_Pa [Pa], radius_m (rotor inlet radius r_t,in) [m], rpm_per_unit (map speed unit
    -> rpm), speed_ref and speed_min (top and lowest mapped speed) [map speed unit], flow_ref [map flow
    unit], ratio_ref [-], vanes (V,) [-], gas (:class:`jturbo.thermo.Gas`, exhaust).
    """

    T_ref_K: float
    p_ref_Pa: float
    radius_m: float
    rpm_per_unit: float
    speed_ref: float
    speed_min: float
    flow_ref: float
    ratio_ref: float
    vanes: np.ndarray
    gas: thermo.Gas = thermo.EXHAUST

    @property
    def k(self):
        return self.gas.k

    @property
    def n_vanes(self) -> int:
        return int(np.shape(self.vanes)[0])

    def rpm(self, speed):
        """Map speed -> rpm."""
        return speed * self.rpm_per_unit


def map_vanes(m: TurbineMap) -> np.ndarray:
    """Vane position of every point (zeros for a fixed-geometry map)."""
    return np.zeros(m.n_points) if m.vane_position is None else np.asarray(m.vane_position, float)


def scales_for(m: TurbineMap, gas: thermo.Gas = thermo.EXHAUST) -> tuple[TurbineScales, tuple[str, ...]]:
    """The scales of a turbine map and the names of those that are nominal (see module docstring)."""
    if not isinstance(m, TurbineMap):
        raise TypeError(f"turbine scales need a TurbineMap, got {type(m).__name__}")
    nominal = []
    meta = m.meta
    T_ref, p_ref = meta.T_ref_K, meta.p_ref_Pa
    if T_ref is None:
        T_ref = NOMINAL_T_REF_K
        nominal.append("T_ref_K")
    if p_ref is None:
        p_ref = NOMINAL_P_REF_PA
        nominal.append("p_ref_Pa")
    speed = np.asarray(m.speed, float)
    beta = np.asarray(m.expansion_ratio, float)
    radius = meta.diameter_m / 2.0 if meta.diameter_m else None
    rpm_per_unit = 1.0 if meta.speed_unit == "rpm" else None
    if rpm_per_unit is None or radius is None:
        # median over the points of U/C = (pi/30) (rpm_per_unit r) N / C  ==  NOMINAL_UC
        c = np.asarray(thermo.spouting_velocity(beta, T_ref, gas))
        ok = (c > 0) & (speed > 0)
        if not np.any(ok):
            raise ValueError("cannot choose a nominal speed scale: no point with speed > 0 and expansion ratio > 1")
        product = NOMINAL_UC * 30.0 / (np.pi * float(np.median(speed[ok] / c[ok])))
        if rpm_per_unit is None:
            nominal.append("speed_rpm")
            if radius is None:
                radius = NOMINAL_RADIUS_M
                nominal.append("radius_m")
            rpm_per_unit = product / radius
        else:
            radius = product / rpm_per_unit
            nominal.append("radius_m")
    scales = TurbineScales(
        T_ref_K=float(T_ref), p_ref_Pa=float(p_ref), radius_m=float(radius), rpm_per_unit=float(rpm_per_unit),
        speed_ref=float(np.max(speed)), speed_min=float(np.min(speed)), flow_ref=float(np.max(np.abs(m.mass_flow))), ratio_ref=float(np.max(beta)),
        vanes=np.asarray(m.vane_positions, float), gas=gas)
    return scales, tuple(nominal)


def tip_speed(scales: TurbineScales, speed):
    """Rotor inlet tip speed U = pi N r / 30 [m/s] for a map speed (spec 01 §1.4)."""
    return thermo.blade_tip_speed(scales.rpm(speed), scales.radius_m)


def blade_speed_ratio(scales: TurbineScales, speed, expansion_ratio):
    """Blade-speed ratio U/C [-], spec (2.45), with C = spouting velocity at T_ref.

    Where C = 0 (expansion ratio <= 1) returns 0 for zero speed and +inf otherwise (never NaN).
    """
    u = tip_speed(scales, speed)
    c = thermo.spouting_velocity(expansion_ratio, scales.T_ref_K, scales.gas)
    pos = c > 0.0
    return jnp.where(pos, u / jnp.where(pos, c, 1.0), jnp.where(u > 0.0, jnp.inf, 0.0))


def zero_flow_ratio(scales: TurbineScales, speed, geometry):
    """beta_0(N) of spec (2.52) with the geometry factor ``geometry`` = 1 - (r_out / r_in)^2.

    ``beta_0 = (1 + omega^2 (r_in^2 - r_out^2) / (2 cp T_ref))^(k/(k-1))`` evaluated by
    :func:`jturbo.thermo.zero_flow_expansion_ratio` with r_out = r_in sqrt(1 - geometry); 1 at zero speed.
    ``geometry`` < 0 (r_out > r_in, not a radial inflow rotor) gives beta_0 < 1.
    """
    r_in = scales.radius_m
    r_out = r_in * jnp.sqrt(1.0 - geometry)
    return thermo.zero_flow_expansion_ratio(scales.rpm(speed), r_in, r_out, scales.T_ref_K, scales.gas)


def area_m2_per_unit(m: TurbineMap, scales: TurbineScales) -> float | None:
    """Factor from an effective area in map flow units to m^2, or ``None`` when the units are unknown.

    For a corrected mass flow m_corr = m sqrt(T/T_ref) / (p/p_ref) [kg/s] the orifice (2.48) reads
    ``m_corr = Cd Omega f p_ref / sqrt(R T_ref)``, so Omega [m^2] = (m_corr / (Cd f)) sqrt(R T_ref) / p_ref.
    """
    if m.meta.flow_column != "mass_flow_corr_kg_s" or not m.meta.has_reference:
        return None
    return float(np.sqrt(float(scales.gas.R) * scales.T_ref_K) / scales.p_ref_Pa)
