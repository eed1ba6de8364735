"""Wiebe-driven cylinder models (issue 21 (a), (b)): double-Wiebe diesel and Wiebe two-zone SI, pure JAX.

Both run the closed-cycle kernel :func:`jturbo.engine.cylinder.closed_cycle` with a burned fraction from
:mod:`jturbo.combustion.wiebe` (smooth onset, so the start of combustion is differentiable).

:class:`DieselDoubleWiebe` (b): injected fuel ``controls.fuel_mg``; premixed start
``theta_s = SOI + ignition_delay_deg`` (``controls.timing_deg`` = SOI [deg ATDC]); the diffusion stage
starts ``delay`` later; all other parameters of the :class:`~jturbo.combustion.wiebe.DoubleWiebe` fixed.

:class:`SIWiebeTwoZone` (a): premixed stoichiometric-type charge, fuel mass from the trapped fresh charge
``m_f = m_IVC (1 - x_r) (1 - EGR) / (1 + lambda AFR_st)``; single Wiebe whose parameters follow a linear
correlation of the operating variables (the form of the stepwise regressions of
``identification/wiebe_batch.py`` / :mod:`jturbo.combustion.stepwise`, spec 04):

    theta_s  = -spark + c_s0 + c_s . z,    duration = c_d0 + c_d . z,    n = c_n0 + c_n . z
    z = (spark advance [deg], dilution = EGR + x_r [-], (speed - 1500 rpm)/1000, (p_IVC - 1 bar)/1 bar)

(zero slopes = fixed Wiebe parameters). Its peak burned-zone temperature (two-zone split, see
:mod:`jturbo.engine.cylinder`) is the T_max of the thermal-load factor (spec 07 (3.6)). Defaults are
documented typical values of a heavy-duty CNG engine (burn duration ~45 deg, +60 deg per unit dilution;
ignition-to-start 8 deg), not fitted to data.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jturbo.combustion import geometry as geo
from jturbo.combustion.wiebe import A_DEFAULT, DoubleWiebe, SingleWiebe, burned_fraction
from jturbo.engine.cylinder import Controls, CylinderResult, EngineConfig, IVCState, closed_cycle


class DieselDoubleWiebe(NamedTuple):
    """Double-Wiebe diesel cylinder (module docstring). Angles in deg, ``wall_heat_scale`` multiplies
    the Woschni coefficient."""

    ignition_delay_deg: float = 4.0
    delay_deg: float = 4.0
    duration_p_deg: float = 12.0
    extra_deg: float = 48.0
    n_p: float = 2.0
    n_d: float = 1.3
    beta: float = 0.15
    a: float = A_DEFAULT
    wall_heat_scale: float = 1.0

    fuel_in_charge = False

    def fuel_kg(self, engine: EngineConfig, ivc: IVCState, controls: Controls):
        return controls.fuel_mg * 1e-6

    def wiebe(self, ivc: IVCState, controls: Controls, speed_rpm) -> DoubleWiebe:
        return DoubleWiebe(controls.timing_deg + self.ignition_delay_deg, self.delay_deg, self.duration_p_deg,
                           self.extra_deg, self.n_p, self.n_d, self.beta, self.a)

    def __call__(self, engine: EngineConfig, ivc: IVCState, controls: Controls, speed_rpm) -> CylinderResult:
        xb = burned_fraction(self.wiebe(ivc, controls, speed_rpm), jnp.asarray(engine.crank_grid()))
        return closed_cycle(engine, ivc, speed_rpm, self.fuel_kg(engine, ivc, controls), xb, False,
                            self.wall_heat_scale)


class SIWiebeTwoZone(NamedTuple):
    """Wiebe two-zone SI cylinder (module docstring): intercept and slopes (over z) of theta_s offset,
    duration and form exponent; ``controls.timing_deg`` is the spark advance [deg BTDC]."""

    theta_s_offset_deg: float = 8.0
    theta_s_slopes: tuple = (0.0, 0.0, 0.0, 0.0)
    duration_deg: float = 45.0
    duration_slopes: tuple = (0.0, 60.0, 5.0, 0.0)
    n: float = 2.0
    n_slopes: tuple = (0.0, 0.0, 0.0, 0.0)
    a: float = A_DEFAULT
    wall_heat_scale: float = 1.0

    fuel_in_charge = True

    def fuel_kg(self, engine: EngineConfig, ivc: IVCState, controls: Controls):
        m_ivc = ivc.p_Pa * geo.volume(engine.theta_ivc_deg, engine.geometry) / (engine.R * ivc.T_K)
        fresh = m_ivc * (1.0 - ivc.residual_fraction) * (1.0 - ivc.egr_rate)
        return fresh / (1.0 + controls.lambda_ * engine.afr_stoich)

    def _z(self, ivc: IVCState, controls: Controls, speed_rpm):
        return (controls.timing_deg, ivc.egr_rate + ivc.residual_fraction, (speed_rpm - 1500.0) / 1000.0,
                (ivc.p_Pa - 1e5) / 1e5)

    def wiebe(self, ivc: IVCState, controls: Controls, speed_rpm) -> SingleWiebe:
        z = self._z(ivc, controls, speed_rpm)
        dot = lambda c: sum(ci * zi for ci, zi in zip(c, z))  # noqa: E731
        return SingleWiebe(-controls.timing_deg + self.theta_s_offset_deg + dot(self.theta_s_slopes),
                           self.duration_deg + dot(self.duration_slopes), self.n + dot(self.n_slopes), self.a)

    def __call__(self, engine: EngineConfig, ivc: IVCState, controls: Controls, speed_rpm) -> CylinderResult:
        xb = burned_fraction(self.wiebe(ivc, controls, speed_rpm), jnp.asarray(engine.crank_grid()))
        return closed_cycle(engine, ivc, speed_rpm, self.fuel_kg(engine, ivc, controls), xb, True,
                            self.wall_heat_scale)
