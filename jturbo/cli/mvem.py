"""``jturbo mvem steady CONFIG --throttle-deg A... --speed-rpm N... [--wastegate X...] [--json]``.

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
        "mvem", help="mean value engine model (VEP4): steady states",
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
