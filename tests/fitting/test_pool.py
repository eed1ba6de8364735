"""Scale-out layer (b): two spawned JAX worker processes with a shared persistent compilation cache.

Checks: results identical to fit_batch in this process (and to the known parameters), the second
worker loads the compiled solve from the disk cache instead of compiling it, a fresh pool on the same
cache directory compiles nothing, and the residual contract is enforced with clear errors.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from jturbo.fitting import FitInputError, fit_batch
from jturbo.fitting.distributed import fit_batch_distributed
from jturbo.fitting.pool import FitPool, fit_batch_processes
from jturbo.fitting.shards import ShardError

from _scaleout_models import bad_shape_residual, case, rational_residual, summary


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("jax_cache"))


@pytest.fixture(scope="module")
def pool(cache_dir):
    with FitPool(2, cache_dir=cache_dir) as p:
        infos = p.start()
        assert len({i["pid"] for i in infos}) == 2 and all(i["x64"] for i in infos)
        yield p


@pytest.fixture(scope="module")
def first_fit(pool):
    """The first fit on the fresh pool and empty cache (one compile, then cache loads)."""
    p0, data, kw, truth = case("masked")
    r = fit_batch_distributed(rational_residual, p0, data, backend="processes", pool=pool, **kw)
    return r, p0, data, kw, truth


def test_identical_to_fit_batch(first_fit):
    r, p0, data, kw, truth = first_fit
    ref = fit_batch(rational_residual, p0, data, **kw)
    got, want = summary(r), summary(ref)
    assert got["n_steps"] == want["n_steps"] and got["termination"] == want["termination"]
    np.testing.assert_allclose(got["cost"], want["cost"], rtol=0, atol=1e-12)
    for k in truth:
        np.testing.assert_allclose(r.params[k], ref.params[k], rtol=1e-12, atol=0)
        np.testing.assert_allclose(r.params[k], truth[k], rtol=1e-8)
    assert r.timings["backend"] == "processes" and r.timings["n_shards"] == 2
    assert [s["n"] for s in r.timings["shards"]] == [2, 1]      # 3 problems: shards of 2, last padded
    # the merged result is an ordinary batched FitResult: indexable and serialisable
    one = r[2]
    assert one.cost == pytest.approx(float(ref.cost[2]), rel=0, abs=1e-12)
    assert json.loads(r.to_json())["timings"]["shards"][1]["n"] == 1


def test_workers_after_the_first_do_not_recompile(first_fit, pool, cache_dir):
    r = first_fit[0]
    t = r.timings
    assert t["compile_first_cache"] == "miss" and t["compile_first_s"] > 0
    verdicts = [s["persistent_cache"] for s in t["shards"]]
    # the compiling worker has the solve in memory; any other worker loaded it from the disk cache
    assert set(verdicts) <= {"memory", "hit"} and "miss" not in verdicts
    # a second call on the open pool: everything in memory, nothing compiled
    p0, data, kw, _ = case("masked")
    r2 = pool.fit_batch(rational_residual, p0, data, **kw)
    assert r2.timings["compile_first_s"] == 0.0
    assert [s["persistent_cache"] for s in r2.timings["shards"]] == ["memory", "memory"]
    np.testing.assert_array_equal(np.asarray(r2.cost), np.asarray(r.cost))


def test_fresh_pool_loads_from_the_cache(first_fit, cache_dir):
    """A new process, same cache dir: the solve compiled by the first pool is loaded, not compiled
    (one worker, to keep the test cheap, and the same 2 shards, i.e. the same compiled shape)."""
    p0, data, kw, truth = case("masked")
    r = fit_batch_processes(rational_residual, p0, data, n_workers=1, n_shards=2, cache_dir=cache_dir, **kw)
    assert r.timings["compile_first_cache"] == "hit"
    assert [s["persistent_cache"] for s in r.timings["shards"]] == ["memory", "memory"]
    assert r.timings["startup_s"] > 0
    np.testing.assert_array_equal(np.asarray(r.cost), np.asarray(first_fit[0].cost))


def _local_residual_factory():
    def nested(params, data):
        return rational_residual(params, data)

    return nested


@pytest.mark.parametrize(
    "fn, match",
    [(lambda p, d: rational_residual(p, d), "lambda"), (_local_residual_factory(), "inside another function")],
)
def test_residual_contract_is_enforced_before_starting(fn, match):
    p0, data, kw, _ = case("plain")
    with pytest.raises(FitInputError, match=match):
        fit_batch_processes(fn, p0, data, n_workers=2)


def test_worker_error_names_the_shard(pool):
    p0, data, kw, _ = case("plain")
    with pytest.raises(ShardError, match=r"lanes 0\.\.2 .*1-D array"):
        pool.fit_batch(bad_shape_residual, p0, data)


def test_unknown_keyword_is_rejected(pool):
    p0, data, kw, _ = case("plain")
    with pytest.raises(FitInputError, match="unknown keyword"):
        pool.fit_batch(rational_residual, p0, data, max_iter=10)


def test_entry_point_validates_arguments():
    p0, data, kw, _ = case("plain")
    with pytest.raises(FitInputError, match="backend must be one of"):
        fit_batch_distributed(rational_residual, p0, data, backend="mpi")
    with pytest.raises(FitInputError, match=r"\['client'\] do not apply to backend 'processes'"):
        fit_batch_distributed(rational_residual, p0, data, backend="processes", client="tcp://127.0.0.1:1")
    with pytest.raises(FitInputError, match="n_workers"):
        fit_batch_distributed(rational_residual, p0, data, backend="local", n_workers=4)
