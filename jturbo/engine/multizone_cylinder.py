"""The predictive multi-zone diesel cycle (issue 20, :mod:`jturbo.engine.cycle`) as a cylinder model of the
turbocharged operating point (issue 21 (c), spec 06 §6.1), pure JAX.

:class:`MultiZoneDiesel` maps the cylinder interface of :mod:`jturbo.engine.cylinder`,
``(engine, IVCState, Controls, speed) -> CylinderResult``, onto :func:`jturbo.engine.cycle.simulate_cycle`:

- operating point: speed, p_IVC, T_IVC, EGR rate and residual fraction of the IVC state, IVC/EVO of the
  :class:`~jturbo.engine.cylinder.EngineConfig`; the composition of the EGR and residual gas is the
  complete-combustion product at ``egr_lambda`` (a parameter, as in the cycle);
- injection: one pulse, commanded start ``controls.timing_deg`` [deg ATDC], volume
  ``controls.fuel_mg 1e-6 / rho_fuel`` [m^3] (``injector.fuel_density``);
- results: closed-cycle work and wall heat, injected fuel mass, its energy ``m_f LHV`` with the cycle's
  fuel LHV (n-dodecane, :data:`jturbo.engine.cycle.FUEL_LHV`), p/T/V at EVO, peak pressure, mean-gas peak
  temperature, burned-zone peak temperature (the largest temperature of the burned sub-zones over the cycle:
  the T_max of the thermal-load factor, spec 07 (3.6)), and the polytropic exponent of the simulated trace
  over the last :data:`~jturbo.engine.cylinder.EXPANSION_FIT_DEG` before EVO,
  ``n = ln(p(EVO - 20 deg)/p_EVO) / ln(V_EVO/V(EVO - 20 deg))`` (for the open-valve continuation).

Assumptions: the operating point's mass flows and the open-valve cycle use the engine's single working gas
(``EngineConfig.gamma``, ``R``); the closed cycle uses its NASA-7 species (the trapped mass it starts from,
``p V / (R_u N T)``, differs from ``p V / (R T)`` by the charge's molar-mass ratio, below 1 % for air + EGR).
The cycle is one ``lax.scan`` of fixed length, every event smooth (:mod:`jturbo.engine.cycle`), so the
steady state is differentiable through it by the implicit function theorem like the Wiebe models'.
Compile cost: the operating point traces the cycle's primal and its forward derivative; keep
``CycleConfig`` small (one pulse, 1 x 1 parcels, 1-2 deg steps) where many compilations matter (tests).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jturbo.engine.cycle import FUEL_LHV, simulate_cycle
from jturbo.engine.cylinder import EXPANSION_FIT_DEG, Controls, CylinderResult, EngineConfig, IVCState
from jturbo.engine.inputs import CalibrationConstants, CycleConfig, EngineSpec, InjectionPattern, Injector
from jturbo.engine.inputs import OperatingPoint as CycleOperatingPoint

#: the cycle configuration of the adapter unless one is given: one pulse, one parcel, 1 deg RK4 steps
DEFAULT_CONFIG = CycleConfig(n_pulses=1, n_axial=1, n_radial=1, step_deg=1.0)


class MultiZoneDiesel(NamedTuple):
    """Multi-zone diesel cylinder (module docstring): calibration constants, injector, the gas of the EGR and
    residual (complete-combustion products at ``egr_lambda``) and the static cycle configuration."""

    calibration: CalibrationConstants = CalibrationConstants()
    injector: Injector = Injector()
    egr_lambda: float = 1.5
    config: CycleConfig = DEFAULT_CONFIG

    fuel_in_charge = False

    def cycle_inputs(self, engine: EngineConfig, ivc: IVCState, controls: Controls, speed_rpm):
        """(EngineSpec, cycle OperatingPoint, InjectionPattern) of :func:`simulate_cycle` for this point."""
        spec = EngineSpec(engine.geometry, self.injector, engine.T_wall_K)
        op = CycleOperatingPoint(speed_rpm, ivc.p_Pa, ivc.T_K, ivc.egr_rate, ivc.residual_fraction, self.egr_lambda,
                                 engine.theta_ivc_deg, engine.theta_evo_deg)
        n = self.config.n_pulses
        volume = controls.fuel_mg * 1e-6 / self.injector.fuel_density
        inj = InjectionPattern(jnp.zeros(n).at[0].set(controls.timing_deg), jnp.zeros(n).at[0].set(volume),
                               jnp.zeros(n).at[0].set(1.0))
        return spec, op, inj

    def __call__(self, engine: EngineConfig, ivc: IVCState, controls: Controls, speed_rpm) -> CylinderResult:
        spec, op, inj = self.cycle_inputs(engine, ivc, controls, speed_rpm)
        r = simulate_cycle(spec, self.calibration, op, inj, self.config)
        n_steps = r.theta_deg.shape[0] - 1  # static; the grid step is (EVO - IVC) / n_steps
        k = max(1, int(round(EXPANSION_FIT_DEG * n_steps / (engine.theta_evo_deg - engine.theta_ivc_deg))))
        p, V = r.p_Pa, r.V_m3
        n_exp = jnp.log(p[-1 - k] / p[-1]) / jnp.log(V[-1] / V[-1 - k])
        P = self.config.n_parcels
        T_burned = jnp.max(r.T_zones_K[:, 1 + P:])
        m_f = r.fuel_injected_kg
        return CylinderResult(r.work_J, r.wall_heat_J, m_f, m_f * FUEL_LHV, p[-1], r.T_evo_K, V[-1], n_exp,
                              jnp.max(p), jnp.max(r.T_mean_K), T_burned)
