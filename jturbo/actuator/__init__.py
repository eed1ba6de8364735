"""Vacuum wastegate actuator: model, identification, compensator and boost control (spec 05, thesis ch. 4).

Modules (one job each):

- :mod:`~jturbo.actuator.orifice` — compressible orifice flow (4.1)-(4.4), regularised near Pi = 1
- :mod:`~jturbo.actuator.wastegate` — the actuator ODE (valve, chamber, tank, pump relay, mechanics,
  optional Dahl friction), diffrax integration, statics
- :mod:`~jturbo.actuator.reference` — documented reference parameters and the SYNTHETIC experiment generator
- :mod:`~jturbo.actuator.identify` — joint identification through the ODE solution, covariance, hysteresis test
- :mod:`~jturbo.actuator.control` — compensator (4.12), inverse model, FOPDT (4.13), lambda-tuned PID
  (4.14)-(4.15), gain schedule
- :mod:`~jturbo.actuator.boost_plant` — simple first-order turbo/intake model
- :mod:`~jturbo.actuator.closed_loop` — compensator experiment, schedule design, 80 Hz closed loop
- :mod:`~jturbo.actuator.plot` — figures in the style of the thesis
"""

from jturbo import _config  # noqa: F401
from jturbo.actuator.wastegate import (
    BASE_PARAMS,
    DAHL_PARAMS,
    PARAM_UNITS,
    ActuatorConstants,
    SolverOptions,
    simulate,
    static_state,
)

__all__ = ["ActuatorConstants", "SolverOptions", "simulate", "static_state", "PARAM_UNITS", "BASE_PARAMS",
           "DAHL_PARAMS"]
