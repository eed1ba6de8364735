"""Write the every-canonical-map results file ``tests/expected/every_map_compressor.json``.

    python tools/expected_every_map.py              # a few minutes: the every-map tests' fits, then the file
    python tools/expected_every_map.py --families canova,mueller   # re-measure these; keep the others' rows
    python tools/expected_every_map.py --out F

It runs exactly the fits that the every-map tests run — ``ellipse`` (Model II) and ``zslm`` (Model I) on
each of the 18 canonical compressor maps, and the grey-box table of ``canova``, ``canova_staged``,
``jensen_kristensen`` and ``mueller`` (:func:`jturbo.lab.accuracy_table.accuracy_rows`, Model II), and the
data-driven ``mls``, ``hybrid`` and ``mlp`` (``every_map.data_driven_rows``, ``every_map.mlp_rows``, Model
II), and the turbine families ``canova_turbine``, ``canova_turbine_staged``, ``jk_effective_area`` and
``mlp_turbine`` (``every_map.turbine_rows``, Model I) on the 5 canonical turbine maps — and records per
(family, map) the convergence, the in-map RMS errors and their ceilings (rule and row definitions:
``tests/compressor/every_map.py``). Regenerate it only when a change of the numbers is
intended; the script prints which rows changed against the file it replaces, for review.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jturbo.io.atomic import atomic_write_text

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "tests"), str(REPO / "tests" / "compressor")]

import every_map  # noqa: E402  (the tests' row definitions)
from testpaths import COMPRESSOR_MAPS  # noqa: E402

GREYBOX = ("canova", "canova_staged", "jensen_kristensen", "mueller")


#: every family of the results file, in its order
FAMILIES = ("ellipse", "zslm") + GREYBOX + every_map.DATA_DRIVEN + every_map.MLP + every_map.TURBINE


def measure(families=FAMILIES) -> dict[str, dict[str, dict]]:
    """{family: {map stem: row}} for ``families`` (names of :data:`FAMILIES`), by the every-map tests' fits."""
    from jturbo.compressor import get_family
    from jturbo.io import read_map
    from jturbo.lab.accuracy_table import accuracy_rows

    every_map.map_names()
    out: dict[str, dict[str, dict]] = {}
    for fam, direction, output in (("ellipse", "II", "pressure_ratio"), ("zslm", "I", "mass_flow")):
        if fam in families:
            for path in COMPRESSOR_MAPS:
                m = read_map(path)
                out.setdefault(fam, {})[path.stem] = every_map.fit_row(get_family(fam).fit(m, direction), m, output)
            print(f"{fam}: {len(COMPRESSOR_MAPS)} maps", file=sys.stderr)
    greybox = [f for f in GREYBOX if f in families]
    for r in accuracy_rows(COMPRESSOR_MAPS, greybox) if greybox else []:
        if r.get("error"):
            raise RuntimeError(f"{r['family']} on {r['map']}: {r['error']}")
        out.setdefault(r["family"], {})[r["map"]] = every_map.accuracy_table_row(r)
    if any(f in families for f in every_map.TURBINE):  # (all turbine families: one shared set of fits)
        every_map.turbine_map_names()
        out.update({f: rows for f, rows in every_map.turbine_rows().items() if f in families})
    if any(f in families for f in every_map.DATA_DRIVEN):
        out.update({f: rows for f, rows in every_map.data_driven_rows().items() if f in families})
    if any(f in families for f in every_map.MLP):
        out.update({f: rows for f, rows in every_map.mlp_rows().items() if f in families})
    return {f: out[f] for f in FAMILIES if f in out}


def changes(old: dict, new: dict) -> list[str]:
    lines = []
    for fam in sorted(old.get("families", {}).keys() | new["families"].keys()):
        a, b = old.get("families", {}).get(fam, {}), new["families"].get(fam, {})
        for k in sorted(a.keys() | b.keys()):
            ra, rb = a.get(k), b.get(k)
            if ra is None or rb is None:
                lines.append(f"{fam} / {k}: {'new' if ra is None else 'removed'}")
                continue
            for f in ("converged", "not_converged", "ratio_rms_pct", "eff_rms_pts", "n_points", "nan", "nominal"):
                va, vb = ra.get(f), rb.get(f)
                if isinstance(va, float) and isinstance(vb, float):
                    if abs(vb - va) > 1e-9 * max(1.0, abs(va)):
                        lines.append(f"{fam} / {k}: {f} {va:.5g} -> {vb:.5g} ({100 * (vb / va - 1):+.1f} %)")
                elif va != vb:
                    lines.append(f"{fam} / {k}: {f} {va!r} -> {vb!r}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(every_map.EXPECTED), help="results file (default: %(default)s)")
    ap.add_argument("--families", default=",".join(FAMILIES),
                    help="comma-separated families to measure; the other families' rows are kept from the "
                         "file --out names (default: all, %(default)s)")
    a = ap.parse_args(argv)
    names = [f.strip() for f in a.families.split(",") if f.strip()]
    unknown = sorted(set(names) - set(FAMILIES))
    if unknown or not names:
        ap.error(f"--families: unknown {', '.join(unknown) or '(none given)'}; known: {', '.join(FAMILIES)}")
    out = Path(a.out)
    rows = measure(tuple(names))
    if set(names) != set(FAMILIES):
        if not out.is_file():
            ap.error(f"--families measures only some families; {out} must exist to keep the others' rows")
        kept = json.loads(out.read_text())["families"]
        rows = {f: rows[f] if f in rows else {k: _measured(r) for k, r in kept[f].items()}
                for f in FAMILIES if f in rows or f in kept}
    write_results(rows, out)
    return 0


def _measured(entry: dict) -> dict:
    """A results-file entry without its ceilings (the measured row it was written from)."""
    return {k: v for k, v in entry.items() if k not in ("ratio_ceiling", "eff_ceiling")}


def write_results(rows: dict[str, dict[str, dict]], out: Path) -> None:
    """Write the results file ``out`` from the measured rows ({family: {map: row}}), printing what changed."""
    new = {"rule": every_map.RULE,
           "made_by": "tools/expected_every_map.py (the fits of the every-map tests; float64, CPU)",
           "maps": list(every_map.EXPECTED_MAPS), "turbine_maps": list(every_map.EXPECTED_TURBINE_MAPS),
           "families": {fam: {k: every_map.expected_entry(r) for k, r in per.items()} for fam, per in rows.items()}}
    for fam, per in new["families"].items():
        bad = [k for k, r in per.items() if not r["converged"]]
        print(f"{fam}: {len(per)} maps, not converged on {len(bad)}: {', '.join(bad) or '-'}")
    if out.is_file():
        diff = changes(json.loads(out.read_text()), new)
        print(f"{len(diff)} change(s) against {out}:" + "".join(f"\n  {line}" for line in diff))
    lines = ["{", f' "rule": {json.dumps(new["rule"])},', f' "made_by": {json.dumps(new["made_by"])},',
             f' "maps": {json.dumps(new["maps"])},', f' "turbine_maps": {json.dumps(new["turbine_maps"])},',
             ' "families": {']
    fams = list(new["families"].items())
    for i, (fam, per) in enumerate(fams):
        items = ",\n".join(f"   {json.dumps(k)}: {json.dumps(r)}" for k, r in per.items())
        lines.append(f"  {json.dumps(fam)}: {{\n{items}\n  }}" + ("," if i < len(fams) - 1 else ""))
    lines += [" }", "}"]
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, "\n".join(lines) + "\n", overwrite=True)
    print(f"written: {out}")


if __name__ == "__main__":
    raise SystemExit(main())
