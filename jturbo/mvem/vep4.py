"""The VEP4 configuration: LiU's 2.0 L turbocharged SI test-cell engine from its identified parameters.

Reads the bundled copies of the shared parameter files (``jturbo/data/vep4/``, see its PROVENANCE.md)
and assembles the published model structure (Eriksson 2007; the toolbox's ``VEP4Engine.py``) from
:mod:`jturbo.mvem` components::

    ambient -[air filter, incompressible]- air_filter -[compressor]- compressor
      -[intercooler, incompressible + cooling]- intercooler -[throttle]- intake_manifold
      -[engine]- exhaust_manifold -[turbine | wastegate]- turbine -[exhaust system]- ambient

with one turbo shaft (compressor + turbine) and the wastegate position as a first-order lag of its
command (0 closed ... 1 fully open). Inputs: throttle plate angle [deg], wastegate command [-], engine
speed [rpm], lambda [-] (fuel W_f = W_air / (lambda AFs)).

Configurations (:func:`config`):

- ``"vep4"`` — the published equations and numbers. Deviations, each because the published expression
  is dimensionally inconsistent or discontinuous (docs/mvem.md): mean piston speed ``S_p = s omega/pi``
  (the published ``omega*0.5/(2 pi s)`` has unit 1/(m s) and gives ~2000 N m of friction); the
  ignition map is clamped at its grid edges (published: 0 outside, a jump of up to 20 deg); the
  compressible restrictions use the project's C1-regularised flow function with delta = 1 - PI_lin
  instead of the published C0 linear region.
- ``"vep4_bounded"`` — the physically bounded variant: turbine efficiency from the blade-speed-ratio
  parabola (T.3) of the same file instead of the published fit (T.2), and the volumetric-efficiency
  polynomial evaluated only inside its identification range (``P_FIT_KPA``), the result in [0.05, 1].
- ``"vep4_fitted_maps"`` (:func:`with_fitted_maps`): compressor and/or turbine replaced by a
  ``jturbo.fit`` result.
"""

from __future__ import annotations

import csv
import functools
from dataclasses import replace
from importlib import resources
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jturbo.errors import InputValidationError
from jturbo.mvem.model import Lag, Link, Model, ModelError, Shaft, Volume
from jturbo.mvem.turbo import FittedCompressor, FittedTurbine

DATA_DIR = Path(str(resources.files("jturbo.data").joinpath("vep4")))
SCALAR_FILE = "scalar_parameters.csv"
VECTOR_FILE = "vector_parameters.csv"
IGN_MATRIX_FILE = "ignition_dtheta_matrix.csv"
IGN_GRID_FILE = "ignition_grids.csv"

#: intake-manifold pressure range [kPa] within which the volumetric-efficiency polynomial is used by the
#: bounded variant: the pressure range of the ignition map (21.6 ... 229 kPa), the only documented
#: operating range of the data set (the polynomial is 0.81 ... 1.02 there and exceeds 1 above ~220 kPa,
#: so the bounded variant also clips eta_vol to [0.05, 1]; docs/notes/mvem_vep4.md)
P_FIT_KPA = (25.0, 229.0)

VOLUMES = ("air_filter", "compressor", "intercooler", "intake_manifold", "exhaust_manifold", "turbine")
_VOLUME_KEYS = {"air_filter": "airFilter", "compressor": "Compressor", "intercooler": "interCooler",
                "intake_manifold": "intakeManifold", "exhaust_manifold": "exhaustManifold", "turbine": "Turbine"}

#: every scalar the configuration needs (file name of the quantity)
REQUIRED_SCALARS = (
    "ambient.p", "ambient.T", "fuel.q_lhv", "fuel.AFs", "gasProp.air.cp", "gasProp.air.R", "gasProp.exh.cp",
    "gasProp.exh.R", "airFilter.H", "airFilter.p_lin", "Compressor.D", "Compressor.massFlow.fit.k1",
    "Compressor.massFlow.fit.k2", "Compressor.map.pnom", "Compressor.map.Tnom",
    "Compressor.efficiency.fit.maxEfficiencyWcompCorr", "Compressor.efficiency.fit.maxEfficiencyPi_c",
    "Compressor.efficiency.fit.maxEfficiency", "Compressor.efficiency.fit.minEfficiency",
    "Compressor.efficiency.fit.Q_11", "Compressor.efficiency.fit.Q_12", "Compressor.efficiency.fit.Q_22",
    "Compressor.fix_gain", "interCooler.H", "interCooler.p_lin", "throttle.a_0", "throttle.a_1", "throttle.a_2",
    "throttle.PI_lin", "geometry.bore", "geometry.stroke", "geometry.V_d", "geometry.r_c", "geometry.n_r",
    "Ignition.eta_ign.c2", "Ignition.eta_ign.c3", "air2cylinder.fuelEvapPar", "torque.bmep.fit.C_tq1",
    "torque.bmep.fit.C_tq2", "torque.etaOtto", "torque.eta_ig_ch", "torque.Pi_bl", "torque.aux_dev_fric",
    "exhMan.eManDiam", "exhMan.eManLen", "exhMan.nrOfParallelPipes", "exhMan.h_tot", "exhTemp.zeroFlowTemp",
    "exhTemp.tempChangeWithFlow", "Turbo.damp_tc", "Turbo.inertia_tc", "Turbo.omega_init", "Turbo.omega_max",
    "Turbo.omega_min", "Turbine.D", "Turbine.massFlow.fit.k1", "Turbine.massFlow.fit.k2",
    "Turbine.efficiency.fit.maxEfficiency", "Turbine.efficiency.fit.maxEfficiencyBSR",
    "Turbine.efficiency.fit.minEfficiency", "exhaustSystem.H", "exhaustSystem.p_lin", "Wastegate.Amax",
    "Wastegate.Cd", "Wastegate.tau_wg", "Wastegate.PI_lin",
) + tuple(f"controlVolumes.{_VOLUME_KEYS[v]}.{q}" for v in VOLUMES for q in ("V", "p_init", "T_init"))

#: every vector (name, length)
REQUIRED_VECTORS = (("interCooler.temperature.fit", 3), ("air2cylinder.eta_vol_curve", 5),
                    ("Turbine.efficiency.fit.a_omega", 7), ("Turbine.efficiency.fit.b_omega", 7),
                    ("Turbine.efficiency.fit.omega_breakpoints", 7))


def _read_rows(path: Path, columns: tuple[str, ...]):
    if not path.is_file():
        raise InputValidationError("parameter file not found", path=str(path))
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in columns if c not in (reader.fieldnames or [])]
        if missing:
            raise InputValidationError(f"missing column(s) {', '.join(missing)}", path=str(path), line=1,
                                       expected="header " + ",".join(columns))
        rows = []
        for i, row in enumerate(reader):
            rows.append((i + 2, row))
        return rows


def _number(text, path, line, column):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputValidationError(f"not a number: {text!r}", path=str(path), line=line, column=column) from None
    if not np.isfinite(v):
        raise InputValidationError(f"not a finite number: {text!r}", path=str(path), line=line, column=column)
    return v


def read_parameter_files(folder: Path | str = DATA_DIR) -> dict:
    """``{"scalars": {name: value}, "vectors": {name: np.ndarray}, "ign_grid", "ign_speed_rps", "ign_p_kPa"}``.

    Every quantity of :data:`REQUIRED_SCALARS` / :data:`REQUIRED_VECTORS` must be present; a missing or
    non-numeric one raises :class:`~jturbo.errors.InputValidationError` naming the file and line.
    """
    folder = Path(folder)
    sp = folder / SCALAR_FILE
    scalars = {row["parameter"]: _number(row["value"], sp, line, "value")
               for line, row in _read_rows(sp, ("parameter", "value"))}
    for name in REQUIRED_SCALARS:
        if name not in scalars:
            raise InputValidationError(f"parameter '{name}' is missing", path=str(sp),
                                       expected="one row per quantity of the VEP4 model")
    vp = folder / VECTOR_FILE
    vec: dict[str, dict[int, float]] = {}
    for line, row in _read_rows(vp, ("parameter", "index", "value")):
        idx = int(_number(row["index"], vp, line, "index"))
        vec.setdefault(row["parameter"], {})[idx] = _number(row["value"], vp, line, "value")
    vectors = {}
    for name, n in REQUIRED_VECTORS:
        got = vec.get(name, {})
        if sorted(got) != list(range(n)):
            raise InputValidationError(f"vector parameter '{name}' needs indices 0..{n - 1}, has {sorted(got)}",
                                       path=str(vp))
        vectors[name] = np.array([got[i] for i in range(n)])
    for name, got in vec.items():
        vectors.setdefault(name, np.array([got[i] for i in sorted(got)]))
    gp = folder / IGN_GRID_FILE
    grows = _read_rows(gp, ("index", "NGrid", "pimGrid"))
    ng = np.array([_number(r["NGrid"], gp, ln, "NGrid") for ln, r in grows])
    pg = np.array([_number(r["pimGrid"], gp, ln, "pimGrid") for ln, r in grows])
    mp = folder / IGN_MATRIX_FILE
    cols = tuple(f"c{j}" for j in range(pg.size))
    mrows = _read_rows(mp, ("line_index",) + cols)
    grid = np.array([[_number(r[c], mp, ln, c) for c in cols] for ln, r in mrows])
    if grid.shape != (ng.size, pg.size):
        raise InputValidationError(f"ignition matrix is {grid.shape[0]} x {grid.shape[1]}", path=str(mp),
                                   expected=f"{ng.size} x {pg.size} (NGrid x pimGrid of {IGN_GRID_FILE})")
    return {"scalars": scalars, "vectors": vectors, "ign_grid": grid, "ign_speed_rps": ng, "ign_p_kPa": pg}


def build_params(raw: dict) -> dict:
    """The MVEM parameter pytree of the VEP4 configuration (units: docs/mvem.md parameter table)."""
    s, v = raw["scalars"], raw["vectors"]
    volumes = {name: s[f"controlVolumes.{_VOLUME_KEYS[name]}.V"] for name in VOLUMES}
    for name, V in volumes.items():
        if V <= 0:
            raise ModelError(f"control volume '{name}' has volume {V} m^3 (expected > 0)")
    comp = {"D": s["Compressor.D"], "K1": s["Compressor.massFlow.fit.k1"], "K2": s["Compressor.massFlow.fit.k2"],
            "fix_gain": s["Compressor.fix_gain"], "eta_max": s["Compressor.efficiency.fit.maxEfficiency"],
            "eta_min": s["Compressor.efficiency.fit.minEfficiency"],
            "W_opt": s["Compressor.efficiency.fit.maxEfficiencyWcompCorr"],
            "Pi_opt": s["Compressor.efficiency.fit.maxEfficiencyPi_c"], "Q11": s["Compressor.efficiency.fit.Q_11"],
            "Q12": s["Compressor.efficiency.fit.Q_12"], "Q22": s["Compressor.efficiency.fit.Q_22"],
            "T_std": s["Compressor.map.Tnom"], "p_std": s["Compressor.map.pnom"]}
    turb = {"k1": s["Turbine.massFlow.fit.k1"], "k2": s["Turbine.massFlow.fit.k2"],
            "omega_bp": jnp.asarray(v["Turbine.efficiency.fit.omega_breakpoints"]),
            "a_omega": jnp.asarray(v["Turbine.efficiency.fit.a_omega"]),
            "b_omega": jnp.asarray(v["Turbine.efficiency.fit.b_omega"]),
            "D": s["Turbine.D"], "eta_max": s["Turbine.efficiency.fit.maxEfficiency"],
            "bsr_opt": s["Turbine.efficiency.fit.maxEfficiencyBSR"], "eta_min": s["Turbine.efficiency.fit.minEfficiency"]}
    ic = v["interCooler.temperature.fit"]
    engine = {"V_d": s["geometry.V_d"], "r_c": s["geometry.r_c"], "n_r": s["geometry.n_r"], "AFs": s["fuel.AFs"],
              "q_lhv": s["fuel.q_lhv"], "eta_ig": s["torque.etaOtto"] * s["torque.eta_ig_ch"],
              "c_ign2": s["Ignition.eta_ign.c2"], "c_ign3": s["Ignition.eta_ign.c3"],
              "c_evap": s["air2cylinder.fuelEvapPar"],
              "stroke": s["geometry.stroke"], "bore": s["geometry.bore"], "Pi_bl": s["torque.Pi_bl"],
              "xi_aux": s["torque.aux_dev_fric"], "C_tq1": s["torque.bmep.fit.C_tq1"],
              "C_tq2": s["torque.bmep.fit.C_tq2"], "T0": s["exhTemp.zeroFlowTemp"],
              "K_t": s["exhTemp.tempChangeWithFlow"], "h_tot": s["exhMan.h_tot"],
              "A_em": float(np.pi * s["exhMan.eManDiam"] * s["exhMan.eManLen"]),
              "n_pipes": s["exhMan.nrOfParallelPipes"], "eta_vol_poly": jnp.asarray(v["air2cylinder.eta_vol_curve"]),
              "p_fit_lo_kPa": P_FIT_KPA[0], "p_fit_hi_kPa": P_FIT_KPA[1],
              "ign_grid": jnp.asarray(raw["ign_grid"]), "ign_speed_rps": jnp.asarray(raw["ign_speed_rps"]),
              "ign_p_kPa": jnp.asarray(raw["ign_p_kPa"])}
    links = {
        "air_filter": {"H": s["airFilter.H"], "p_lin": s["airFilter.p_lin"]},
        "compressor": comp,
        "intercooler": {"H": s["interCooler.H"], "p_lin": s["interCooler.p_lin"], "c1": ic[0], "c2": ic[1],
                        "c3": ic[2]},
        "throttle": {"a0": s["throttle.a_0"], "a1": s["throttle.a_1"], "a2": s["throttle.a_2"],
                     "delta": 1.0 - s["throttle.PI_lin"]},
        "engine": engine,
        "turbine": turb,
        "wastegate": {"Amax": s["Wastegate.Amax"], "Cd": s["Wastegate.Cd"], "delta": 1.0 - s["Wastegate.PI_lin"]},
        "exhaust_system": {"H": s["exhaustSystem.H"], "p_lin": s["exhaustSystem.p_lin"]},
    }
    return {
        "gas": {"air": {"R": s["gasProp.air.R"], "cp": s["gasProp.air.cp"]},
                "exhaust": {"R": s["gasProp.exh.R"], "cp": s["gasProp.exh.cp"]}},
        "boundaries": {"ambient": {"p": s["ambient.p"], "T": s["ambient.T"]}},
        "volumes": volumes,
        "links": links,
        "shafts": {"turbo": {"J": s["Turbo.inertia_tc"], "xi": s["Turbo.damp_tc"]}},
        "lags": {"wastegate": {"tau": s["Wastegate.tau_wg"]}},
    }


OUTPUTS = (("p_af_Pa", ("volume", "air_filter", "p")), ("p_c_Pa", ("volume", "compressor", "p")),
           ("p_ic_Pa", ("volume", "intercooler", "p")), ("p_im_Pa", ("volume", "intake_manifold", "p")),
           ("p_em_Pa", ("volume", "exhaust_manifold", "p")), ("p_t_Pa", ("volume", "turbine", "p")),
           ("T_im_K", ("volume", "intake_manifold", "T")), ("T_em_K", ("volume", "exhaust_manifold", "T")),
           ("omega_tc_rad_s", ("shaft", "turbo", None)), ("wastegate_position", ("lag", "wastegate", None)),
           ("W_air_kg_s", ("link", "engine", "W_air")), ("W_throttle_kg_s", ("link", "throttle", "W")),
           ("W_c_kg_s", ("link", "compressor", "W")), ("W_t_kg_s", ("link", "turbine", "W")),
           ("W_wg_kg_s", ("link", "wastegate", "W")), ("torque_Nm", ("link", "engine", "torque")),
           ("eta_c", ("link", "compressor", "eta")), ("eta_t", ("link", "turbine", "eta")),
           ("eta_vol", ("link", "engine", "eta_vol")), ("Pi_c", ("link", "compressor", "Pi")))


def _model(name: str, bounded: bool) -> Model:
    eff = (("efficiency", "bounded" if bounded else "published"),)
    links = (
        Link("air_filter", "incompressible", "ambient", "air_filter"),
        Link("compressor", "compressor", "air_filter", "compressor", (("shaft", "turbo"),)),
        Link("intercooler", "intercooler", "compressor", "intercooler"),
        Link("throttle", "throttle", "intercooler", "intake_manifold"),
        Link("engine", "engine", "intake_manifold", "exhaust_manifold",
             (("eta_vol", "bounded" if bounded else "published"),)),
        Link("turbine", "turbine", "exhaust_manifold", "turbine", (("shaft", "turbo"),) + eff),
        Link("wastegate", "wastegate", "exhaust_manifold", "turbine", (("actuator", "wastegate"),)),
        Link("exhaust_system", "incompressible", "turbine", "ambient", (("gas", "exhaust"),)),
    )
    vols = tuple(Volume(n, "exhaust" if n in ("exhaust_manifold", "turbine") else "air") for n in VOLUMES)
    return Model(name, vols, links, ("ambient",), (Shaft("turbo", "compressor", "turbine"),),
                 (Lag("wastegate", "wastegate"),), outputs=OUTPUTS)


@functools.lru_cache(maxsize=128)
def _raw(folder: str):
    return read_parameter_files(folder)


def config(name: str = "vep4", folder: Path | str = DATA_DIR):
    """``(model, params, limits)`` of a named configuration (``"vep4"`` or ``"vep4_bounded"``).

    ``limits`` holds the turbo speed limits ``{"omega_min", "omega_max"}`` [rad/s] and the initial
    state quantities of the file (``y_init``).
    """
    if name not in ("vep4", "vep4_bounded"):
        raise ModelError(f"unknown MVEM configuration '{name}' (expected 'vep4', 'vep4_bounded', or a "
                         "fitted-map variant from jturbo.mvem.vep4.with_fitted_maps)")
    raw = _raw(str(folder))
    model = _model(name, bounded=name == "vep4_bounded")
    params = build_params(raw)
    s = raw["scalars"]
    p0 = [s[f"controlVolumes.{_VOLUME_KEYS[n]}.p_init"] for n in VOLUMES]
    T0 = [s[f"controlVolumes.{_VOLUME_KEYS[n]}.T_init"] for n in VOLUMES]
    y_init = model.pack(p0, T0, [s["Turbo.omega_init"]], [0.0])
    limits = {"omega_min": s["Turbo.omega_min"], "omega_max": s["Turbo.omega_max"], "y_init": y_init}
    return model, params, limits


def with_fitted_maps(model: Model, compressor_fit=None, turbine_fit=None, name: str = "vep4_fitted_maps") -> Model:
    """The model with its compressor and/or turbine replaced by ``jturbo.fit`` results (Model I compressor
    fit with efficiency; turbine fit with efficiency)."""
    links, turbo = [], []
    for lk in model.links:
        if lk.kind == "compressor" and compressor_fit is not None:
            lk = replace(lk, options=tuple((k, v) for k, v in lk.options if k != "model") + (("model", "fitted"),))
            turbo.append((lk.name, FittedCompressor.from_fit(compressor_fit)))
        if lk.kind == "turbine" and turbine_fit is not None:
            lk = replace(lk, options=tuple((k, v) for k, v in lk.options if k != "model") + (("model", "fitted"),))
            turbo.append((lk.name, FittedTurbine.from_fit(turbine_fit)))
        links.append(lk)
    return replace(model, name=name, links=tuple(links), turbo_models=tuple(turbo))


def inputs(throttle_deg, wastegate, speed_rpm, lam=1.0):
    """Input vector in the model's order (throttle_deg, wastegate, speed_rpm, lambda)."""
    return jnp.stack(jnp.broadcast_arrays(*(jnp.asarray(x, float) for x in (throttle_deg, wastegate, speed_rpm, lam))),
                     axis=-1)
