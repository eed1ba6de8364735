"""jturbo.compressor.base: predictions padded and chunked to one compiled shape give the values of
the family's pure functions evaluated directly, op by op (equal to rounding: XLA fuses the compiled
program differently), whatever the chunking and padding."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jturbo  # noqa: F401  (float64)
from jturbo.compressor import fitted as base  # the fitted model and its prediction padding
from jturbo.compressor.base import CompressorFit
from jturbo.compressor.canova import Canova
from jturbo.compressor.scales import scales_for
from jturbo.io import read_map
from testpaths import CANONICAL


@pytest.fixture(scope="module")
def fit():
    m = read_map(CANONICAL / "gt35v_compressor.csv")
    fam = Canova()
    scales, _ = scales_for(m)
    return CompressorFit(fam, fam.init_params(m, scales), scales, "II")


@pytest.mark.parametrize("n", [1, 51, base.PREDICT_CHUNK, base.PREDICT_CHUNK + 1, 3 * base.PREDICT_CHUNK - 7,
                               base.PREDICT_CHUNK * base.PREDICT_CHUNKS + 5])
def test_chunked_predictions_equal_the_direct_evaluation(fit, n):
    rng = np.random.default_rng(n)
    speed = rng.uniform(40000.0, 140000.0, n)
    flow = rng.uniform(0.02, 0.4, n)
    direct_pr = jax.vmap(fit.family.pressure_ratio, in_axes=(None, None, 0, 0))(
        fit.params, fit.scales, jnp.asarray(speed), jnp.asarray(flow))
    direct_hi = jax.vmap(fit.family.flow_limits, in_axes=(None, None, 0))(fit.params, fit.scales, jnp.asarray(speed))[1]
    np.testing.assert_allclose(fit.predict_pressure_ratio(speed, flow), np.asarray(direct_pr), rtol=1e-12)
    np.testing.assert_allclose(fit.flow_limits(speed)[1], np.asarray(direct_hi), rtol=1e-12)


def test_shapes_are_kept_and_empty_input_gives_empty_output(fit):
    s = np.full((3, 4), 90000.0)
    q = np.linspace(0.1, 0.3, 12).reshape(3, 4)
    assert fit.predict_pressure_ratio(s, q).shape == (3, 4)
    assert fit.predict_pressure_ratio(np.zeros(0), np.zeros(0)).shape == (0,)
    lo, hi = fit.flow_limits(np.zeros(0))
    assert lo.shape == hi.shape == (0,)


def test_one_compiled_shape_serves_every_call_up_to_the_chunked_range():
    sizes = {base._predict_bucket(n) // base.PREDICT_CHUNK for n in (1, 300, 4096)}
    assert sizes == {1}
    assert base._predict_bucket(5000) == 2 * base.PREDICT_CHUNK
    big = base.PREDICT_CHUNK * base.PREDICT_CHUNKS + 1  # beyond the chunked range: the next bucket
    assert base._predict_bucket(big) == min(b for b in base.PREDICT_BUCKETS if b >= big)
