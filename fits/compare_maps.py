"""Compare model families on many maps: ``python fits/compare_maps.py DIR_OR_FILES... --out DIR``.

Every map file given (or found in a given folder: ``*.csv``, ``*.txt``, ``*.sae``) is run through
:func:`jturbo.lab.compare` with the families of its kind (compressor or turbine) and the protocols
asked for, and the results are gathered into one folder::

    DIR/summary.md        which family wins where: per map, the best family by score and per protocol;
                          how often each family wins; failures
    DIR/summary.csv       one row per map x family: score, RMS errors per protocol, sanity passed, status
    DIR/wins.csv          per protocol: how many maps each family wins (lowest RMS orthogonal distance)
    DIR/metrics.csv       every metric of every map (column ``map``), sanity.csv likewise
    DIR/maps/<name>/      the full single-map report (``jturbo compare``'s folder; figures with --figures)

Where it pays off, the work runs batched or in parallel: inside a map, the fits of a batchable family
run as one vmapped solve (:mod:`jturbo.lab.batched`); across maps, ``--workers N`` runs N maps at a time
in separate processes (spawned; each one JAX process with the shared persistent compilation cache, so
a solver compiled for one map is loaded, not recompiled, by the others), and ``--dask ADDRESS`` sends
one task per map to a Dask scheduler instead (``pip install 'jturbo[cluster]'``). Maps that share point
counts reuse the compiled solvers of the grey-box families (they pad maps to a few sizes).

A map that cannot be read or compared is reported in the summary, never fatal for the others. The
output folder is written into a temporary folder beside ``DIR`` and renamed at the end; an existing
non-empty ``DIR`` is refused unless ``--force``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path

MAP_SUFFIXES = (".csv", ".txt", ".sae")


def find_maps(items) -> list[Path]:
    """Map files from file and folder arguments (folders: their map files, sorted; README files skipped)."""
    out = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            out += sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in MAP_SUFFIXES
                          and not q.name.lower().startswith("readme"))
        elif p.is_file():
            out.append(p)
        else:
            raise FileNotFoundError(2, "no such map file or folder", str(p))
    seen, unique = set(), []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique


def compare_one(path: str, out_dir: str, families: str, protocols: str, figures: bool, batch: bool) -> dict:
    """Compare one map and write its report folder; returns plain data (picklable) for the summary."""
    from jturbo.cli.compare import enable_compilation_cache

    enable_compilation_cache()
    import matplotlib

    matplotlib.use("Agg")
    from jturbo.io import read_map
    from jturbo.lab.compare import compare
    from jturbo.lab.report import write_report

    t0 = time.perf_counter()
    name = Path(path).stem
    try:
        m = read_map(path)
        c = compare(m, families=families, protocols=protocols, batch=batch)
        folder = Path(out_dir) / name
        folder.mkdir(parents=True)
        write_report(c, folder, figures=figures, path=str(path))
        rk = c.ranking()
        return {"map": name, "path": str(path), "kind": m.kind, "n_lines": m.n_lines, "n_points": m.n_points,
                "metrics": c.metrics.assign(map=name).to_dict("records"),
                "sanity": c.sanity.assign(map=name).to_dict("records"),
                "ranking": rk.assign(map=name).to_dict("records"), "failures": c.failures,
                "seconds": time.perf_counter() - t0, "error": None}
    except Exception as e:  # one bad map must not stop the others
        return {"map": name, "path": str(path), "kind": None, "n_lines": None, "n_points": None, "metrics": [],
                "sanity": [], "ranking": [], "failures": [], "seconds": time.perf_counter() - t0,
                "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc(limit=3)}


def run_all(paths, out_dir: Path, *, families="all", protocols="all", figures=False, batch=True, workers=1,
            dask=None, progress=True) -> list[dict]:
    """:func:`compare_one` for every map: in this process, in ``workers`` spawned processes, or on Dask."""
    from tqdm import tqdm

    args = [(str(p), str(out_dir), families, protocols, figures, batch) for p in paths]
    bar = tqdm(total=len(args), desc="maps", unit="map", file=sys.stderr, disable=not progress)
    results = []
    try:
        if dask:
            from jturbo.fitting.cluster import require_distributed

            distributed = require_distributed()
            client = distributed.Client(dask)
            try:
                futures = [client.submit(compare_one, *a, pure=False) for a in args]
                for fut in distributed.as_completed(futures):
                    results.append(fut.result())
                    bar.update(1)
            finally:
                client.close()
        elif workers > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
                futures = [ex.submit(compare_one, *a) for a in args]
                for fut in as_completed(futures):
                    results.append(fut.result())
                    bar.update(1)
        else:
            for a in args:
                bar.set_postfix_str(Path(a[0]).name)
                results.append(compare_one(*a))
                bar.update(1)
    finally:
        bar.close()
    order = {str(p): i for i, p in enumerate(paths)}
    return sorted(results, key=lambda r: order[r["path"]])


def summary_tables(results):
    """(summary, wins, metrics, sanity) DataFrames across maps."""
    import pandas as pd

    from jturbo.lab.compare import EXTRAPOLATION_PROTOCOLS

    metrics = pd.DataFrame([r for res in results for r in res["metrics"]])
    sanity = pd.DataFrame([r for res in results for r in res["sanity"]])
    summary = pd.DataFrame([r for res in results for r in res["ranking"]])
    if len(summary):
        summary = summary[["map"] + [c for c in summary.columns if c != "map"]]
    wins = []
    if len(metrics):
        ok = metrics[(metrics.status == "ok") & (metrics.output == "orthogonal_distance")]
        for p in ["in_map", *EXTRAPOLATION_PROTOCOLS]:
            sel = ok[ok.protocol == p]
            if len(sel) == 0:
                continue
            best = sel.loc[sel.groupby("map").rms_pct.idxmin()]
            for fam, n in best["family"].value_counts().items():
                wins.append({"protocol": p, "family": fam, "maps_won": int(n), "of_maps": int(sel["map"].nunique())})
    return summary, pd.DataFrame(wins, columns=["protocol", "family", "maps_won", "of_maps"]), metrics, sanity


def summary_markdown(results, summary, wins, settings: dict) -> str:
    import pandas as pd

    from jturbo.lab.report import markdown_table, software_versions

    lines = ["# Model families across maps", ""]
    rows = []
    for res in results:
        rk = pd.DataFrame(res["ranking"])
        if res["error"]:
            rows.append({"map": res["map"], "kind": "–", "lines": "–", "points": "–", "best family": "–",
                         "score": float("nan"), "status": f"ERROR: {res['error']}"})
            continue
        top = rk.iloc[0] if len(rk) else None
        rows.append({"map": res["map"], "kind": res["kind"], "lines": res["n_lines"], "points": res["n_points"],
                     "best family": top.family if top is not None else "–",
                     "score": float(top.score) if top is not None else float("nan"),
                     "status": "ok" if not res["failures"] else f"{len(res['failures'])} failure(s)"})
    lines += ["## Winner per map", "",
              "Best family by score (mean RMS orthogonal distance over the extrapolation protocols, % of the "
              "map's normalised extent; families that failed rank last), see each map's report in `maps/`.", "",
              markdown_table(pd.DataFrame(rows), 2)]
    if len(wins):
        pivot = wins.pivot_table(index="family", columns="protocol", values="maps_won", aggfunc="sum",
                                 fill_value=0).reset_index()
        lines += ["## How often each family wins", "",
                  "Number of maps on which the family has the lowest RMS orthogonal distance, per protocol.", "",
                  markdown_table(pivot, 0)]
    fails = [(res["map"], f) for res in results for f in res["failures"]]
    lines += ["## Failures", ""]
    if not fails and not any(r["error"] for r in results):
        lines.append("None.")
    for res in results:
        if res["error"]:
            lines.append(f"- **{res['map']}**: could not be compared: {res['error']}")
    for name, f in fails:
        lines.append(f"- **{name}** / {f['family']} / {f['protocol']} / {f['what']}: {f['message']}")
    lines += ["", "## Settings", ""] + [f"- {k}: {v}" for k, v in settings.items()]
    lines += ["", "## Software", ""] + [f"- {k}: {v}" for k, v in software_versions().items()]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Compare model families on every map of folders/files.")
    ap.add_argument("inputs", nargs="+", metavar="DIR_OR_FILES", help="map files or folders of map files")
    ap.add_argument("--out", required=True, type=Path, help="new folder for the results")
    ap.add_argument("--families", default="all", help="all | a,b (per map kind; default all)")
    ap.add_argument("--protocols", default="all", help="all | a,b (default all)")
    ap.add_argument("--figures", action="store_true", help="also write every map's figures (slower)")
    ap.add_argument("--no-batch", action="store_true", help="no vmapped batches inside a map")
    ap.add_argument("--workers", type=int, default=1, help="maps compared in parallel processes (default 1)")
    ap.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler address (one task per map)")
    ap.add_argument("--force", action="store_true", help="replace DIR if it exists and is not empty")
    args = ap.parse_args(argv)

    out = args.out
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not args.force:
        print(f"compare_maps: error: {out} exists and is not empty (pass --force to replace it)", file=sys.stderr)
        return 2
    try:
        paths = find_maps(args.inputs)
    except FileNotFoundError as e:
        print(f"compare_maps: error: {e.filename}: {e.strerror}", file=sys.stderr)
        return 2
    if not paths:
        print("compare_maps: error: no map files found", file=sys.stderr)
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.tmp."))
    t0 = time.perf_counter()
    try:
        results = run_all(paths, tmp / "maps", families=args.families, protocols=args.protocols,
                          figures=args.figures, batch=not args.no_batch, workers=args.workers, dask=args.dask)
        summary, wins, metrics, sanity = summary_tables(results)
        from jturbo.lab.report import write_csv

        write_csv(summary, tmp / "summary.csv")
        write_csv(wins, tmp / "wins.csv")
        write_csv(metrics, tmp / "metrics.csv")
        write_csv(sanity, tmp / "sanity.csv")
        settings = {"maps": len(paths), "families": args.families, "protocols": args.protocols,
                    "workers": args.workers, "dask": args.dask, "batch": not args.no_batch,
                    "figures": args.figures, "total time [s]": round(time.perf_counter() - t0, 1)}
        (tmp / "summary.md").write_text(summary_markdown(results, summary, wins, settings), encoding="utf-8")
        os.chmod(tmp, 0o755)
        if out.exists():
            old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old."))
            os.replace(out, old / out.name)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    text = (out / "summary.md").read_text(encoding="utf-8")
    print(text.split("## How often")[0].strip())
    print(f"\nwrote {out} ({len(paths)} maps, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
