"""Scale-out layer (a): the batch split over two local (host CPU) devices gives the one-device result.

The two-device run happens in a subprocess (XLA_FLAGS=--xla_force_host_platform_device_count=2 set
before JAX starts there); this process, which has one device, computes the fit_batch reference at
the same time. Truth: noise-free synthetic data with known parameters.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jturbo.fitting import FitInputError, fit_batch
from jturbo.fitting.sharding import fit_batch_sharded, local_mesh

from _scaleout_models import CASES, case, rational_residual, summary

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def two_device_run():
    """Start the two-device subprocess, compute the one-device references meanwhile."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    proc = subprocess.Popen([sys.executable, str(HERE / "_sharding_script.py")], env=env, cwd=str(HERE),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    refs = {}
    for name in CASES:
        p0, data, kw, truth = case(name)
        refs[name] = (fit_batch(rational_residual, p0, data, **kw), truth)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr[-3000:]
    return json.loads(stdout), refs


def test_two_devices_really_used(two_device_run):
    out, _ = two_device_run
    assert out["n_devices"] == 2 and out["platform"] == "cpu"
    for name in CASES:
        assert out["cases"][name]["devices_used"] == 2
    assert out["cases"]["plain"]["padded_batch"] == 6   # 5 problems padded with one dummy
    assert out["cases"]["masked"]["padded_batch"] == 4
    # two host CPU devices: solve sharded, covariance on one device (custom calls would deadlock)
    assert all(out["cases"][n]["covariance_stage"] == "one device" for n in CASES)


def test_custom_calls_on_several_cpu_devices_are_refused(two_device_run):
    out, _ = two_device_run
    assert out["unsafe"] is not None and "lapack" in out["unsafe"] and "backend='processes'" in out["unsafe"]


@pytest.mark.parametrize("name", CASES + ("jit_plain",))
def test_sharded_equals_one_device(two_device_run, name):
    out, refs = two_device_run
    if name == "jit_plain":
        (ref, truth), got = refs["plain"], out["jit_plain"]
        assert got["devices_used"] == 2
    else:
        (ref, truth), got = refs[name], out["cases"][name]
    want = summary(ref)
    assert got["n_steps"] == want["n_steps"]
    assert got["termination"] == want["termination"]
    np.testing.assert_allclose(got["cost"], want["cost"], rtol=0, atol=1e-12)
    for k in truth:
        np.testing.assert_allclose(got["params"][k], want["params"][k], rtol=1e-12, atol=0)
        np.testing.assert_allclose(got["param_std"][k], want["param_std"][k], rtol=1e-9, atol=1e-15)
        # independent truth: noise-free data, known parameters (masked points ignored)
        np.testing.assert_allclose(got["params"][k], truth[k], rtol=1e-8, atol=1e-10)
    assert all(t in ("gtol", "rtol", "step") for t in got["termination"])


def test_one_device_mesh_in_this_process():
    p0, data, kw, truth = case("plain")
    r = fit_batch_sharded(rational_residual, p0, data, devices=1, **kw)
    ref = fit_batch(rational_residual, p0, data, **kw)
    assert r.timings["n_devices"] == 1 and r.timings["padded_batch"] == 5
    for k in truth:
        np.testing.assert_array_equal(r.params[k], ref.params[k])
        np.testing.assert_allclose(r.params[k], truth[k], rtol=1e-8)


def test_too_many_devices_is_a_clear_error():
    with pytest.raises(FitInputError, match="xla_force_host_platform_device_count"):
        local_mesh(64)
