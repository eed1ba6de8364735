"""``jturbo families [--json]``: the registered model families, their directions and outputs."""

from __future__ import annotations

import importlib
import json

KINDS = ("compressor", "turbine")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "families", help="list the model families that 'jturbo fit' knows",
        description="List the registered model families: name, map kind, supported directions (Model I: "
                    "flow from pressure ratio, Model II: pressure ratio from flow) and whether the family "
                    "predicts efficiency.")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(handler=run)


def family_rows() -> list[dict]:
    """One dict per registered family of every map kind whose registry exists."""
    rows = []
    for kind in KINDS:
        try:
            reg = importlib.import_module(f"jturbo.{kind}.registry")
        except ModuleNotFoundError as e:
            if e.name in (f"jturbo.{kind}.registry", f"jturbo.{kind}"):
                continue
            raise
        for name in reg.family_names():
            fam = reg.get_family(name)
            rows.append({"name": name, "kind": kind, "directions": list(fam.directions),
                         "predicts_efficiency": bool(fam.predicts_efficiency),
                         "description": getattr(fam, "description", "")})
    return rows


def format_table(rows: list[dict]) -> str:
    head = ["family", "kind", "directions", "efficiency", "description"]
    table = [head] + [[r["name"], r["kind"], " ".join(f"Model {d}" for d in r["directions"]),
                       "yes" if r["predicts_efficiency"] else "no", r["description"]] for r in rows]
    widths = [max(len(t[j]) for t in table) for j in range(len(head) - 1)]
    return "\n".join("  ".join([c.ljust(w) for c, w in zip(t[:-1], widths)] + [t[-1]]).rstrip() for t in table)


def run(args) -> int:
    rows = family_rows()
    if args.json:
        print(json.dumps({"families": rows}))
    else:
        print(format_table(rows))
    return 0
