"""Checks of the cycle inputs before a run (issue 20, acceptance 8): a bad value raises
:class:`CycleInputError` naming the quantity (and the file, when it came from one) and what was expected,
instead of a cycle that runs into NaN.
"""

from __future__ import annotations

import numpy as np

from jturbo.engine import submodels as sm
from jturbo.engine.inputs import CalibrationConstants, EngineSpec, InjectionPattern, OperatingPoint
from jturbo.errors import InputValidationError


class CycleInputError(InputValidationError):
    """An input of the engine cycle is out of its domain (speed, EGR, injection timing, a missing quantity)."""


def _positive(name, value, path):
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise CycleInputError(f"{name} is {v:g}", path=path, column=name, expected="a positive, finite value")


def check_inputs(engine: EngineSpec, op: OperatingPoint, inj: InjectionPattern,
                 calib: CalibrationConstants = CalibrationConstants(), *, path: str | None = None) -> None:
    """Raise :class:`CycleInputError` unless: speed, p_IVC, T_IVC, wall temperature and the injector
    quantities are positive; 0 <= EGR < 1 and 0 <= residual fraction, EGR + residual < 1; IVC < EVO;
    every active pulse has a non-negative volume and starts (commanded start + hydraulic delay (2.3))
    after IVC and ends (+ duration (2.4) at the compression-end pressure) before EVO."""
    _positive("engine_speed [rpm]", op.speed_rpm, path)
    _positive("p_ivc [Pa]", op.p_ivc_Pa, path)
    _positive("T_ivc [K]", op.T_ivc_K, path)
    _positive("wall_temperature [K]", engine.T_wall_K, path)
    for name in ("n_holes", "hole_diameter_m", "discharge_coefficient", "rail_pressure_Pa", "fuel_density"):
        _positive(f"injector {name}", getattr(engine.injector, name), path)
    egr, xr = float(op.egr_rate), float(op.residual_fraction)
    if not (np.isfinite(egr) and 0.0 <= egr < 1.0):
        raise CycleInputError(f"EGR rate is {egr:g}", path=path, column="egr_rate",
                              expected="a mass fraction 0 <= EGR < 1")
    if not (np.isfinite(xr) and 0.0 <= xr and egr + xr < 1.0):
        raise CycleInputError(f"residual fraction {xr:g} with EGR {egr:g}", path=path, column="residual_gas_fraction",
                              expected="0 <= residual fraction and EGR + residual < 1")
    ivc, evo = float(op.theta_ivc_deg), float(op.theta_evo_deg)
    if not (np.isfinite(ivc) and np.isfinite(evo) and -360.0 < ivc < 0.0 < evo < 360.0):
        raise CycleInputError(f"IVC {ivc:g} deg, EVO {evo:g} deg", path=path, column="ivc/evo",
                              expected="-360 < IVC < 0 < EVO < 360 deg (0 = firing TDC)")
    soi = np.ravel(np.asarray(inj.soi_deg, float))
    vol = np.ravel(np.asarray(inj.volume_m3, float))
    act = np.ravel(np.asarray(inj.active, float)) > 0
    ij, g = engine.injector, engine.geometry
    p_nom = float(op.p_ivc_Pa) * float(g.compression_ratio) ** 1.35
    for k in np.flatnonzero(act):
        if not (np.isfinite(vol[k]) and vol[k] >= 0.0):
            raise CycleInputError(f"injected volume of pulse {k + 1} is {vol[k]:g} m^3", path=path,
                                  column="fuel", expected="a non-negative volume")
        start = float(sm.start_of_injection_deg(soi[k], op.speed_rpm, calib.C1))
        dur = float(sm.injection_duration_s(vol[k], ij.n_holes, ij.hole_diameter_m, ij.discharge_coefficient,
                                            ij.rail_pressure_Pa, p_nom, ij.fuel_density, calib.C2)) * 6.0 * float(op.speed_rpm)
        if not (np.isfinite(start) and ivc < start and start + dur < evo):
            raise CycleInputError(
                f"injection pulse {k + 1} (command {soi[k]:g} deg, actual start {start:.1f} deg, duration "
                f"{dur:.1f} deg) lies outside the closed cycle", path=path, column="soi",
                expected=f"start after IVC ({ivc:g} deg) and end before EVO ({evo:g} deg)")
