"""STUDY.toml: what a calibration study names (engine, maps, families, cases, controls, constraints).

A study file (``tomllib`` syntax; the built-in ``bsfc_min`` is :data:`BSFC_MIN`)::

    study = "bsfc_min"                 # the study kind: the CNG engine model of jturbo.studies.cng
    [engine]                           # optional: geometry etc. (jturbo.studies.cng.CNGEngineSpec fields)
    bore_m = 0.115
    [maps]
    compressor = "maps/compressor.csv" # paths relative to the study file
    turbine = "maps/turbine.csv"
    compressor_scaling = [1.0, 1.0]    # map scale factors (flow, speed); default [1, 1]
    turbine_scaling = [0.8, 1.8]
    [families]                         # default canova / canova_turbine
    compressor = "canova"
    turbine = "canova_turbine"
    [tlf]                              # optional: alpha = .., beta = .. instead of the fit (3.6)
    [base]                             # base calibration defaults of every case
    spark_deg = 10.0
    egr = 0.0
    lambda = 1.0
    [[cases]]                          # one operating point per table
    name = "1500rpm_600Nm"
    speed_rpm = 1500
    torque_Nm = 600                    # the base wastegate opening is found for this torque
    # spark_deg / egr / lambda: override [base]
    [solver]                           # optional: tol (scaled KKT), max_iter, starts (multistart fractions)
    tol = 1e-7
    max_iter = 60
    starts = [[0.25, 0.6, 0.25], [0.75, 0.3, 0.1]]  # extra starts: per optimised control, a fraction of its range
    [objective] / [controls.NAME] / [[constraints]]  # jturbo.optimize.calibration (module docstring)

:func:`load_study` validates everything that needs no model evaluation (types, names, paths, bounds,
output names against :data:`jturbo.studies.cng.OUTPUTS`) and raises
:class:`~jturbo.optimize.errors.StudySpecError` naming the file and the key; nothing is compiled before.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from jturbo.optimize.errors import StudySpecError
from jturbo.studies.cng import CONTROLS, OUTPUTS, CNGEngineSpec

KINDS = ("bsfc_min",)
_TOP = {"study", "engine", "maps", "families", "tlf", "base", "cases", "solver", "objective", "controls",
        "constraints", "description"}
_MAPS = {"compressor", "turbine", "compressor_scaling", "turbine_scaling"}
_CASE = {"name", "speed_rpm", "torque_Nm", "spark_deg", "egr", "lambda"}
_BASE = {"spark_deg", "egr", "lambda"}
_SOLVER = {"tol", "max_iter", "starts"}


def repository_data() -> Path:
    """The repository's ``data/`` folder (the built-in studies' maps live there)."""
    import jturbo

    return Path(jturbo.__file__).resolve().parents[1] / "data"


#: the built-in study 2 (spec 07 (3.7)): BSFC-min of the Cursor 8 CNG engine with |dBT| <= 1 % and
#: TLF/TLF_ref <= 0.85, the five cases of the thesis; base: spark 10 deg BTDC (retarded, knock-safe),
#: no EGR, stoichiometric, throttle open, the wastegate set for the torque. Map paths: the repository's data/.
#: Wastegate area 1.2e-3 m^2 (twice the engine_point tests'). The model has no throttle: the lowest torque
#: is that of the engine with the wastegate fully open (about naturally aspirated, ~634 N m at 1500 rpm,
#: spark 10 deg, no EGR), so the base of the 600 N m case carries 15 % EGR to get below it.
BSFC_MIN: dict = {
    "study": "bsfc_min",
    "description": "BSFC-min of the IVECO Cursor 8 CNG engine (spec 07 (3.7)): |dBT| <= 1 %, TLF/TLF_ref <= 0.85",
    "engine": {"wastegate_area_m2": 1.2e-3},
    "maps": {"compressor": "maps/canonical/gt35v_compressor.csv",
             "turbine": "maps/canonical/turbotools_fixed_turbine.csv",
             "compressor_scaling": [1.0, 1.0], "turbine_scaling": [0.8, 1.8]},
    "families": {"compressor": "canova", "turbine": "canova_turbine"},
    "base": {"spark_deg": 10.0, "egr": 0.0, "lambda": 1.0},
    "cases": [
        {"name": "1500rpm_600Nm", "speed_rpm": 1500.0, "torque_Nm": 600.0, "egr": 0.15},
        {"name": "1500rpm_800Nm", "speed_rpm": 1500.0, "torque_Nm": 800.0},
        {"name": "1500rpm_1100Nm", "speed_rpm": 1500.0, "torque_Nm": 1100.0},
        {"name": "1700rpm_1100Nm", "speed_rpm": 1700.0, "torque_Nm": 1100.0},
        {"name": "2000rpm_900Nm", "speed_rpm": 2000.0, "torque_Nm": 900.0},
    ],
    "solver": {"tol": 1e-7, "max_iter": 60, "starts": [[0.5, 0.5, 0.25], [0.9, 0.2, 0.05]]},
    "objective": {"output": "bsfc_g_kWh", "sense": "min"},
    "controls": {
        "spark_deg": {"lower": 0.0, "upper": 45.0},
        "egr": {"lower": 0.0, "upper": 0.35},
        "wastegate": {"lower": 0.0, "upper": 1.0},
    },
    "constraints": [
        {"name": "brake_torque", "output": "torque_Nm", "type": "band", "ref": "base", "tol": 0.01, "relative": True},
        {"name": "thermal_load", "output": "tlf", "type": "<=", "limit": 0.85, "relative": True},
    ],
}
BUILTIN = {"bsfc_min": BSFC_MIN}


@dataclass(frozen=True)
class StudySpec:
    kind: str
    name: str
    description: str
    engine: CNGEngineSpec
    compressor_map: Path
    turbine_map: Path
    compressor_scaling: tuple[float, float]
    turbine_scaling: tuple[float, float]
    compressor_family: str
    turbine_family: str
    tlf: dict | None  #: {"alpha", "beta"} given, or None: fitted (3.6)
    cases: list[dict]  #: name, speed_rpm, torque_Nm, spark_deg, egr, lambda
    tol: float
    max_iter: int
    starts: list[list[float]]
    optimisation: dict  #: objective / controls / constraints for jturbo.optimize.calibration_problem
    path: Path | None
    source: dict  #: the spec as read

    def resolved_source(self) -> dict:
        """The spec as read, with the map paths made absolute (a copy that loads from anywhere)."""
        out = copy.deepcopy(self.source)
        out.setdefault("maps", {})
        out["maps"]["compressor"] = str(self.compressor_map.resolve())
        out["maps"]["turbine"] = str(self.turbine_map.resolve())
        return out


def _err(msg, path, column=None, expected=None):
    return StudySpecError(msg, path=path, column=column, expected=expected)


def _num(v, where, path, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise _err(f"{v!r} is not a finite number", path, where, "a finite number")
    if positive and v <= 0:
        raise _err(f"{v!r} is not positive", path, where, "a positive number")
    return float(v)


def _tab(v, where, path, allowed=None) -> Mapping:
    if not isinstance(v, Mapping):
        raise _err(f"expected a table, got {type(v).__name__}", path, where)
    if allowed is not None:
        extra = sorted(set(v) - set(allowed))
        if extra:
            raise _err(f"unknown key '{extra[0]}'", path, f"{where}.{extra[0]}" if where else extra[0],
                       "one of " + ", ".join(sorted(allowed)))
    return v


def load_study(source: str | Path | Mapping, *, data_root: Path | None = None) -> StudySpec:
    """A validated :class:`StudySpec` from a STUDY.toml path, a built-in name (:data:`BUILTIN`) or a dict.

    Relative map paths: against the study file's folder; for a built-in or a dict, against ``data_root``
    (default :func:`repository_data`)."""
    path = None
    if isinstance(source, Mapping):
        raw, base_dir = copy.deepcopy(dict(source)), Path(data_root or repository_data())
    elif isinstance(source, str) and source in BUILTIN:
        raw, base_dir = copy.deepcopy(BUILTIN[source]), Path(data_root or repository_data())
    else:
        path = Path(source)
        try:
            with open(path, "rb") as fh:
                raw = tomllib.load(fh)
        except FileNotFoundError:
            raise _err("no such study file", path, expected="a STUDY.toml file or a built-in study: "
                       + ", ".join(BUILTIN)) from None
        except tomllib.TOMLDecodeError as e:
            raise _err(f"not valid TOML: {e}", path) from None
        base_dir = path.resolve().parent
    _tab(raw, "", path, _TOP)
    kind = raw.get("study")
    if kind not in KINDS:
        raise _err(f"study = {kind!r}", path, "study", "one of " + ", ".join(repr(k) for k in KINDS)
                   + " (the diesel NO-min study is not built)")
    # engine
    eng_tab = _tab(raw.get("engine", {}), "engine", path, {f.name for f in fields(CNGEngineSpec)})
    eng_kw = {}
    for k, v in eng_tab.items():
        eng_kw[k] = _num(v, f"engine.{k}", path, positive=k not in ("theta_ivc_deg", "theta_evo_deg"))
    if "n_cylinders" in eng_kw:
        if eng_kw["n_cylinders"] != int(eng_kw["n_cylinders"]):
            raise _err(f"{eng_kw['n_cylinders']}", path, "engine.n_cylinders", "a whole number")
        eng_kw["n_cylinders"] = int(eng_kw["n_cylinders"])
    engine = CNGEngineSpec(**eng_kw)
    # maps
    maps = _tab(raw.get("maps", {}), "maps", path, _MAPS)
    paths = {}
    for k in ("compressor", "turbine"):
        if k not in maps or not isinstance(maps[k], str):
            raise _err("missing map file", path, f"maps.{k}", "a path (relative to the study file)")
        p = Path(maps[k])
        p = p if p.is_absolute() else base_dir / p
        if not p.is_file():
            raise _err(f"no such map file: {p}", path, f"maps.{k}", "an existing map file")
        paths[k] = p
    scal = {}
    for k in ("compressor_scaling", "turbine_scaling"):
        v = maps.get(k, [1.0, 1.0])
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            raise _err(f"{v!r}", path, f"maps.{k}", "[flow, speed] (two positive numbers)")
        scal[k] = tuple(_num(x, f"maps.{k}", path, positive=True) for x in v)
    fam = _tab(raw.get("families", {}), "families", path, {"compressor", "turbine"})
    from jturbo.compressor.registry import REGISTRY as creg
    from jturbo.turbine.registry import REGISTRY as treg

    families = {"compressor": fam.get("compressor", "canova"), "turbine": fam.get("turbine", "canova_turbine")}
    for k, reg in (("compressor", creg), ("turbine", treg)):
        names = tuple(reg.family_names())
        if families[k] not in names:
            raise _err(f"unknown {k} family {families[k]!r}", path, f"families.{k}", "one of " + ", ".join(names))
    # tlf
    tlf_tab = _tab(raw.get("tlf", {}), "tlf", path, {"alpha", "beta"})
    if tlf_tab and set(tlf_tab) != {"alpha", "beta"}:
        raise _err("give both alpha and beta, or neither (then they are fitted, spec 07 (3.6))", path, "tlf")
    tlf = {k: _num(v, f"tlf.{k}", path) for k, v in tlf_tab.items()} or None
    # cases
    base = dict(BSFC_MIN["base"])
    base.update({k: _num(v, f"base.{k}", path) for k, v in _tab(raw.get("base", {}), "base", path, _BASE).items()})
    raw_cases = raw.get("cases")
    if not isinstance(raw_cases, list) or not raw_cases:
        raise _err("no cases", path, "cases", "an array of tables [[cases]] with speed_rpm and torque_Nm")
    cases, seen = [], set()
    for i, c in enumerate(raw_cases):
        where = f"cases[{i}]"
        c = _tab(c, where, path, _CASE)
        for k in ("speed_rpm", "torque_Nm"):
            if k not in c:
                raise _err(f"missing '{k}'", path, f"{where}.{k}", "a positive number")
        case = {"name": str(c.get("name", f"case{i}")),
                "speed_rpm": _num(c["speed_rpm"], f"{where}.speed_rpm", path, positive=True),
                "torque_Nm": _num(c["torque_Nm"], f"{where}.torque_Nm", path, positive=True)}
        for k in _BASE:
            case[k] = _num(c[k], f"{where}.{k}", path) if k in c else base[k]
        if case["name"] in seen:
            raise _err(f"duplicate case name '{case['name']}'", path, f"{where}.name", "unique names")
        seen.add(case["name"])
        cases.append(case)
    opt = {k: raw[k] for k in ("objective", "controls", "constraints") if k in raw}
    check_optimisation(opt, path)
    # solver
    sol = _tab(raw.get("solver", {}), "solver", path, _SOLVER)
    tol = _num(sol.get("tol", 1e-7), "solver.tol", path, positive=True)
    max_iter = sol.get("max_iter", 60)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise _err(f"{max_iter!r}", path, "solver.max_iter", "a positive integer")
    controls_tab = raw.get("controls", {})
    n_opt = len(controls_tab) if isinstance(controls_tab, Mapping) else 0
    starts = sol.get("starts", [])
    if not isinstance(starts, list):
        raise _err(f"{starts!r}", path, "solver.starts", "an array of arrays of fractions")
    for j, s in enumerate(starts):
        if not isinstance(s, list) or len(s) != n_opt:
            raise _err(f"{s!r}", path, f"solver.starts[{j}]", f"{n_opt} fractions (one per optimised control)")
        for x in s:
            if not 0.0 <= _num(x, f"solver.starts[{j}]", path) <= 1.0:
                raise _err(f"{x!r}", path, f"solver.starts[{j}]", "fractions in [0, 1] of each control's range")
    return StudySpec(kind, path.stem if path else str(source if isinstance(source, str) else kind),
                     str(raw.get("description", "")), engine, paths["compressor"], paths["turbine"],
                     scal["compressor_scaling"], scal["turbine_scaling"], families["compressor"], families["turbine"],
                     tlf, cases, tol, int(max_iter), [[float(x) for x in s] for s in starts], opt, path, raw)


def check_optimisation(opt: Mapping, path) -> None:
    """Validate objective/controls/constraints against the CNG model's controls and outputs (no model
    evaluation: traced with zero outputs)."""
    import jax.numpy as jnp

    from jturbo.optimize import calibration_problem

    def shape_model(c, p):
        z = sum(c[n] for n in CONTROLS) * 0.0
        return {k: z for k in OUTPUTS}

    calibration_problem(opt, shape_model, CONTROLS, jnp.zeros(3), path=path)


def dumps_toml(spec: Mapping) -> str:
    """A study dict as TOML text (the subset of TOML the studies use: tables, arrays of tables, numbers,
    strings, booleans, arrays of numbers)."""
    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        raise TypeError(f"cannot write {type(v).__name__} as TOML")

    lines, tables = [], []
    for k, v in spec.items():
        if isinstance(v, Mapping) or (isinstance(v, list) and v and isinstance(v[0], Mapping)):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {val(v)}")
    for k, v in tables:
        if isinstance(v, list):
            for item in v:
                lines += ["", f"[[{k}]]"] + [f"{a} = {val(b)}" for a, b in item.items()]
        elif any(isinstance(x, Mapping) for x in v.values()):
            for sub, item in v.items():
                lines += ["", f"[{k}.{sub}]"] + [f"{a} = {val(b)}" for a, b in item.items()]
        else:
            lines += ["", f"[{k}]"] + [f"{a} = {val(b)}" for a, b in v.items()]
    return "\n".join(lines) + "\n"
