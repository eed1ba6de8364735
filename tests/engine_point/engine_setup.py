"""Shared engines, fits and compiled operating-point models of the engine_point tests (one per process).

HD diesel: the ``hd_diesel_6cyl_1500rpm`` geometry (engine file of the repository's data/engine), GT35V compressor
(``canova``, Model II) unscaled and the TurboTools fixed turbine (``canova_turbine``) with turbine scale
factors flow 0.8, speed 1.8 (chosen so the 1500 rpm point of the data set reaches its 1.73 bar intake
pressure inside the turbine map). Cylinder: gamma 1.32 and wall-heat scale 1.5, chosen so the model's net
IMEP at the data set's point is close to the trace's (16.4 bar); Chen-Flynn A set from the data set's own
friction, FMEP = IMEP_net(trace) - BMEP(brake power) (:func:`diesel_friction`). Everything else: defaults.

SI: IVECO Cursor 8 CNG geometry of thesis Table 3.1 (6 cyl, 115 x 125 mm, CR 11; conrod 0.22 m and the
valve events assumed), stoichiometric natural gas, the same turbomachines, a wastegate.

Compile sharing (suite time): every solve is padded to ``BATCH`` points and the scale factors are arguments of
the compiled solve, so one program per model serves every test of the process; programs with the same
engine, cylinder, maps, air path and friction are the same XLA program, so the CLI's SI model
(test_cli_engine), the identical-families study (test_family_study) and the notebook's HD diesel
(test_notebook_engine, a separate kernel) load the ones compiled here from JAX's persistent cache.
"""

from __future__ import annotations

import functools

import numpy as np

import fit_cache as fc
import jturbo
from jturbo.combustion.heat_release import imep
from jturbo.engine.air_path import AirPath, FittedCompressor, FittedTurbine, MapScaling
from jturbo.engine.cylinder import EngineConfig, engine_config
from jturbo.engine.friction import ChenFlynn
from jturbo.engine.operating_point import OperatingPointModel
from jturbo.engine.wiebe_cylinder import DieselDoubleWiebe, SIWiebeTwoZone
from jturbo.io.traces import read_engine, read_trace
from jturbo.traces import EngineGeometry
from testpaths import ENGINE

HD = ENGINE / "hd_diesel_6cyl_1500rpm"
TURBINE_SCALING = MapScaling(flow=0.8, speed=1.8)
COMPRESSOR_SCALING = MapScaling(flow=1.0, speed=1.0)
DIESEL_CYLINDER = DieselDoubleWiebe(wall_heat_scale=1.5)
GRID_SPEEDS = np.linspace(1000.0, 1900.0, 10)
GRID_LOADS = np.linspace(0.2, 1.1, 10)
#: every batch is padded to this size, so one compiled program per model serves all tests
BATCH = 100


@functools.lru_cache(maxsize=None)
def fits():
    return fc.bundled_map("compressor"), fc.bundled_map("turbine"), \
        jturbo.fit(fc.bundled_map("compressor"), family="canova"), \
        jturbo.fit(fc.bundled_map("turbine"), family="canova_turbine")


@functools.lru_cache(maxsize=None)
def hd_engine():
    """(EngineConfig, OperatingPoint) of the data set."""
    g, op = read_engine(HD / "engine.csv")
    return engine_config(g, op, gamma=1.32), op


@functools.lru_cache(maxsize=None)
def diesel_friction() -> ChenFlynn:
    """Chen-Flynn with A chosen so that FMEP at the data set's point equals IMEP_net(trace) - BMEP."""
    e, op = hd_engine()
    tr = read_trace(HD / "pressure_trace.csv", engine=HD / "engine.csv")
    imep_net = imep(np.asarray(tr.crank_angle_deg), np.asarray(tr.pressure_Pa), tr.geometry).net_Pa
    bmep = op.extra("brake_power") * 4 * np.pi / (op.speed_rpm * np.pi / 30) / (e.displacement_m3 * e.n_cylinders)
    d = ChenFlynn()
    p_max = float(np.max(tr.pressure_Pa))
    v_p = 2 * e.geometry.stroke_m * op.speed_rpm / 60
    return d._replace(A_Pa=float(imep_net - bmep - d.B * p_max - d.C_Pa_s_m * v_p))


@functools.lru_cache(maxsize=None)
def diesel_model() -> OperatingPointModel:
    mc, mt, fcomp, fturb = fits()
    e, _ = hd_engine()
    return OperatingPointModel(e, DIESEL_CYLINDER, FittedCompressor(fcomp, mc, COMPRESSOR_SCALING),
                               FittedTurbine(fturb, mt, TURBINE_SCALING), AirPath(wg_area_m2=3e-4),
                               friction=diesel_friction())


CURSOR8 = EngineConfig(EngineGeometry(0.115, 0.125, 0.22, 11.0), 6, theta_ivc_deg=-150.0, theta_evo_deg=130.0,
                       gamma=1.30, lhv_J_kg=47.0e6, afr_stoich=17.2)


@functools.lru_cache(maxsize=None)
def si_model() -> OperatingPointModel:
    mc, mt, fcomp, fturb = fits()
    return OperatingPointModel(CURSOR8, SIWiebeTwoZone(), FittedCompressor(fcomp, mc, COMPRESSOR_SCALING),
                               FittedTurbine(fturb, mt, TURBINE_SCALING), AirPath(wg_area_m2=6e-4))


#: synthetic VGT (jturbo.turbine.synthetic, SYNTHETIC data) fitted with vgt_nozzle, scaled to the HD diesel
VGT_SCALING = MapScaling(flow=2.0, speed=0.5)


@functools.lru_cache(maxsize=None)
def vgt_diesel_model() -> OperatingPointModel:
    from jturbo.turbine.synthetic import synthetic_vgt_map

    mc, _, fcomp, _ = fits()
    vm = synthetic_vgt_map()[0]
    fv = jturbo.fit(vm, family="vgt_nozzle")
    e, _ = hd_engine()
    return OperatingPointModel(e, DIESEL_CYLINDER, FittedCompressor(fcomp, mc, COMPRESSOR_SCALING),
                               FittedTurbine(fv, vm, VGT_SCALING), AirPath(), friction=diesel_friction())
