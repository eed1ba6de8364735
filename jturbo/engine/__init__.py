"""Predictive engine-cycle layer (spec 06): multi-zone diesel closed cycle and its sub-models, pure JAX.

Modules, one job each: :mod:`species` (NASA-7 thermo of the zone species), :mod:`equilibrium` (burned-gas
equilibrium, implicit-function gradients), :mod:`nox` (extended Zeldovich), :mod:`submodels` (injection,
spray, break-up, evaporation, turbulence, ignition, combustion time, wall heat, soot), :mod:`inputs`
(pytrees of the engine, calibration, operating point and injection pattern), :mod:`cycle` (the closed
cycle IVC -> EVO as one jit-compiled function).

Turbocharged operating point (issue 21): :mod:`cylinder` (cylinder interface, Wiebe closed-cycle kernel),
:mod:`wiebe_cylinder` (double-Wiebe diesel, Wiebe two-zone SI), :mod:`friction` (Chen-Flynn), :mod:`open_cycle`
(ideal open-valve cycle, spec §6.1), :mod:`air_path` (fitted compressor/turbine, intercooler, EGR, wastegate,
shaft), :mod:`newton` (damped Newton, implicit derivatives), :mod:`operating_point` (the steady state, vmapped),
:mod:`scaling` (automatic map scale factors), :mod:`family_study` (map-family sensitivity),
:mod:`multizone_cylinder` (the multi-zone cycle behind the cylinder interface).
"""
