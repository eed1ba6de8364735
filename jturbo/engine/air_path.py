"""Air-path components of the turbocharged engine (issue 21): fitted compressor and turbine, intercooler,
HP EGR with cooler, wastegate orifice, VGT, shaft, after-treatment back pressure. Pure JAX functions.

Compressor and turbine take any fit of a registered family through its public result API only
(``fit.predict_pressure_ratio`` / ``predict_mass_flow`` / ``predict_efficiency``, traceable; ``fit.direction``,
``fit.scales.T_ref_K``, ``p_ref_Pa``, ``rpm_per_unit``, ``fit.vanes``), never the family's internals.

Corrected variables (spec 01 §1.2): ``N_corr = N / sqrt(T_in/T_ref)``, ``W_corr = W sqrt(T_in/T_ref) / (p_in/p_ref)``.
Map scaling (similarity, :class:`MapScaling`): a machine ``f`` times the map's size passes ``f^2`` times the
flow at ``1/f`` times the speed for the same pressure ratio and efficiency, so the engine side sees
``W_corr = flow x W_map`` at ``N_corr = speed x N_map`` (the two factors independent, as map scaling in
engine codes: ``flow`` [-], ``speed`` [-]); efficiency may be multiplied by ``efficiency``.

- compressor (spec 01 (1.10)-(1.11)): ``T_out = T_in (1 + (Pi^((k-1)/k) - 1)/eta_c)``, ``P_c = W cp (T_out - T_in)``;
  its residual is the map's relative mismatch: Model II ``Pi_map(N, W)/Pi - 1``, Model I ``W_map(N, Pi)/W - 1``.
- turbine (spec 01 (1.12)): ``W_t = W_corr(N_corr, beta, xi) (p_in/p_ref)/sqrt(T_in/T_ref)`` with
  ``beta = p_in/p_out`` (smoothly held >= 1 within ``BETA_EPS``), ``P_t = W_t cp eta_t T_in (1 - beta^(-(k-1)/k))``,
  ``T_out = T_in (1 - eta_t (1 - beta^(-(k-1)/k)))``; the VGT position xi goes to fits of several vane
  positions (``vgt_nozzle``-type), fixed-geometry fits ignore it.
- wastegate: an orifice in parallel to the turbine, spec (4.3) with the regularised flow function of
  :func:`jturbo.thermo.flow.orifice_mass_flow_regularized`: ``W_wg = Cd (opening A_max) p_in/sqrt(R T_in) Psi``.
- intercooler: ``T_ic = T_c - eps (T_c - T_coolant)``, ``dp = K W^2 / rho`` (rho at the intake pressure and
  the coolant temperature).
- HP EGR cooler: ``T_egr = T_e - eps_egr (T_e - T_coolant)``.
- after-treatment: ``p_turbine_out = p_amb + K_at W^2 / rho_out``.
- shaft: steady state ``eta_m P_t = P_c``.

Extrapolation flags (:meth:`FittedCompressor.outside`): the point is outside the measured map when its
map speed is below the lowest or above the highest speed line, or its flow (compressor) / expansion ratio
(turbine) lies outside the range the measured lines span at that speed (linear interpolation of the
lines' end points; beyond choke = above the largest flow).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jturbo import thermo
from jturbo.errors import JturboError
from jturbo.thermo.flow import orifice_mass_flow_regularized

#: efficiency is held in this band (a fitted family far outside its map can return nonsense)
ETA_MIN, ETA_MAX = 0.2, 0.95
#: width of the smooth hold beta >= 1 of the turbine expansion ratio (bias < 1e-12 for beta - 1 > 1e-3)
BETA_EPS = 1e-6
#: codes of :meth:`outside` (bit flags)
BELOW_SPEED, ABOVE_SPEED, BELOW_RANGE, ABOVE_RANGE = 1, 2, 4, 8


def outside_description(code: int, kind: str) -> str:
    """Human text of an extrapolation code ('' inside the map)."""
    what = "flow" if kind == "compressor" else "expansion ratio"
    beyond = "beyond choke" if kind == "compressor" else "above the measured expansion ratios"
    parts = []
    if code & BELOW_SPEED:
        parts.append("below the lowest speed line")
    if code & ABOVE_SPEED:
        parts.append("above the highest speed line")
    if code & BELOW_RANGE:
        parts.append(f"{what} below the measured range (surge side)" if kind == "compressor"
                     else f"{what} below the measured range")
    if code & ABOVE_RANGE:
        parts.append(beyond)
    return "; ".join(parts)


class MapScaling(NamedTuple):
    """Similarity scale factors of a map: engine-side corrected flow = ``flow`` x map flow, corrected speed =
    ``speed`` x map speed, efficiency x ``efficiency``."""

    flow: float = 1.0
    speed: float = 1.0
    efficiency: float = 1.0


def _line_ranges(m, x):
    """(line speeds, min x, max x) per speed line of map ``m`` (numpy)."""
    s = np.asarray(m.speed, float)
    sp, lo, hi = [], [], []
    for idx in m.lines():
        sp.append(s[idx][0])
        lo.append(np.min(x[idx]))
        hi.append(np.max(x[idx]))
    o = np.argsort(sp)
    return np.asarray(sp)[o], np.asarray(lo)[o], np.asarray(hi)[o]


def _outside(speed, x, ranges):
    sp, lo, hi = (jnp.asarray(a) for a in ranges)
    code = jnp.where(speed < sp[0] * (1 - 1e-9), BELOW_SPEED, 0) + jnp.where(speed > sp[-1] * (1 + 1e-9), ABOVE_SPEED, 0)
    xl, xh = jnp.interp(speed, sp, lo), jnp.interp(speed, sp, hi)
    return code + jnp.where(x < xl * (1 - 1e-9), BELOW_RANGE, 0) + jnp.where(x > xh * (1 + 1e-9), ABOVE_RANGE, 0)


class FittedCompressor:
    """A compressor fit (any family, Model I or II) with its map (for the measured range) and scaling."""

    def __init__(self, fit, m, scaling: MapScaling = MapScaling(), gas: thermo.Gas = thermo.AIR):
        if getattr(m, "kind", None) != "compressor":
            raise JturboError(f"the compressor map must be a compressor map, got a {getattr(m, 'kind', type(m).__name__)} "
                              "map (a turbine map given as compressor?)")
        if not hasattr(fit, "predict_pressure_ratio"):
            raise JturboError("the compressor fit is not a compressor fit (no predict_pressure_ratio): a turbine "
                              "fit given as compressor?")
        if not fit.has_efficiency:
            raise JturboError(f"the '{fit.family.name}' compressor fit has no efficiency model: the engine needs eta_c "
                              "(fit a map with an efficiency column)")
        if fit.direction not in ("I", "II"):
            raise JturboError(f"unknown compressor fit direction {fit.direction!r}")
        self.fit, self.map, self.scaling, self.gas = fit, m, scaling, gas
        self.direction = fit.direction
        s = fit.scales
        self.T_ref, self.p_ref, self.rpm_per_unit = float(s.T_ref_K), float(s.p_ref_Pa), float(s.rpm_per_unit)
        self.ranges = _line_ranges(m, np.asarray(m.mass_flow, float))
        self.name = fit.family.name

    def map_coordinates(self, W, p_in, T_in, N_rpm, scaling=None):
        """(map speed [map unit], map flow [map unit]) of the physical (W [kg/s], N [rpm]) at the inlet state."""
        sc = self.scaling if scaling is None else scaling
        th = T_in / self.T_ref
        n_map = N_rpm / jnp.sqrt(th) / self.rpm_per_unit / sc.speed
        w_map = W * jnp.sqrt(th) / (p_in / self.p_ref) / sc.flow
        return n_map, w_map

    def __call__(self, W, p_in, T_in, p_out, N_rpm, scaling=None):
        """(map residual, eta_c, T_out [K], P_c [W], extrapolation code) at flow W [kg/s]; ``scaling``
        (a :class:`MapScaling`, may hold traced values) overrides the stored one."""
        sc = self.scaling if scaling is None else scaling
        n_map, w_map = self.map_coordinates(W, p_in, T_in, N_rpm, sc)
        Pi = p_out / p_in
        if self.direction == "II":
            res = self.fit.predict_pressure_ratio(n_map, w_map) / Pi - 1.0
        else:
            res = self.fit.predict_mass_flow(n_map, Pi) / w_map - 1.0
        eta = jnp.clip(self.fit.predict_efficiency(n_map, w_map) * sc.efficiency, ETA_MIN, ETA_MAX)
        k = self.gas.k
        T_out = T_in * (1.0 + (Pi ** ((k - 1.0) / k) - 1.0) / eta)
        P = W * self.gas.cp * (T_out - T_in)
        return res, eta, T_out, P, _outside(n_map, w_map, self.ranges)

    def pressure_ratio(self, W, p_in, T_in, N_rpm, scaling=None):
        """Model II fits: the map's pressure ratio at (W, N); Model I: not available (None)."""
        n_map, w_map = self.map_coordinates(W, p_in, T_in, N_rpm, scaling)
        return self.fit.predict_pressure_ratio(n_map, w_map) if self.direction == "II" else None

    def mass_flow(self, Pi, p_in, T_in, N_rpm, scaling=None):
        """Model I fits: the physical flow [kg/s] at (Pi, N); Model II: None."""
        if self.direction != "I":
            return None
        sc = self.scaling if scaling is None else scaling
        th = T_in / self.T_ref
        n_map = N_rpm / jnp.sqrt(th) / self.rpm_per_unit / sc.speed
        return self.fit.predict_mass_flow(n_map, Pi) * sc.flow * (p_in / self.p_ref) / jnp.sqrt(th)


class FittedTurbine:
    """A turbine fit (any registered turbine family) with its map (for the measured range) and scaling."""

    def __init__(self, fit, m, scaling: MapScaling = MapScaling(), gas: thermo.Gas = thermo.EXHAUST):
        if getattr(m, "kind", None) != "turbine":
            raise JturboError(f"the turbine map must be a turbine map, got a {getattr(m, 'kind', type(m).__name__)} "
                              "map (a compressor map given as turbine?)")
        if not hasattr(fit, "vanes"):
            raise JturboError("the turbine fit is not a turbine fit (a compressor fit given as turbine?)")
        if not fit.has_efficiency:
            raise JturboError(f"the '{fit.family.name}' turbine fit has no efficiency model: the engine needs eta_t")
        self.fit, self.map, self.scaling, self.gas = fit, m, scaling, gas
        s = fit.scales
        self.T_ref, self.p_ref, self.rpm_per_unit = float(s.T_ref_K), float(s.p_ref_Pa), float(s.rpm_per_unit)
        self.vgt = int(np.size(fit.vanes)) > 1
        self.ranges = _line_ranges(m, np.asarray(m.ratio, float))
        self.name = fit.family.name

    def __call__(self, p_in, T_in, p_out, N_rpm, vane, scaling=None):
        """(W_t [kg/s], eta_t, T_out [K], P_t [W], extrapolation code); ``scaling`` overrides the stored one."""
        sc = self.scaling if scaling is None else scaling
        th = T_in / self.T_ref
        n_map = N_rpm / jnp.sqrt(th) / self.rpm_per_unit / sc.speed
        beta = 1.0 + 0.5 * ((p_in / p_out - 1.0) + jnp.sqrt((p_in / p_out - 1.0) ** 2 + BETA_EPS**2))
        v = vane if self.vgt else None
        w_corr = self.fit.predict_mass_flow(n_map, beta, v) * sc.flow
        W = w_corr * (p_in / self.p_ref) / jnp.sqrt(th)
        eta = jnp.clip(self.fit.predict_efficiency(n_map, beta, v) * sc.efficiency, ETA_MIN, ETA_MAX)
        k = self.gas.k
        dh_frac = 1.0 - beta ** (-(k - 1.0) / k)
        T_out = T_in * (1.0 - eta * dh_frac)
        P = W * self.gas.cp * eta * T_in * dh_frac
        return W, eta, T_out, P, _outside(n_map, beta, self.ranges)


class AirPath(NamedTuple):
    """Everything between the ambient and the cylinders except the turbomachines' maps.

    ambient p [Pa], T [K]; intercooler effectiveness [-], coolant T [K], pressure-loss coefficient
    K_ic [1/(kg m)] (dp = K W^2/rho); EGR-cooler effectiveness and coolant T; wastegate discharge
    coefficient and full area [m^2]; shaft mechanical efficiency [-]; after-treatment coefficient K_at.
    """

    p_amb_Pa: float = 1.0e5
    T_amb_K: float = 298.0
    ic_effectiveness: float = 0.85
    T_coolant_K: float = 308.0
    K_ic: float = 1.5e5
    egr_effectiveness: float = 0.8
    T_egr_coolant_K: float = 363.0
    wg_Cd: float = 0.8
    wg_area_m2: float = 5.0e-4
    eta_mech: float = 0.95
    K_at: float = 1.0e5

    def intercooler_temperature(self, T_in):
        """Charge-air cooler outlet temperature [K]."""
        return T_in - self.ic_effectiveness * (T_in - self.T_coolant_K)

    def intercooler_loss(self, W, p_out):
        """Charge-air cooler pressure loss [Pa] ``K_ic W^2 / rho``, rho at the cooler outlet pressure and the
        coolant temperature (so that the compressor outlet pressure is explicit in the intake pressure)."""
        return self.K_ic * W * W * thermo.AIR.R * self.T_coolant_K / p_out

    def egr_cooler(self, T_in):
        return T_in - self.egr_effectiveness * (T_in - self.T_egr_coolant_K)

    def wastegate(self, p_in, T_in, p_out, opening):
        """Wastegate mass flow [kg/s] (orifice (4.3), regularised)."""
        return orifice_mass_flow_regularized(p_in, T_in, p_out, self.wg_Cd, self.wg_area_m2 * opening, thermo.EXHAUST)

    def turbine_outlet_pressure(self, W, T_gas):
        """p after the turbine [Pa]: ambient plus the after-treatment loss K_at W^2 / rho, rho at ambient
        pressure and ``T_gas`` (the caller passes the turbine-inlet temperature, so the pressure is explicit)."""
        rho = self.p_amb_Pa / (thermo.EXHAUST.R * T_gas)
        return self.p_amb_Pa + self.K_at * W * W / rho
