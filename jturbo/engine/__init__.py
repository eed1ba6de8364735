"""Predictive engine-cycle layer (spec 06): multi-zone diesel closed cycle and its sub-models, pure JAX.

Modules, one job each: :mod:`species` (NASA-7 thermo of the zone species), :mod:`equilibrium` (burned-gas
equilibrium, implicit-function gradients), :mod:`nox` (extended Zeldovich), :mod:`submodels` (injection,
spray, break-up, evaporation, turbulence, ignition, combustion time, wall heat, soot), :mod:`inputs`
(pytrees of the engine, calibration, operating point and injection pattern), :mod:`cycle` (the closed
cycle IVC -> EVO as one jit-compiled function).
"""
