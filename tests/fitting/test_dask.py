"""Scale-out layer (c): Dask distributed, a LocalCluster of 2 worker processes (1 thread each).

Checks: results identical to fit_batch in this process (and to the known parameters) with the
client given as a Client, a cluster object and a scheduler address; clear errors without a client,
without dask installed, and for Slurm without dask-jobqueue.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

distributed = pytest.importorskip(
    "distributed", reason="dask.distributed is not installed (optional extra: pip install 'jturbo[cluster]')"
)

from jturbo.fitting import FitInputError, fit_batch  # noqa: E402
from jturbo.fitting.cluster import connect, slurm_cluster  # noqa: E402
from jturbo.fitting.distributed import fit_batch_distributed  # noqa: E402
from jturbo.fitting.shards import BackendUnavailableError  # noqa: E402

from _scaleout_models import case, rational_residual, summary  # noqa: E402


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  local_directory=str(tmp_path_factory.mktemp("dask"))) as c:
        yield c


@pytest.fixture(scope="module")
def client(cluster):
    with distributed.Client(cluster, set_as_default=False) as cl:
        cl.wait_for_workers(2, timeout=120)
        yield cl


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("jax_cache"))


@pytest.fixture(scope="module")
def dask_fit(client, cache_dir):
    p0, data, kw, truth = case("plain")
    r = fit_batch_distributed(rational_residual, p0, data, backend="dask", client=client, cache_dir=cache_dir,
                              compile_first=True, **kw)
    return r, p0, data, kw, truth


def test_identical_to_fit_batch(dask_fit):
    r, p0, data, kw, truth = dask_fit
    ref = fit_batch(rational_residual, p0, data, **kw)
    got, want = summary(r), summary(ref)
    assert got["n_steps"] == want["n_steps"] and got["termination"] == want["termination"]
    np.testing.assert_allclose(got["cost"], want["cost"], rtol=0, atol=1e-12)
    for k in truth:
        np.testing.assert_allclose(r.params[k], ref.params[k], rtol=1e-12, atol=0)
        np.testing.assert_allclose(got["param_std"][k], want["param_std"][k], rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(r.params[k], truth[k], rtol=1e-8)
    t = r.timings
    assert t["backend"] == "dask" and t["n_workers"] == 2 and t["n_shards"] == 2
    assert len({s["pid"] for s in t["shards"]}) >= 1 and [s["n"] for s in t["shards"]] == [3, 2]
    # one worker compiled; the shards then ran from memory or from the shared disk cache
    assert all(s["persistent_cache"] in ("memory", "hit") for s in t["shards"])


def test_cluster_object_and_address(dask_fit, cluster, cache_dir):
    """New clients on the same workers: the compiled solve is reused from memory, same numbers."""
    r, p0, data, kw, _ = dask_fit
    for target in (cluster, cluster.scheduler_address):
        r2 = fit_batch_distributed(rational_residual, p0, data, backend="dask", client=target,
                                   cache_dir=cache_dir, **kw)
        assert [s["persistent_cache"] for s in r2.timings["shards"]] == ["memory", "memory"]
        np.testing.assert_array_equal(np.asarray(r2.cost), np.asarray(r.cost))
        for k in r.params:
            np.testing.assert_array_equal(r2.params[k], r.params[k])


def test_function_shipped_by_value_is_compiled_once_per_worker(dask_fit, client, cache_dir):
    """A residual pickled by value (as from a notebook) is one object per worker across tasks."""
    import cloudpickle

    import _scaleout_models

    r, p0, data, kw, _ = dask_fit
    cloudpickle.register_pickle_by_value(_scaleout_models)
    try:
        calls = [fit_batch_distributed(rational_residual, p0, data, backend="dask", client=client,
                                       cache_dir=cache_dir, **kw) for _ in range(2)]
    finally:
        cloudpickle.unregister_pickle_by_value(_scaleout_models)
    # first call: a new function object in the workers (traced; the executable comes from the disk
    # cache, the HLO being the same); second call: the same object, so the in-memory cache hits
    assert all(s["persistent_cache"] in ("hit", "memory") for s in calls[0].timings["shards"])
    assert [s["persistent_cache"] for s in calls[1].timings["shards"]] == ["memory", "memory"]
    for c in calls:
        np.testing.assert_array_equal(np.asarray(c.cost), np.asarray(r.cost))


def test_no_client_is_a_clear_error():
    p0, data, kw, _ = case("plain")
    with pytest.raises(FitInputError, match="scheduler address"):
        fit_batch_distributed(rational_residual, p0, data, backend="dask")


def test_dask_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)   # import distributed -> ImportError
    p0, data, kw, _ = case("plain")
    with pytest.raises(BackendUnavailableError, match=r"jturbo\[cluster\]"):
        fit_batch_distributed(rational_residual, p0, data, backend="dask", client="tcp://127.0.0.1:1")
    with pytest.raises(BackendUnavailableError):
        connect("tcp://127.0.0.1:1")


@pytest.mark.skipif(importlib.util.find_spec("dask_jobqueue") is not None, reason="dask-jobqueue is installed")
def test_slurm_without_jobqueue_is_a_clear_error():
    with pytest.raises(BackendUnavailableError, match="dask-jobqueue"):
        slurm_cluster(cores=1, memory="1GB")
