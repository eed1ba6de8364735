"""Fits per second of the scale-out backends of ``fit_batch_distributed`` (docs/scaling.md).

    python benchmarks/scaling.py [--n 384] [--points 40] [--repeats 5] [--workers 2] [--json]

The same N rational fits y = (k1 + k2 x + k3 x^2) / (k4 - x) (4 parameters, noisy synthetic data with
known parameters, perturbed initial guesses) are solved by every backend:

* ``local``: ``fit_batch`` in this process (one device);
* ``sharded``: the batch split over 2 host CPU devices with ``jax.sharding``, partitioned by
  ``shard_map`` (default) and by a sharded ``jax.jit`` (this script sets
  ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` before importing JAX);
* ``processes``: a spawn pool of 2 JAX worker processes with a shared persistent compilation cache
  (fresh cache directory: the first pool compiles once, a second fresh pool loads from the cache);
* ``dask``: a ``distributed.LocalCluster`` of 2 worker processes with 1 thread each (skipped when
  dask is not installed).

For each backend: start-up time (processes/cluster), the first call (compilation included), the
warm throughput (median over repeats of the compiled call, fits/s) and the largest difference of
the fitted parameters from ``local`` (0 means bitwise identical).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import jturbo  # noqa: E402,F401  (float64)
from jturbo.fitting.distributed import fit_batch_distributed  # noqa: E402
from jturbo.fitting.pool import FitPool  # noqa: E402


def residual(params, data):
    """y = (k1 + k2 x + k3 x^2) / (k4 - x) - y_data (a pole above the data)."""
    x = data["x"]
    return (params["k1"] + params["k2"] * x + params["k3"] * x * x) / (params["k4"] - x) - data["y"]


def problems(n: int, n_points: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = {
        "k1": rng.uniform(0.5, 1.5, n), "k2": rng.uniform(-0.5, 0.5, n),
        "k3": rng.uniform(-0.3, 0.3, n), "k4": rng.uniform(1.3, 1.8, n),
    }
    x = np.tile(np.linspace(0.0, 1.0, n_points), (n, 1))
    y = (t["k1"][:, None] + t["k2"][:, None] * x + t["k3"][:, None] * x * x) / (t["k4"][:, None] - x)
    y = y + 1e-3 * rng.standard_normal(y.shape)
    p0 = {"k1": t["k1"] * 1.15, "k2": t["k2"] + 0.1, "k3": t["k3"] - 0.05, "k4": t["k4"] + 0.08}
    return p0, {"x": x, "y": y}


def max_diff(a, b) -> float:
    return float(max(np.max(np.abs(np.asarray(a.params[k]) - np.asarray(b.params[k]))) for k in a.params))


def measure(call, repeats: int):
    """(first result, first-call seconds, (best, median) warm seconds).

    The best of the repeats is the throughput figure (least disturbed by other load on the machine).
    """
    t0 = time.perf_counter()
    first = call()
    first_s = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        warm.append(time.perf_counter() - t0)
    return first, first_s, (min(warm), statistics.median(warm))


def make_row(backend: str, workers: int, startup_s: float, measured, ref, n: int, **extra) -> dict:
    """One table row from :func:`measure`'s output (``ref``: the local result, None for local itself)."""
    r, first_s, (best_s, median_s) = measured
    return {"backend": backend, "workers": workers, "startup_s": startup_s, "first_call_s": first_s,
            "compile_s": r.timings["compile_s"], "warm_s": best_s, "warm_median_s": median_s, "fits_per_s": n / best_s,
            "max_param_diff": 0.0 if ref is None else max_diff(r, ref), **extra}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=384, help="number of fits")
    ap.add_argument("--points", type=int, default=40, help="points per fit")
    ap.add_argument("--repeats", type=int, default=7, help="warm repeats (best and median reported)")
    ap.add_argument("--workers", type=int, default=2, help="devices / processes / Dask workers")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = ap.parse_args(argv)
    p0, data = problems(args.n, args.points)
    rows = []
    out = {"n_problems": args.n, "n_points": args.points, "n_params": 4, "workers": args.workers,
           "cpu_count": os.cpu_count(), "load_avg_1min_start": os.getloadavg()[0], "jax": jax.__version__,
           "rows": rows}

    m = measure(lambda: fit_batch_distributed(residual, p0, data, backend="local"), args.repeats)
    ref = m[0]
    assert ref.all_converged, ref.summary()
    rows.append(make_row("local", 1, 0.0, m, None, args.n))

    if len(jax.devices()) >= args.workers:
        for part in ("shard_map", "jit"):
            m = measure(lambda: fit_batch_distributed(residual, p0, data, backend="sharded", n_workers=args.workers,
                                                      partitioner=part), args.repeats)
            rows.append(make_row(f"sharded ({part})", args.workers, 0.0, m, ref, args.n))

    cache = tempfile.mkdtemp(prefix="jturbo_jax_cache_")
    try:
        for label in ("processes (empty cache)", "processes (warm cache)"):
            t0 = time.perf_counter()
            with FitPool(args.workers, cache_dir=cache) as pool:
                pool.start()
                startup = time.perf_counter() - t0
                m = measure(lambda: fit_batch_distributed(residual, p0, data, backend="processes", pool=pool),
                            args.repeats)
            t = m[0].timings
            rows.append(make_row(label, args.workers, startup, m, ref, args.n, compile_first_s=t["compile_first_s"],
                                 compile_first_cache=t["compile_first_cache"],
                                 shard_cache=[s["persistent_cache"] for s in t["shards"]],
                                 shard_load_s=[s["compile_s"] for s in t["shards"]]))
    finally:
        shutil.rmtree(cache, ignore_errors=True)

    try:
        import distributed
    except ImportError:
        distributed = None
    if distributed is not None:
        cache = tempfile.mkdtemp(prefix="jturbo_jax_cache_")
        t0 = time.perf_counter()
        try:
            with distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                          dashboard_address=None) as cluster, distributed.Client(cluster) as client:
                client.wait_for_workers(args.workers)
                startup = time.perf_counter() - t0
                m = measure(lambda: fit_batch_distributed(residual, p0, data, backend="dask", client=client,
                                                          cache_dir=cache, compile_first=True), args.repeats)
            rows.append(make_row("dask", args.workers, startup, m, ref, args.n))
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    out["load_avg_1min_end"] = os.getloadavg()[0]

    if args.json:
        json.dump(out, sys.stdout)
        print()
    else:
        print(f"{args.n} fits, 4 parameters, {args.points} points each; {os.cpu_count()} CPUs, "
              f"load average {out['load_avg_1min_start']:.1f} -> {out['load_avg_1min_end']:.1f}")
        head = (f"{'backend':<26}{'workers':>8}{'startup s':>11}{'1st call s':>12}{'compile s':>11}{'warm s':>10}"
                f"{'median s':>10}{'fits/s':>11}{'max |dp|':>10}")
        print(head)
        print("-" * len(head))
        for row in rows:
            print(f"{row['backend']:<26}{row['workers']:>8}{row['startup_s']:>11.2f}{row['first_call_s']:>12.3f}"
                  f"{row['compile_s']:>11.3f}{row['warm_s']:>10.4f}{row['warm_median_s']:>10.4f}"
                  f"{row['fits_per_s']:>11.0f}{row['max_param_diff']:>10.1e}")
        for row in rows:
            if "compile_first_cache" in row:
                print(f"{row['backend']}: compile-first {row['compile_first_s']:.3f} s ({row['compile_first_cache']}); "
                      f"shards {row['shard_cache']} load/compile s {[round(v, 3) for v in row['shard_load_s']]}")
    return out


if __name__ == "__main__":
    main()
