"""``jturbo mvem steady CONFIG --throttle-deg A... --speed-rpm N... [--wastegate X...] [--json]`` and
``jturbo mvem simulate CONFIG (--inputs FILE.csv | --scenario NAME) --out DIR [--rate HZ] [--force] [--json]``.

Steady states of a mean value engine model (:mod:`jturbo.mvem`, issue 23) by root solve: for every
combination of the given throttle plate angles [deg] (as the VEP4 throttle-area model defines them:
0 ... 90 deg), engine speeds [rpm] and wastegate openings (0 = closed ... 1 = fully open; default 0.3) at
lambda ``--lambda`` (default 1). ``CONFIG`` is a configuration name (``vep4``: the published equations,
``vep4_bounded``: the physically bounded variant; docs/mvem.md) or a folder holding the four VEP4
parameter files (``scalar_parameters.csv`` ...), used with the bounded model structure.

Each point is solved by :func:`jturbo.mvem.steady.steady_outputs` (an ODE warm-up from the file's initial
state, then Newton); one compiled program serves every point. ``--json`` prints
``{"points": [{"throttle_deg", "speed_rpm", "wastegate", "converged", "p_im_Pa", "p_ic_Pa", "p_em_Pa",
"omega_tc_rad_s", "W_air_kg_s", "torque_Nm"}]}`` (throttle outermost, then speed, then wastegate); the
quantities of a point that did not converge are ``null``. Exit code 0 when every point converged, 1 when
some did not (all points are still reported), 2 on bad input.

``simulate`` integrates the model over an input profile (:mod:`jturbo.mvem.profile`: a CSV with
``time_s,throttle_deg,wastegate,speed_rpm[,lambda]``, linearly interpolated, or a built-in scenario,
default ``steps``) from the steady state of the first row (:func:`jturbo.mvem.transient.simulate_profile`)
and writes, through the shared result-folder writer (:mod:`jturbo.io.output_folder`: DIR checked before
the work, never overwritten; ``--force`` replaces only a folder jturbo wrote; nothing is left on failure):
``traces.csv`` (``time_s``, the inputs, every named output of the model at ``--rate`` Hz, default 100),
``inputs.csv`` (the profile as read), ``summary.json`` and ``simulate.png`` (boost and intake pressure,
turbo speed, wastegate command and position, torque). ``--json`` prints the summary: ``{"config",
"source", "duration_s", "n_samples", "rate_hz", "initial_state", "solver", "initial", "final", "min",
"max", "files"}`` (``initial``/``final``/``min``/``max``: each named output). Exit 0; 2 on bad input.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path

CONFIG_NAMES = ("vep4", "vep4_bounded")
QUANTITIES = ("p_im_Pa", "p_ic_Pa", "p_em_Pa", "omega_tc_rad_s", "W_air_kg_s", "torque_Nm")
#: (option, lower bound, upper bound, what) of the inputs
LIMITS = {"throttle_deg": (0.0, 90.0, "throttle plate angle [deg]"),
          "speed_rpm": (1.0, 12000.0, "engine speed [rpm]"),
          "wastegate": (0.0, 1.0, "wastegate opening (0 = closed ... 1 = fully open)"),
          "lam": (0.5, 2.0, "lambda [-]")}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "mvem", help="mean value engine model (VEP4): steady states, transient simulation",
        description="Mean value engine model of a turbocharged SI engine (control volumes + restrictions).")
    sub = p.add_subparsers(dest="mvem_command", metavar="SUBCOMMAND", required=True)
    q = sub.add_parser(
        "steady", help="steady states by root solve over a grid of inputs",
        description="Steady states by root solve; lists give a grid (throttle x speed x wastegate).")
    q.add_argument("config", metavar="CONFIG",
                   help=f"configuration name ({', '.join(CONFIG_NAMES)}) or a folder of VEP4 parameter files")
    q.add_argument("--throttle-deg", type=float, nargs="+", required=True, metavar="DEG",
                   help="throttle plate angle(s) [deg], 0 ... 90")
    q.add_argument("--speed-rpm", type=float, nargs="+", required=True, metavar="RPM", help="engine speed(s) [rpm]")
    q.add_argument("--wastegate", type=float, nargs="+", default=[0.3], metavar="X",
                   help="wastegate opening(s), 0 = closed ... 1 = fully open (default 0.3)")
    q.add_argument("--lambda", dest="lam", type=float, default=1.0, help="air-fuel equivalence ratio (default 1)")
    q.add_argument("--json", action="store_true", help="print the points as one JSON object")
    q.set_defaults(handler=run_steady)
    r = sub.add_parser(
        "simulate", help="transient simulation over an input profile (CSV or built-in scenario)",
        description="Integrate the MVEM over an input profile; writes traces.csv, inputs.csv, summary.json and "
                    "simulate.png into --out DIR.")
    r.add_argument("config", metavar="CONFIG",
                   help=f"configuration name ({', '.join(CONFIG_NAMES)}) or a folder of VEP4 parameter files")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--inputs", metavar="FILE.csv",
                   help="input profile: time_s,throttle_deg,wastegate,speed_rpm[,lambda]")
    g.add_argument("--scenario", metavar="NAME", help="built-in scenario (steps, part_load, benchmark; default steps)")
    r.add_argument("--out", metavar="DIR", help="results folder (new or empty), required")
    r.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="output sample rate [Hz] (default 100)")
    r.add_argument("--force", action="store_true",
                   help="replace DIR if it is a results folder jturbo wrote (nothing else is ever replaced)")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    r.set_defaults(handler=run_simulate)


def load_config(config: str):
    """``(model, params, limits)`` of a configuration name or a parameter folder (module docstring)."""
    from jturbo.errors import JturboError
    from jturbo.mvem import vep4

    if config in CONFIG_NAMES:
        return vep4.config(config)
    path = Path(config)
    if path.is_dir():
        return vep4.config("vep4_bounded", folder=path)
    raise JturboError(f"unknown MVEM configuration '{config}' (expected one of {', '.join(CONFIG_NAMES)}, "
                      "or a folder holding the VEP4 parameter files)")


def check_values(name: str, values) -> list[float]:
    from jturbo.errors import JturboError

    lo, hi, what = LIMITS[name]
    option = "--lambda" if name == "lam" else "--" + name.replace("_", "-")
    for v in values:
        if not math.isfinite(v) or not lo <= v <= hi:
            raise JturboError(f"{option} {v}: {what} must be a finite number in [{lo:g}, {hi:g}]")
    return [float(v) for v in values]


def steady_points(config: str, throttle_deg, speed_rpm, wastegate, lam: float = 1.0) -> list[dict]:
    """The ``points`` of the JSON output (module docstring); NaN where a point did not converge."""
    import numpy as np

    from jturbo.mvem import vep4
    from jturbo.mvem.steady import compiled_steady_point

    throttle_deg = check_values("throttle_deg", throttle_deg)
    speed_rpm = check_values("speed_rpm", speed_rpm)
    wastegate = check_values("wastegate", wastegate)
    lam = check_values("lam", [lam])[0]
    model, params, lim = load_config(config)
    solve = compiled_steady_point(model)
    points = []
    for th, n, wg in itertools.product(throttle_deg, speed_rpm, wastegate):
        o = solve(params, vep4.inputs(th, wg, n, lam), lim["y_init"])
        ok = bool(o["converged"])
        pt = {"throttle_deg": th, "speed_rpm": n, "wastegate": wg, "converged": ok}
        pt.update({k: float(np.asarray(o[k])) if ok else math.nan for k in QUANTITIES})
        points.append(pt)
    return points


def run_steady(args) -> int:
    from jturbo.cli.actuator import strict_json

    points = steady_points(args.config, args.throttle_deg, args.speed_rpm, args.wastegate, args.lam)
    if args.json:
        print(json.dumps(strict_json({"points": points}), allow_nan=False))
    else:
        head = ("throttle_deg", "speed_rpm", "wastegate", "converged") + QUANTITIES
        print("  ".join(head))
        for pt in points:
            cells = [f"{pt['throttle_deg']:g}", f"{pt['speed_rpm']:g}", f"{pt['wastegate']:g}",
                     "yes" if pt["converged"] else "NO"]
            cells += ["-" if not math.isfinite(pt[k]) else f"{pt[k]:.6g}" for k in QUANTITIES]
            print("  ".join(cells))
    failed = sum(not pt["converged"] for pt in points)
    if failed:
        print(f"jturbo: {failed} of {len(points)} point(s) did not converge", file=sys.stderr)
        return 1
    return 0


SIM_FIGURE = "simulate.png"


def run_simulate(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from jturbo.cli._common import command_line
    from jturbo.cli.actuator import strict_json
    from jturbo.errors import JturboError
    from jturbo.io.output_folder import output_folder
    from jturbo.mvem import profile as PF

    if not args.out:
        raise JturboError("mvem simulate: --out DIR is required")
    if not (math.isfinite(args.rate) and 0.1 <= args.rate <= 10000.0):
        raise JturboError(f"--rate {args.rate}: output sample rate must be a finite number in [0.1, 10000] Hz")
    prof = PF.read_profile(args.inputs) if args.inputs else PF.scenario(args.scenario or "steps")
    model, params, lim = load_config(args.config)
    with output_folder(Path(args.out), force=args.force, inputs=[args.inputs], command=command_line()) as tmp:
        summary = _simulate_into(tmp, args, model, params, lim, prof)
    if args.json:
        print(json.dumps(strict_json(summary), allow_nan=False))
    else:
        print(f"simulated {summary['duration_s']:g} s of {summary['config']} ({summary['source']}); "
              f"start: {summary['initial_state']}")
        for k in ("p_ic_Pa", "p_im_Pa", "omega_tc_rad_s", "wastegate_position", "torque_Nm"):
            if k in summary["final"]:
                print(f"  {k:20s} initial {summary['initial'][k]:12.6g}  final {summary['final'][k]:12.6g}  "
                      f"min {summary['min'][k]:12.6g}  max {summary['max'][k]:12.6g}")
        print(f"wrote {Path(args.out)}/: " + ", ".join(summary["files"]))
    return 0


def _simulate_into(folder: Path, args, model, params, lim, prof) -> dict:
    import numpy as np

    from jturbo.cli.actuator import strict_json
    from jturbo.mvem import profile as PF
    from jturbo.mvem.model import SolverOptions
    from jturbo.mvem.plot import plot_transient
    from jturbo.mvem.transient import simulate_profile

    options = SolverOptions()
    res = simulate_profile(model, params, lim["y_init"], prof, args.rate, options)
    cols = {"time_s": res["t"]}
    cols.update({f"input_{k}": v for k, v in res["inputs"].items()})
    cols.update(res["outputs"])
    names = list(cols)
    data = np.stack([np.asarray(cols[k], float) for k in names], axis=-1)
    with (folder / "traces.csv").open("x") as f:
        f.write(",".join(names) + "\n")
        for row in data:
            f.write(",".join(repr(float(x)) for x in row) + "\n")
    PF.write_profile(prof, folder / "inputs.csv")
    fig = plot_transient(res, title=f"{model.name}: {prof.source}")
    fig.savefig(folder / SIM_FIGURE, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    outs = res["outputs"]
    summary = {"config": args.config, "source": prof.source, "duration_s": float(res["t"][-1] - res["t"][0]),
               "n_samples": int(res["t"].size), "rate_hz": float(args.rate), "initial_state": res["initial_state"],
               "solver": {"name": options.solver, "rtol": options.rtol, "atol": options.atol},
               "initial": {k: float(v[0]) for k, v in outs.items()},
               "final": {k: float(v[-1]) for k, v in outs.items()},
               "min": {k: float(np.min(v)) for k, v in outs.items()},
               "max": {k: float(np.max(v)) for k, v in outs.items()},
               "files": ["traces.csv", "inputs.csv", "summary.json", SIM_FIGURE]}
    with (folder / "summary.json").open("x") as f:
        json.dump(strict_json(summary), f, indent=1, allow_nan=False)
    return summary
