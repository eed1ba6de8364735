"""``jturbo engine ENGINE.csv --compressor MAP --turbine MAP [--cylinder diesel|si] [--family-c NAME]
[--family-t NAME] [--speed RPM[,RPM...]] [--fuel MG[,MG...] | --torque NM[,NM...]] [--wastegate X[,X...]]
[--scale-c FLOW,SPEED] [--scale-t FLOW,SPEED] --out DIR [--json]``: steady operating points of a turbocharged
diesel or spark-ignition engine (issue 21, spec 06 §6.1).

The engine file (:func:`jturbo.io.traces.read_engine`) gives the geometry, ``n_cylinders``, IVC/EVO and the
fuel LHV. ``--cylinder diesel`` (default): the double-Wiebe diesel of :mod:`jturbo.engine.wiebe_cylinder`,
load = fuel per cylinder and cycle (``--fuel``, default the file's ``fuel_mass_per_cycle_per_cylinder``) or
brake torque (``--torque``: the fuel is found from a vmapped fuel sweep). ``--cylinder si``: the Wiebe
two-zone SI cylinder (premixed, ``--lambda``, spark advance ``--spark``; gamma 1.30, LHV the file's else
47 MJ/kg, stoichiometric AFR the file's ``stoichiometric_air_fuel_ratio`` else 17.2, natural gas), load =
wastegate opening (``--wastegate`` list, default closed) or brake torque (``--torque``: the opening is found
from a vmapped sweep of openings 0...1; a torque the sweep does not reach is a flagged point); it reports the
thermal-load factor ``tlf`` and the burned-zone peak temperature. Chen-Flynn friction (defaults).

Map scaling: ``--scale-c``/``--scale-t`` FLOW,SPEED are used as given; otherwise
:func:`jturbo.engine.scaling.auto_scaling` sizes both maps to the engine and, when the engine file gives an
``intake_pressure`` (and, for a diesel, its fuel), :func:`jturbo.engine.scaling.match_intake_pressure`
sets the turbine flow factor so that the file's point reaches that intake pressure; the factors used and how
they were chosen are reported (``scaling`` in the JSON and result.json).

``--json`` prints one object ``{"points": [...], "scaling": {...}, "families": {...}, "cylinder": ...}``,
one point object with ``speed_rpm``, ``load`` (as given: fuel mg, torque Nm or wastegate opening),
``load_kind``, ``converged``, ``reason``, ``boost_bar``, ``p_exhaust_bar``, ``turbo_rpm``, ``air_flow_kg_s``,
``torque_Nm``, ``bsfc_g_kWh``, ``T_turbine_in_K``, ``T_turbine_out_K``, ``compressor_extrapolated``,
``turbine_extrapolated``, ``compressor_where``, ``turbine_where``, ``max_balance_residual``, ``fuel_mg``,
``wastegate``, ``tlf``, ``T_burned_max_K`` (null values where not converged).

``--out DIR`` receives ``result.json``, ``points.csv``, ``compressor_map.png`` (map points, the family's
speed lines including extrapolated ones below the map, the operating points) and ``turbine_map.png``, through
:mod:`jturbo.io.output_folder` (complete or nothing). Every solve is padded to a multiple of
:data:`PAD` points, so grids of up to that size share one compiled program. Exit code 0; 1 if a point did
not converge (results are still written); 2 for bad input.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jturbo.cli._common import add_result_folder_arguments, progress
from jturbo.errors import JturboError

EXIT_NOT_CONVERGED = 1
POINT_KEYS = ("speed_rpm", "load", "load_kind", "converged", "reason", "boost_bar", "p_exhaust_bar", "turbo_rpm",
              "air_flow_kg_s", "torque_Nm", "bsfc_g_kWh", "T_turbine_in_K", "T_turbine_out_K",
              "compressor_extrapolated", "turbine_extrapolated", "compressor_where", "turbine_where",
              "max_balance_residual", "fuel_mg", "wastegate", "tlf", "T_burned_max_K")
#: fuel sweep for --torque, as fractions of the engine file's fuel mass (or of 100 mg without one)
TORQUE_SWEEP = np.linspace(0.1, 1.6, 16)
#: wastegate openings swept for --torque with --cylinder si
WASTEGATE_SWEEP = np.linspace(0.0, 1.0, 16)
#: every solve is padded to a multiple of this many points (one compiled program for grids up to this size)
PAD = 100
#: SI working gas and natural-gas fuel unless the engine file says otherwise
SI_GAMMA, SI_LHV_J_KG, SI_AFR_STOICH = 1.30, 47.0e6, 17.2


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "engine", help="steady operating points of a turbocharged engine with fitted maps",
        description="Solve the steady operating point(s) of a turbocharged diesel or SI engine (cylinder, "
                    "open-valve cycle, fitted compressor and turbine, shaft balance). Exit 0, 1 if a point did "
                    "not converge, 2 for bad input.")
    p.add_argument("engine", nargs="?", metavar="ENGINE.csv", help="engine file (quantity,unit,value rows)")
    p.add_argument("--compressor", metavar="MAP", help="compressor map file, required")
    p.add_argument("--turbine", metavar="MAP", help="turbine map file, required")
    p.add_argument("--cylinder", choices=("diesel", "si"), default="diesel",
                   help="cylinder model: double-Wiebe diesel (default) or Wiebe two-zone SI (premixed, wastegate)")
    p.add_argument("--family-c", default="canova", metavar="NAME", help="compressor family (default canova)")
    p.add_argument("--family-t", default="canova_turbine", metavar="NAME",
                   help="turbine family (default canova_turbine)")
    p.add_argument("--speed", metavar="RPM[,RPM...]", help="engine speeds (default: the engine file's)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--fuel", metavar="MG[,MG...]",
                   help="diesel: fuel per cylinder and cycle [mg] (default: the file's)")
    g.add_argument("--torque", metavar="NM[,NM...]",
                   help="brake torques [N m] (diesel: the fuel is found; SI: the wastegate opening is found)")
    p.add_argument("--timing", type=float, default=-8.0, help="diesel: start of injection [deg ATDC] (default -8)")
    p.add_argument("--spark", type=float, default=20.0, help="SI: spark advance [deg BTDC] (default 20)")
    p.add_argument("--lambda", dest="lambda_", type=float, default=1.0,
                   help="SI: air excess ratio of the premixed charge (default 1, stoichiometric)")
    p.add_argument("--egr", type=float, default=0.0, help="EGR mass fraction of the charge (default 0)")
    p.add_argument("--vgt", type=float, default=1.0, help="VGT position for a VGT turbine fit (default 1)")
    p.add_argument("--wastegate", default="0", metavar="X[,X...]",
                   help="wastegate opening 0..1 (default 0, closed); SI: a list is the load of a grid")
    p.add_argument("--wastegate-area", type=float, default=None, metavar="M2",
                   help="full wastegate area [m^2] (default 5e-4)")
    p.add_argument("--scale-c", metavar="FLOW,SPEED", help="compressor map scale factors (default: automatic)")
    p.add_argument("--scale-t", metavar="FLOW,SPEED", help="turbine map scale factors (default: automatic)")
    add_result_folder_arguments(p, "result.json, points.csv and figures")
    p.set_defaults(handler=run)


def _floats(text, what, positive=True):
    try:
        v = [float(x) for x in str(text).split(",") if x.strip() != ""]
    except ValueError:
        raise JturboError(f"{what}: expected comma-separated numbers, got {text!r}") from None
    if not v:
        raise JturboError(f"{what}: no numbers in {text!r}")
    if positive and any(not (x > 0 and np.isfinite(x)) for x in v):
        raise JturboError(f"{what}: every value must be positive, got {text!r}")
    return np.asarray(v)


def _scaling(text, what):
    from jturbo.engine.air_path import MapScaling

    if text is None:
        return None
    v = _floats(text, what)
    if v.size != 2:
        raise JturboError(f"{what}: expected FLOW,SPEED (two numbers), got {text!r}")
    return MapScaling(float(v[0]), float(v[1]))




def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    for value, what in ((args.engine, "ENGINE.csv"), (args.compressor, "--compressor MAP"),
                        (args.turbine, "--turbine MAP"), (args.out, "--out DIR")):
        if not value:
            raise JturboError(f"engine: {what} is required")
    from jturbo.cli._common import command_line
    from jturbo.io.output_folder import output_folder

    with output_folder(Path(args.out), force=args.force, inputs=[args.engine, args.compressor, args.turbine],
                       command=command_line()) as tmp:
        obj = _solve(args, tmp)
    if args.json:
        print(json.dumps(obj))
    else:
        for p in obj["points"]:
            state = "ok" if p["converged"] else f"NOT CONVERGED: {p['reason']}"
            print(f"{p['speed_rpm']:7.0f} rpm  {p['load_kind']} {p['load']:8.2f}  boost {p['boost_bar']} bar  "
                  f"torque {p['torque_Nm']} N m  BSFC {p['bsfc_g_kWh']} g/kWh  {state}")
        print(f"scaling: {obj['scaling']}; results in {args.out}")
    return 0 if all(p["converged"] for p in obj["points"]) else EXIT_NOT_CONVERGED


def _padded(n: int) -> int:
    return PAD * max(1, int(np.ceil(n / PAD)))


def _engine(args, geometry, op):
    from jturbo.engine.cylinder import engine_config

    if args.cylinder == "diesel":
        return engine_config(geometry, op, path=args.engine)
    kw = {"gamma": SI_GAMMA, "afr_stoich": float(op.extra("stoichiometric_air_fuel_ratio", SI_AFR_STOICH))}
    if op.fuel_lhv_J_kg is None:
        kw["lhv_J_kg"] = SI_LHV_J_KG
    return engine_config(geometry, op, path=args.engine, **kw)


def _loads(args, op, si: bool):
    """(loads, load kind) of the command line (module docstring)."""
    if args.torque:
        return _floats(args.torque, "--torque"), "torque_Nm"
    if si:
        if args.fuel:
            raise JturboError("--fuel does not apply to --cylinder si: the fuel follows from the premixed charge "
                              "(--lambda); give --torque or --wastegate")
        return _wastegates(args.wastegate), "wastegate"
    if args.fuel:
        return _floats(args.fuel, "--fuel"), "fuel_mg"
    if op.fuel_mass_kg is None:
        raise JturboError(f"{args.engine}: no fuel_mass_per_cycle_per_cylinder in the engine file: give "
                          "--fuel or --torque")
    return np.asarray([op.fuel_mass_kg * 1e6]), "fuel_mg"


def _wastegates(text):
    v = _floats(text, "--wastegate", positive=False)
    if np.any(~np.isfinite(v)) or np.any((v < 0.0) | (v > 1.0)):
        raise JturboError(f"--wastegate must lie in [0.0, 1.0], got {text}")
    return v


def _find_load(model, controls, speeds, sweep, S, L, pad):
    """For --torque: per point the sweep value (fuel or wastegate opening) giving torque L at speed S, from one
    vmapped solve of the sweep at every speed (linear interpolation in the converged part); (values, unreachable,
    torque range per point)."""
    Ss = np.repeat(speeds, sweep.size)
    r0 = model.solve(controls(np.tile(sweep, speeds.size)), Ss, pad_to=_padded(Ss.size))
    tq = r0.values["torque_Nm"].reshape(speeds.size, sweep.size)
    value, unreachable, span = np.empty(S.size), np.zeros(S.size, bool), []
    for k, (s, t) in enumerate(zip(S, L)):
        row = tq[int(np.argmin(np.abs(speeds - s)))]
        good = np.isfinite(row)
        span.append((np.min(row[good]), np.max(row[good])) if good.any() else (np.nan, np.nan))
        if good.sum() < 2 or not (row[good].min() <= t <= row[good].max()):
            unreachable[k], value[k] = True, sweep[0]
        else:
            o = np.argsort(row[good])
            value[k] = float(np.interp(t, row[good][o], sweep[good][o]))
    return value, unreachable, span


def _solve(args, out: Path) -> dict:
    import jturbo
    from jturbo.engine.air_path import AirPath, FittedCompressor, FittedTurbine
    from jturbo.engine.cylinder import Controls
    from jturbo.engine.operating_point import OperatingPointModel
    from jturbo.engine.scaling import auto_scaling, match_intake_pressure
    from jturbo.engine.wiebe_cylinder import DieselDoubleWiebe, SIWiebeTwoZone
    from jturbo.io.traces import read_engine

    say = progress("engine")
    si = args.cylinder == "si"
    geometry, op = read_engine(args.engine)
    engine = _engine(args, geometry, op)
    mc, mt = jturbo.read_map(args.compressor), jturbo.read_map(args.turbine)
    if mc.kind != "compressor":
        raise JturboError(f"--compressor {args.compressor}: this is a {mc.kind} map (a turbine map given as compressor?)")
    if mt.kind != "turbine":
        raise JturboError(f"--turbine {args.turbine}: this is a {mt.kind} map (a compressor map given as turbine?)")
    speeds = _floats(args.speed, "--speed") if args.speed else None
    if speeds is None:
        if op.speed_rpm is None:
            raise JturboError(f"{args.engine}: no engine_speed in the engine file: give --speed")
        speeds = np.asarray([op.speed_rpm])
    fuel_file = None if op.fuel_mass_kg is None else op.fuel_mass_kg * 1e6
    loads, kind = _loads(args, op, si)
    wastegate = _wastegates(args.wastegate)
    if not si and wastegate.size != 1:
        raise JturboError("--wastegate: a list of openings is the load of an SI grid (--cylinder si); a diesel "
                          "takes one opening")
    for v, what, lo, hi in ((args.egr, "--egr", 0.0, 0.9), (args.vgt, "--vgt", 0.0, 1.0),
                            (args.lambda_, "--lambda", 0.5, 2.0)):
        if not lo <= v <= hi:
            raise JturboError(f"{what} must lie in [{lo}, {hi}], got {v}")
    if args.wastegate_area is not None and not (np.isfinite(args.wastegate_area) and args.wastegate_area > 0):
        raise JturboError(f"--wastegate-area must be a positive area [m^2], got {args.wastegate_area}")
    sc_c, sc_t = _scaling(args.scale_c, "--scale-c"), _scaling(args.scale_t, "--scale-t")
    say(f"fitting {args.family_c} to {args.compressor} and {args.family_t} to {args.turbine}")
    fc, ft = jturbo.fit(mc, family=args.family_c), jturbo.fit(mt, family=args.family_t)
    air = AirPath() if args.wastegate_area is None else AirPath(wg_area_m2=float(args.wastegate_area))
    auto = auto_scaling(engine, float(speeds[0]), fc, mc, ft, mt, p_intake_Pa=op.intake_pressure_Pa, air=air)
    chosen = {"compressor": {"flow": (sc_c or auto[0]).flow, "speed": (sc_c or auto[0]).speed,
                             "source": "given" if sc_c else "automatic (sized from the map's peak efficiency)"},
              "turbine": {"flow": (sc_t or auto[1]).flow, "speed": (sc_t or auto[1]).speed,
                          "source": "given" if sc_t else "automatic (sized from the map's peak efficiency)"}}
    cylinder = SIWiebeTwoZone() if si else DieselDoubleWiebe()
    model = OperatingPointModel(engine, cylinder, FittedCompressor(fc, mc, sc_c or auto[0]),
                                FittedTurbine(ft, mt, sc_t or auto[1]), air)
    S, L = (a.ravel() for a in np.meshgrid(speeds, loads, indexing="ij"))
    pad = _padded(S.size)

    def controls(x):
        """Controls of the points; x is the load variable: fuel [mg] (diesel) or wastegate opening (SI)."""
        if si:
            return Controls(fuel_mg=0.0, timing_deg=args.spark, egr_rate=args.egr, vgt=args.vgt, wastegate=x,
                            lambda_=args.lambda_)
        return Controls(fuel_mg=x, timing_deg=args.timing, egr_rate=args.egr, vgt=args.vgt,
                        wastegate=float(wastegate[0]))

    say(f"solving {S.size} point(s) (compiling the first call)")
    ref = (fuel_file if not si else float(wastegate[0]) if kind == "wastegate" else 0.0)
    if sc_t is None and op.intake_pressure_Pa is not None and op.speed_rpm is not None and ref is not None:
        say(f"matching the turbine flow factor to the intake pressure {op.intake_pressure_Pa / 1e5:.4g} bar")
        m = match_intake_pressure(model, controls(np.asarray([ref])), op.speed_rpm, op.intake_pressure_Pa,
                                  pad_to=pad)
        t = chosen["turbine"]
        if m.converged:
            model.turbine.scaling = m.scalings[1]
            t.update(flow=m.scalings[1].flow, source=(
                f"automatic: sized from the map's peak efficiency, flow matched to the engine file's intake "
                f"pressure {op.intake_pressure_Pa / 1e5:.4g} bar at {op.speed_rpm:g} rpm"),
                matched_intake_pressure_bar=m.intake_pressure_Pa / 1e5)
        else:
            t["source"] += f"; matching the intake pressure failed: {m.reason}"
    unreachable = np.zeros(S.size, bool)
    if kind == "torque_Nm":
        sweep = WASTEGATE_SWEEP if si else (fuel_file or 100.0) * TORQUE_SWEEP
        x, unreachable, span = _find_load(model, controls, speeds, sweep, S, L, pad)
    else:
        x = L
    r = model.solve(controls(x), S, pad_to=pad)
    say("writing results")
    points = []
    v = r.values

    def num(y, scale=1.0):
        return None if not np.isfinite(y) else float(y) * scale

    for k in range(S.size):
        conv = bool(r.converged[k]) and not unreachable[k]
        reason = r.reason[k]
        if unreachable[k]:
            what = "the wastegate openings 0..1" if si else \
                f"the fuel sweep {TORQUE_SWEEP[0]:g}..{TORQUE_SWEEP[-1]:g} x {fuel_file or 100.0:g} mg"
            reason = (f"torque {L[k]:g} N m is outside what {what} reach(es) at {S[k]:g} rpm "
                      f"({span[k][0]:.4g}..{span[k][1]:.4g} N m)")
        ok = 1.0 if conv else np.nan
        points.append({
            "speed_rpm": float(S[k]), "load": float(L[k]), "load_kind": kind, "converged": conv, "reason": reason,
            "boost_bar": num(v["boost_Pa"][k] * ok, 1e-5), "p_exhaust_bar": num(v["p_exhaust_Pa"][k] * ok, 1e-5),
            "turbo_rpm": num(v["turbo_rpm"][k] * ok), "air_flow_kg_s": num(v["air_flow_kg_s"][k] * ok),
            "torque_Nm": num(v["torque_Nm"][k] * ok), "bsfc_g_kWh": num(v["bsfc_g_kWh"][k] * ok),
            "T_turbine_in_K": num(v["T_turbine_in_K"][k] * ok), "T_turbine_out_K": num(v["T_turbine_out_K"][k] * ok),
            "fuel_mg": num(v["fuel_flow_kg_s"][k] * ok / (engine.n_cylinders * S[k] / 120.0), 1e6),
            "wastegate": float(x[k]) if si else float(wastegate[0]),
            "tlf": num(v["tlf"][k] * ok), "T_burned_max_K": num(v["T_burned_max_K"][k] * ok),
            "compressor_extrapolated": bool(r.compressor_extrapolated[k]),
            "turbine_extrapolated": bool(r.turbine_extrapolated[k]),
            "compressor_where": r.where("compressor", k), "turbine_where": r.where("turbine", k),
            "max_balance_residual": num(v["max_balance_residual"][k])})
    obj = {"points": points, "scaling": chosen, "families": {"compressor": args.family_c, "turbine": args.family_t},
           "cylinder": args.cylinder}
    (out / "result.json").write_text(json.dumps(obj, indent=2) + "\n")
    cols = [k for k in points[0] if k not in ("reason", "compressor_where", "turbine_where")]
    lines = [",".join(cols)] + [",".join("" if p[c] is None else str(p[c]) for c in cols) for p in points]
    (out / "points.csv").write_text("\n".join(lines) + "\n")
    _figures(out, model, r, mc, mt, fc)
    return obj


def _figures(out, model, r, mc, mt, fc):
    import matplotlib.pyplot as plt

    comp, turb, air = model.compressor, model.turbine, model.air
    v, ok = r.raw, r.converged
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(mc.mass_flow, mc.ratio, "k.", label="map points")
    speeds = np.concatenate([0.5 * mc.line_speeds[:1], 0.75 * mc.line_speeds[:1], mc.line_speeds])
    for s in speeds:
        try:
            line = fc.speed_line(float(s), n=40)
        except JturboError:
            continue
        style = "--" if s < mc.line_speeds[0] else "-"
        ax.plot(line["mass_flow"] * comp.scaling.flow, line["pressure_ratio"], style, color="0.6", lw=0.8)
    n_map, w_map = comp.map_coordinates(v["air_flow_kg_s"], air.p_amb_Pa, air.T_amb_K, v["turbo_rpm"])
    pr = v["p_compressor_out_Pa"] / air.p_amb_Pa
    ax.plot(np.asarray(w_map)[ok] * comp.scaling.flow, pr[ok], "ro-", label="engine operating points")
    ax.set_xlabel("corrected mass flow (engine side) [kg/s]")
    ax.set_ylabel("pressure ratio [-]")
    ax.set_title(f"compressor ({comp.name}; dashed: extrapolated below the map)")
    ax.legend()
    fig.savefig(out / "compressor_map.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(mt.ratio, mt.mass_flow, "k.", label="map points")
    th = v["T_turbine_in_K"] / turb.T_ref
    beta = v["p_exhaust_Pa"] / v["p_turbine_out_Pa"]
    w_corr = v["turbine_flow_kg_s"] * np.sqrt(th) / (v["p_exhaust_Pa"] / turb.p_ref) / turb.scaling.flow
    ax.plot(beta[ok], w_corr[ok], "ro-", label="engine operating points")
    ax.set_xlabel("expansion ratio [-]")
    ax.set_ylabel("corrected flow (map units)")
    ax.set_title(f"turbine ({turb.name})")
    ax.legend()
    fig.savefig(out / "turbine_map.png", dpi=110)
    plt.close(fig)
