"""Cycle inputs from files: an engine file (``quantity,unit,value`` rows, :func:`jturbo.io.traces.read_engine`)
and optionally an operating-point file of the same format, to the pytrees of :mod:`jturbo.engine.inputs`.

Quantities read (besides the geometry and ``engine_speed``, which the reader requires) and the documented
default each gets when the files do not hold it (listed in :attr:`CycleCase.defaults_used`):

=================================  ==========================================================================
quantity                           default / rule
=================================  ==========================================================================
fuel_mass_per_cycle_per_cylinder   none: required (or ``fuel_mg=``)
soi [deg]                          none when predicting (``soi_deg=``); estimated from the trace when calibrating
intake_pressure -> p_IVC           none when predicting (``p_ivc_bar=``); fitted when calibrating
initial_gas_temperature -> T_IVC   intake_temperature + intake_heating_temperature_rise (default rise 20 K);
                                   without an intake temperature 340 K
residual_gas_fraction              0.02
egr_rate                           0
ivc, evo [deg]                     -150, 125
wall_temperature                   450 K
injector_holes, hole_diameter,     8 holes, 0.16 mm, C_d 0.7, 1400 bar, 830 kg/m^3 (a heavy-duty
discharge_coefficient,             common-rail nozzle; :class:`jturbo.engine.inputs.Injector`)
rail_pressure, fuel_density
exhaust_pressure                   the intake pressure (net IMEP's ideal gas-exchange loop, :mod:`pumping`)
=================================  ==========================================================================

The fuel is injected as one pulse (volume = mass / fuel density). Everything is checked by
:func:`jturbo.engine.checks.check_inputs`.
"""

from __future__ import annotations

from typing import NamedTuple

from jturbo.engine.checks import CycleInputError, check_inputs
from jturbo.engine.inputs import EngineSpec, Injector, InjectionPattern, OperatingPoint
from jturbo.io.traces import read_engine

DEFAULT_T_IVC_K = 340.0
DEFAULT_INTAKE_HEATING_K = 20.0
DEFAULT_RESIDUAL = 0.02
DEFAULT_IVC_DEG = -150.0
DEFAULT_EVO_DEG = 125.0
DEFAULT_T_WALL_K = 450.0
#: nominal SOI [deg]: the start value when the file gives none (a calibration then estimates it)
NOMINAL_SOI_DEG = -10.0

_INJECTOR = (("injector_holes", "n_holes"), ("hole_diameter", "hole_diameter_m"),
             ("discharge_coefficient", "discharge_coefficient"), ("rail_pressure", "rail_pressure_Pa"),
             ("fuel_density", "fuel_density"))


class CycleCase(NamedTuple):
    """One operating point read from files: cycle inputs, the fuel mass [kg], the names of the quantities
    that took defaults, and whether SOI / p_IVC are start values (not in the files) for a calibration to estimate."""

    engine: EngineSpec
    op: OperatingPoint
    injection: InjectionPattern
    fuel_kg: float
    defaults_used: tuple
    soi_estimated: bool
    p_ivc_estimated: bool
    p_intake_Pa: float | None  # intake_pressure of the file (None: use p_IVC)
    p_exhaust_Pa: float | None  # exhaust_pressure of the file (None: defaults to the intake pressure)


def read_case(engine_path, op_path=None, *, speed_rpm=None, soi_deg=None, fuel_mg=None, egr=None, p_ivc_bar=None,
              T_ivc_K=None, calibrating: bool = False) -> CycleCase:
    """Read and check one operating point (module docstring); keyword values override the files.
    ``calibrating``: SOI and p_IVC may be missing (a calibration estimates them)."""
    geom, opf = read_engine(engine_path)
    src = str(engine_path)
    if op_path is not None:
        geom2, opf = read_engine(op_path)
        src = str(op_path)
        if geom2 != geom:
            raise CycleInputError(f"the geometry differs from the engine file's ({geom2} vs {geom})", path=src,
                                  column="bore/stroke/conrod_length/compression_ratio", expected="the same engine")
    defaults = []

    def get(name, field=None, default=None):
        v = getattr(opf, field) if field else opf.extra(name)
        if v is None and default is not None:
            defaults.append(name)
            return default
        return v

    speed = float(speed_rpm) if speed_rpm is not None else float(opf.speed_rpm)
    if fuel_mg is not None:
        fuel = float(fuel_mg) * 1e-6
    elif opf.fuel_mass_kg is not None:
        fuel = float(opf.fuel_mass_kg)
    else:
        raise CycleInputError("missing quantity fuel_mass_per_cycle_per_cylinder", path=src, column="quantity",
                              expected="a row 'fuel_mass_per_cycle_per_cylinder,mg,<value>' or --fuel MG")
    soi_file = opf.extra("soi")
    soi_estimated = soi_deg is None and soi_file is None
    if soi_estimated and not calibrating:
        raise CycleInputError("missing quantity soi (start of injection)", path=src, column="quantity",
                              expected="a row 'soi,deg,<value>', --soi DEG, or --calibrate TRACE to estimate it")
    soi = float(soi_deg) if soi_deg is not None else (NOMINAL_SOI_DEG if soi_estimated else float(soi_file))
    p_ivc_estimated = p_ivc_bar is None and opf.intake_pressure_Pa is None
    if p_ivc_estimated and not calibrating:
        raise CycleInputError("missing quantity intake_pressure (the pressure at IVC)", path=src, column="quantity",
                              expected="a row 'intake_pressure,bar,<value>', --p-ivc BAR, or --calibrate TRACE")
    p_ivc = float(p_ivc_bar) * 1e5 if p_ivc_bar is not None else (
        1e5 if p_ivc_estimated else float(opf.intake_pressure_Pa))
    if T_ivc_K is not None:
        T_ivc = float(T_ivc_K)
    elif opf.initial_temperature_K is not None:
        T_ivc = float(opf.initial_temperature_K)
    elif opf.intake_temperature_K is not None:
        T_ivc = float(opf.intake_temperature_K) + get("intake_heating_temperature_rise", default=DEFAULT_INTAKE_HEATING_K)
    else:
        defaults.append("initial_gas_temperature")
        T_ivc = DEFAULT_T_IVC_K
    egr_rate = float(egr) if egr is not None else float(get("egr_rate", default=0.0))
    op = OperatingPoint(speed_rpm=speed, p_ivc_Pa=p_ivc, T_ivc_K=T_ivc, egr_rate=egr_rate,
                        residual_fraction=float(get("residual_gas_fraction", default=DEFAULT_RESIDUAL)),
                        theta_ivc_deg=float(get("ivc", "ivc_deg", DEFAULT_IVC_DEG)),
                        theta_evo_deg=float(get("evo", "evo_deg", DEFAULT_EVO_DEG)))
    base = Injector()
    injector = Injector(**{f: float(get(q, default=getattr(base, f))) for q, f in _INJECTOR})
    engine = EngineSpec(geom, injector, float(get("wall_temperature", "wall_temperature_K", DEFAULT_T_WALL_K)))
    inj = InjectionPattern.make([(soi, fuel / injector.fuel_density)], n_pulses=1)
    check_inputs(engine, op, inj, path=src)
    p_exh = opf.extra("exhaust_pressure")
    if p_exh is None:
        defaults.append("exhaust_pressure")
    return CycleCase(engine, op, inj, fuel, tuple(defaults), soi_estimated, p_ivc_estimated, opf.intake_pressure_Pa,
                     p_exh)
