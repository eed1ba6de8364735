"""``jturbo families [--json]``: the registered model families, their directions and outputs.

Below the table, notes name the families that share one flow law (the same pressure-ratio and flow
equations, e.g. ``canova``, ``canova_staged`` and ``jensen_kristensen``: the rational law (2.40)-(2.41))
and, among them, those that also fit it by the same flow stage with the same options (``canova`` and
``jensen_kristensen``): those give identical pressure-ratio and flow predictions on every map and differ in
their efficiency models only (``--json``: ``shares_flow_law_with`` and ``same_flow_predictions_as`` per row).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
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
        fams = {name: reg.get_family(name) for name in reg.family_names()}
        shared, same = flow_law_groups(fams)
        for name, fam in fams.items():
            law = next((g for g in shared if name in g), [])
            ident = next((g for g in same if name in g), [])
            rows.append({"name": name, "kind": kind, "directions": list(fam.directions),
                         "predicts_efficiency": bool(fam.predicts_efficiency),
                         "description": getattr(fam, "description", ""),
                         "shares_flow_law_with": [n for n in law if n != name],
                         "same_flow_predictions_as": [n for n in ident if n != name]})
    return rows


def _flow_stage(fam):
    """(the flow-stage function the family's fit calls, the family's option values) or None."""
    fit = inspect.unwrap(type(fam).fit_procedure)
    stage = getattr(type(fam), "fit_flow_stage", None)
    if stage is None or "fit_flow_stage" not in getattr(getattr(fit, "__code__", None), "co_names", ()):
        return None
    return stage


def _options(fam) -> dict:
    return {f.name: getattr(fam, f.name) for f in dataclasses.fields(fam)} if dataclasses.is_dataclass(fam) else {}


def flow_law_groups(families: dict) -> tuple[list[list[str]], list[list[str]]]:
    """(groups of names whose pressure-ratio and flow equations are the same functions, groups of names
    that moreover fit them by the same flow stage with equal common options: identical flow predictions)."""
    law: dict = {}
    for name, fam in families.items():
        key = tuple(getattr(type(fam), m, None) for m in ("pressure_ratio", "mass_flow"))
        if any(k is None for k in key):  # turbine families: no compressor flow law
            continue
        law.setdefault(key, []).append(name)
    shared = [g for g in law.values() if len(g) > 1]
    same = []
    for g in shared:
        rest = list(g)
        while rest:
            a = rest.pop(0)
            sa, oa = _flow_stage(families[a]), _options(families[a])
            group = [a]
            for b in list(rest):
                ob = _options(families[b])
                common = set(oa) & set(ob)
                if sa is not None and _flow_stage(families[b]) is sa and all(oa[k] == ob[k] for k in common):
                    group.append(b)
                    rest.remove(b)
            if len(group) > 1:
                same.append(group)
    return shared, same


def flow_law_notes(rows: list[dict]) -> list[str]:
    """The notes printed under the table (see the module docstring)."""
    notes, seen = [], set()
    for r in rows:
        for key, text in (("shares_flow_law_with", "share one flow law (the same pressure-ratio and flow equations)"),
                          ("same_flow_predictions_as", "also fit it the same way: identical pressure-ratio and flow "
                                                       "predictions (and lab numbers); they differ in efficiency only")):
            group = tuple(sorted([r["name"], *r.get(key, [])]))
            if len(group) > 1 and (key, group) not in seen:
                seen.add((key, group))
                notes.append(f"note: {', '.join(group)} {text}")
    return notes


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
        for note in flow_law_notes(rows):
            print(note)
    return 0
