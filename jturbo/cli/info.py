"""``jturbo info [PATH] [--json]``: what a map holds — kind, sizes, ranges, reference state, warnings."""

from __future__ import annotations

import json

import numpy as np

from jturbo.cli._common import add_input_arguments, load
from jturbo.io import detect_format, surge_line


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "info", help="summarise a map (kind, speed lines, ranges, reference conditions, warnings)",
        description="Summarise a compressor or turbine map. Exit code 0; a malformed file exits 2.")
    add_input_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(handler=run)


def info_dict(m, path, fmt: str) -> dict:
    """``m.summary()`` plus the file, its format, the surge line and the vane positions."""
    d = {"path": str(path), "format": fmt}
    d.update(m.summary())
    s = surge_line(m)
    d["surge_line_points"] = 0 if s is None else int(s.shape[0])
    if m.kind == "turbine":
        d["vane_positions"] = None if m.vane_position is None else [float(v) for v in m.vane_positions]
    d["lines"] = [_line_dict(m, i) for i in range(m.n_lines)]
    return d


def _rng(a):
    return None if a is None else [float(np.min(a)), float(np.max(a))]


def _line_dict(m, i) -> dict:
    idx = m.line_points(i)
    d = {"speed": float(m.line_speeds[i]), "n_points": int(idx.size),
         "flow_range": _rng(np.asarray(m.flow)[idx]), "ratio_range": _rng(np.asarray(m.ratio)[idx]),
         "efficiency_range": None if m.efficiency is None else _rng(np.asarray(m.efficiency)[idx])}
    if m.kind == "turbine" and m.vane_position is not None:
        d["vane_position"] = float(m.line_vanes[i])
    return d


def _g(x) -> str:
    return "-" if x is None else f"{x:.6g}"


def _r(r) -> str:
    return "-" if r is None else f"{r[0]:.6g} .. {r[1]:.6g}"


def format_table(d: dict) -> str:
    rows = [
        ("file", f"{d['path']} ({d['format']})"),
        ("kind", d["kind"]),
        ("name", d["name"] or "-"),
        ("source", d["source"] or "-"),
        ("speed lines", str(d["n_speed_lines"])),
        ("points", f"{d['n_points']} (per line: {' '.join(map(str, d['points_per_line']))})"),
        ("speed", f"{_r(d['speed_range'])}  [{d['speed_column']}]"),
        ("flow", f"{_r(d['flow_range'])}  [{d['flow_column']}]"),
        (d["ratio_name"].replace("_", " "), _r(d["ratio_range"])),
        ("efficiency", _r(d["efficiency_range"])),
        ("T_ref", "not stated" if d["T_ref_K"] is None else f"{_g(d['T_ref_K'])} K"),
        ("p_ref", "not stated" if d["p_ref_Pa"] is None else f"{_g(d['p_ref_Pa'])} Pa"),
        ("diameter", "not stated" if d["diameter_m"] is None else f"{_g(d['diameter_m'])} m"),
    ]
    if d["surge_line_points"]:
        rows.append(("surge line", f"{d['surge_line_points']} points"))
    if d.get("vane_positions"):
        rows.append(("vane positions", " ".join(_g(v) for v in d["vane_positions"])))
    w = max(len(k) for k, _ in rows)
    out = [f"{k.ljust(w)}  {v}" for k, v in rows]

    vane = any("vane_position" in ln for ln in d["lines"])
    head = ["line", "speed", "points", "flow", d["ratio_name"].replace("_", " "), "efficiency"]
    if vane:
        head.insert(1, "vane")
    table = [head]
    for i, ln in enumerate(d["lines"], start=1):
        r = [str(i), _g(ln["speed"]), str(ln["n_points"]), _r(ln["flow_range"]), _r(ln["ratio_range"]),
             _r(ln["efficiency_range"])]
        if vane:
            r.insert(1, _g(ln["vane_position"]))
        table.append(r)
    widths = [max(len(r[j]) for r in table) for j in range(len(head))]
    out.append("")
    out += ["  ".join(c.rjust(wd) if j < 3 + vane else c.ljust(wd) for j, (c, wd) in
                      enumerate(zip(r, widths))).rstrip() for r in table]
    out.append("")
    if d["warnings"]:
        out.append("warnings:")
        out += [f"  - {x}" for x in d["warnings"]]
    else:
        out.append("warnings: none")
    return "\n".join(out)


def run(args) -> int:
    m, path = load(args)
    fmt = args.format or detect_format(path)
    d = info_dict(m, path, fmt)
    print(json.dumps(d, indent=None) if args.json else format_table(d))
    return 0
