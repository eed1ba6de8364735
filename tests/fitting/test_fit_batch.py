"""Batch fitting over ragged datasets: buckets, padding masks, per-dataset results."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.fitting import FitInputError, SolverOptions, bucket_size, fit_ragged, least_squares, pad_to_bucket

TRUTHS = [{"a": 2.0, "k": 1.3}, {"a": 1.0, "k": 0.4}, {"a": 3.5, "k": 2.2}]
SIZES = [20, 27, 31]


def res_decay(p, d):
    x, y = d
    return p["a"] * jnp.exp(-p["k"] * x) - y


def _datasets():
    out = []
    for t, n in zip(TRUTHS, SIZES):
        x = np.linspace(0.0, 3.0, n)
        y = t["a"] * np.exp(-t["k"] * x) + 0.01 * np.random.default_rng(n).standard_normal(n)
        out.append((x, y))
    return out


def test_bucket_size_and_padding():
    assert bucket_size(20, (16, 32, 64)) == 32 and bucket_size(32, (16, 32)) == 32
    with pytest.raises(FitInputError, match="exceed the largest bucket"):
        bucket_size(100, (16, 32))
    (x, y), mask = pad_to_bucket((np.arange(5.0), np.arange(5.0) * 2), 8)
    np.testing.assert_array_equal(x, [0, 1, 2, 3, 4, 4, 4, 4])  # edge padding keeps residuals finite
    np.testing.assert_array_equal(mask, [1, 1, 1, 1, 1, 0, 0, 0])
    with pytest.raises(FitInputError, match="more than the bucket size"):
        pad_to_bucket((np.arange(9.0),), 8)


def test_ragged_datasets_fit_in_one_bucket_and_equal_unpadded_fits():
    data = _datasets()
    results = fit_ragged(res_decay, {"a": 1.0, "k": 1.0}, data, buckets=(32, 64))
    assert [r.n_residuals for r in results] == SIZES
    assert [r.dof for r in results] == [n - 2 for n in SIZES]
    assert all(r.timings["bucket"] == 32 for r in results)
    assert all(r.converged for r in results)
    for r, t in zip(results, TRUTHS):
        for k, v in t.items():
            assert abs(float(r.params[k]) - v) <= 3 * float(r.param_std[k])
    # the padded, masked fit is the fit of the unpadded data
    ref = least_squares(res_decay, {"a": 1.0, "k": 1.0}, data[1])
    for k in ("a", "k"):
        assert float(results[1].params[k]) == pytest.approx(float(ref.params[k]), rel=1e-9)
    assert results[1].sigma2 == pytest.approx(ref.sigma2, rel=1e-9)
    np.testing.assert_allclose(results[1].covariance, ref.covariance, rtol=1e-7)
    # a second ragged call with the same bucket reuses the compiled batch
    again = fit_ragged(res_decay, {"a": 1.1, "k": 0.9}, data, buckets=(32, 64))
    assert again[0].timings["cache_hit"]


def test_work_queue_equals_plain_vmapped_while_loop_lane_by_lane():
    """LM batches larger than queue_width run as a work queue; every lane must be identical to the
    plain vmapped while loop (queue_width=0), including lanes stopped by max_steps, with shared data."""
    from jturbo.fitting import fit_batch

    x, y = _datasets()[2]
    rng = np.random.default_rng(7)
    B = 70
    p0 = {"a": rng.uniform(0.2, 6.0, B), "k": rng.uniform(0.05, 5.0, B)}
    q = fit_batch(res_decay, p0, (x, y), data_in_axes=None, options=SolverOptions(max_steps=8))
    v = fit_batch(res_decay, p0, (x, y), data_in_axes=None,
                  options=SolverOptions(max_steps=8, method_options={"queue_width": 0}))
    assert set(q.termination) >= {"max_steps"} and np.any(q.converged)
    assert q.termination == v.termination
    np.testing.assert_array_equal(q.n_steps, v.n_steps)
    for k in ("a", "k"):
        np.testing.assert_allclose(q.params[k], v.params[k], rtol=1e-13, atol=0)
    np.testing.assert_allclose(q.cost, v.cost, rtol=1e-13)
