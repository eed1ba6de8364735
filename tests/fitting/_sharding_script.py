"""Run by tests/fitting/test_sharding.py in a fresh process with two host CPU devices.

XLA_FLAGS=--xla_force_host_platform_device_count=2 must be set by the caller before JAX starts
(the pytest process has already initialised JAX with one device). Prints one JSON object: per case,
the sharded result summary and the number of devices that held the output.
"""

import json
import sys

import jax

import jturbo  # noqa: F401  (float64)
from jturbo.fitting.distributed import fit_batch_distributed
from jturbo.fitting.sharding import ShardingUnsafeError

from _scaleout_models import CASES, case, linear_problems, linear_residual, rational_residual, summary


def main() -> None:
    out = {"n_devices": len(jax.devices()), "platform": jax.devices()[0].platform, "cases": {}}
    for name in CASES:
        p0, data, kw, _ = case(name)
        r = fit_batch_distributed(rational_residual, p0, data, backend="sharded", n_workers=2, **kw)
        out["cases"][name] = dict(summary(r), devices_used=r.timings["devices_used"],
                                  padded_batch=r.timings["padded_batch"],
                                  covariance_stage=r.timings["covariance_stage"])
    # the alternative partitioner (sharded jax.jit) on the padded case
    p0, data, kw, _ = case("plain")
    r = fit_batch_distributed(rational_residual, p0, data, backend="sharded", n_workers=2, partitioner="jit", **kw)
    out["jit_plain"] = dict(summary(r), devices_used=r.timings["devices_used"])
    # 17 free parameters: the LM step uses LAPACK's Cholesky, which must be refused (it can deadlock)
    p0, data, _ = linear_problems()
    try:
        fit_batch_distributed(linear_residual, p0, data, backend="sharded", n_workers=2)
        out["unsafe"] = None
    except ShardingUnsafeError as exc:
        out["unsafe"] = str(exc)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
