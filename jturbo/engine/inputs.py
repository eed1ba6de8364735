"""Inputs of the engine cycle as pytrees (spec 06 §6.1-6.3): engine, calibration, operating point, injection.

All are NamedTuples of floats or arrays: a single operating point and a stacked batch (leaves with a leading
batch axis, for ``jax.vmap``) use the same function. :class:`CycleConfig` holds the static (hashable)
sizes and options, so one compiled program serves every injection pattern up to ``n_pulses`` pulses.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jturbo.traces import EngineGeometry


class Injector(NamedTuple):
    """Common-rail injector: holes, hole diameter [m], discharge coefficient C_d, rail pressure [Pa], liquid
    fuel density [kg/m^3] and temperature [K]. Defaults: a heavy-duty 8-hole nozzle (documented defaults,
    not measured)."""

    n_holes: float = 8.0
    hole_diameter_m: float = 0.16e-3
    discharge_coefficient: float = 0.7
    rail_pressure_Pa: float = 1.4e8
    fuel_density: float = 830.0
    T_fuel_K: float = 340.0


class EngineSpec(NamedTuple):
    """Geometry (:class:`jturbo.traces.EngineGeometry`), injector and wall temperature [K]."""

    geometry: EngineGeometry
    injector: Injector = Injector()
    T_wall_K: float = 450.0


class CalibrationConstants(NamedTuple):
    """Calibration constants (spec 06 §6.3).

    C1 injection start delay [s] (2.3); C2 injection-duration factor (2.4); C_a entrainment factor (2.8);
    beta_k, l_I_m turbulence at IVC (2.13)-(2.14); A_id ignition scale (2.15) [ms atm^1.02]; C4 turbulent
    time (2.20); A_f [1/s], A_o [1/s] soot (2.28)-(2.29); C_r radiation factor (2.23);
    heat_transfer_scale (multiplies the convective coefficient); k1_scale (Zeldovich k1+, 2.25);
    T_drop_K droplet temperature (2.10); C_mix mixing between the unburned sub-zones of the parcels at
    the rate C_mix eps/k (not in the seed; 0 = off, the seed's model; :mod:`jturbo.engine.cycle`).
    """

    C1: float = 3.0e-4
    C2: float = 1.0
    C_a: float = 1.0
    beta_k: float = 1.0
    l_I_m: float = 0.01
    A_id: float = 3.45
    C4: float = 0.142
    A_f: float = 150.0
    A_o: float = 100.0
    C_r: float = 0.05
    heat_transfer_scale: float = 1.0
    k1_scale: float = 1.0
    T_drop_K: float = 550.0
    C_mix: float = 0.0


class OperatingPoint(NamedTuple):
    """Speed [rpm], state at IVC (p [Pa], T [K]), EGR mass fraction of the charge, residual mass fraction,
    air excess ratio of the recirculated/residual gas (its composition: complete-combustion products of the
    fuel at that lambda), IVC and EVO angles [deg from firing TDC]."""

    speed_rpm: float
    p_ivc_Pa: float
    T_ivc_K: float
    egr_rate: float = 0.0
    residual_fraction: float = 0.02
    egr_lambda: float = 1.5
    theta_ivc_deg: float = -150.0
    theta_evo_deg: float = 125.0


class InjectionPattern(NamedTuple):
    """Up to ``n_pulses`` pulses (pilot/main/post): commanded start [deg], injected volume [m^3] and an
    activity mask (1 = pulse present, 0 = absent) per pulse; arrays of shape (n_pulses,)."""

    soi_deg: jnp.ndarray
    volume_m3: jnp.ndarray
    active: jnp.ndarray

    @staticmethod
    def make(pulses, n_pulses: int = 3) -> "InjectionPattern":
        """From a list of (soi_deg, volume_m3) pairs (at most ``n_pulses``), padded with inactive pulses."""
        if len(pulses) > n_pulses:
            raise ValueError(f"at most {n_pulses} injection pulses, got {len(pulses)}")
        soi = [float(s) for s, _ in pulses] + [0.0] * (n_pulses - len(pulses))
        vol = [float(v) for _, v in pulses] + [0.0] * (n_pulses - len(pulses))
        act = [1.0] * len(pulses) + [0.0] * (n_pulses - len(pulses))
        return InjectionPattern(jnp.asarray(soi), jnp.asarray(vol), jnp.asarray(act))


class CycleConfig(NamedTuple):
    """Static options (hashable): pulses, axial x radial parcels per pulse, crank-angle step [deg],
    wall-heat correlation ("woschni" or "hohenberg"), frozen-cp temperature (None = NASA properties),
    combustion on/off (False gives the motored cycle even with fuel)."""

    n_pulses: int = 3
    n_axial: int = 2
    n_radial: int = 2
    step_deg: float = 0.5
    heat_transfer: str = "woschni"
    frozen_T: float | None = None
    combustion: bool = True

    @property
    def n_parcels(self) -> int:
        return self.n_pulses * self.n_axial * self.n_radial
