"""The MLP's batched solver (jturbo.compressor.mlp_lm, mlp_search): analytic Jacobian and successive halving.

Truth: forward-mode autodiff of the residual (Jacobian); the engine's own Levenberg–Marquardt batch
(jturbo.fitting.fit_batch on the family's residual) for the solver; a one-stage run of the same program for
the halving bookkeeping.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from testpaths import CANONICAL

import jturbo
from jturbo.compressor import mlp, mlp_lm, mlp_search
from jturbo.compressor.scales import scales_for
from jturbo.fitting import fit_batch
from jturbo.fitting import termination as T

TOL = {"pr": 0.005, "eff": 0.015, "flow": 0.02}


@pytest.fixture(scope="module")
def gt35v():
    return jturbo.read_map(CANONICAL / "gt35v_compressor.csv")


def _setup(m, family, direction):
    p0 = family.init_params(m, scales_for(m)[0])
    U, aux = mlp_search.point_data(m, direction, p0["flow"], TOL)
    lo, hi = family._theta_bounds(p0)
    return p0, U, aux, lo, hi


@pytest.mark.parametrize("direction, activation, hidden", [("II", "tanh", 4), ("II", "sigmoid", 3), ("I", "tanh", 3)])
def test_analytic_jacobian_equals_autodiff(gt35v, direction, activation, hidden):
    cls = mlp.CompressorMLP if direction == "II" else mlp.CompressorMLPModel1
    fam = cls(hidden=hidden, activation=activation)
    p0, U, aux, lo, hi = _setup(gt35v, fam, direction)
    x = jnp.asarray(mlp_search.make_starts(mlp_lm.join(p0["flow"]), lo, hi, 2, seed=1)[1])
    out_fn = mlp_search.out_ii if direction == "II" else mlp_search.out_i
    aux = {k: jnp.asarray(v) for k, v in dict(aux, lane_w=0.3).items()}
    shape = (2, hidden, fam.n_outputs)
    U = jnp.asarray(U)
    r, J = jax.jit(lambda t: mlp_lm.rows_and_jacobian(t, U, out_fn, aux, *shape, activation))(x)
    J_ad = jax.jit(jax.jacfwd(lambda t: mlp_lm.rows_only(t, U, out_fn, aux, *shape, activation)))(x)
    np.testing.assert_allclose(J, J_ad, rtol=1e-10, atol=1e-13)
    # and the rows are the family's own residual (same layout, same numbers)
    flow = dict(mlp_lm.split(x, *shape), ref=jnp.asarray(p0["flow"]["ref"]),
                line_end=jnp.asarray(p0["flow"]["line_end"]))
    data = {k: jnp.asarray(v) for k, v in mlp._padded(gt35v, 0.3).items()}
    own = mlp._RESIDUALS[(direction, False, activation)](flow, data)
    np.testing.assert_allclose(r, own, rtol=1e-12, atol=1e-14)
    # the solver's structured normal equations are [J r]^T [J r] of that Jacobian (no J formed)
    rr, JtJ, Jtr = jax.jit(lambda t: mlp_lm.normal_equations(t, U, out_fn, aux, *shape, activation))(x)
    scale = float(np.max(np.abs(J.T @ J)))
    np.testing.assert_allclose(JtJ, J.T @ J, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(Jtr, J.T @ r, rtol=0, atol=1e-13 * float(np.max(np.abs(J.T @ r))))
    assert float(rr) == pytest.approx(float(r @ r), rel=1e-13)


@pytest.fixture(scope="module")
def model1(gt35v):
    fam = mlp.CompressorMLPModel1(hidden=3)
    p0, U, aux, lo, hi = _setup(gt35v, fam, "I")
    X0 = mlp_search.make_starts(mlp_lm.join(p0["flow"]), lo, hi, 8, seed=3)
    return fam, p0, U, aux, X0


def test_one_stage_equals_the_engine_levenberg_marquardt(gt35v, model1):
    fam, p0, U, aux, X0 = model1
    steps = 12
    lanes = mlp_search.halving_search("I", (2, 3, 1), "tanh", X0, U, aux, None, ((8, steps),), rtol=1e-5)
    starts = [dict(mlp_lm.split(x, 2, 3, 1), ref=p0["flow"]["ref"], line_end=p0["flow"]["line_end"]) for x in X0]
    batch = fit_batch(mlp.residual_i_tanh, jax.tree_util.tree_map(lambda *a: np.stack(a), *starts),
                      {k: jnp.asarray(v) for k, v in mlp._padded(gt35v).items()}, data_in_axes=None,
                      free=fam.free_mask(p0["flow"]), max_steps=steps, rtol=1e-5, covariance=False)
    np.testing.assert_array_equal(lanes["n_steps"], batch.n_steps)
    np.testing.assert_allclose(lanes["cost"], batch.cost, rtol=1e-6)
    theta = np.stack([mlp_lm.join(batch[i].params) for i in range(8)])
    np.testing.assert_allclose(lanes["x"], theta, rtol=1e-5, atol=1e-8)


def test_halving_keeps_the_best_scored_lanes(model1):
    fam, p0, U, aux, X0 = model1
    one = mlp_search.halving_search("I", (2, 3, 1), "tanh", X0, U, aux, None, ((8, 12),), rtol=1e-5)  # compiled above
    three = mlp_search.halving_search("I", (2, 3, 1), "tanh", X0, U, aux, None, ((8, 12), (3, 6), (1, 200)),
                                      rtol=1e-5)
    # stage 1 of the halving run is the one-stage run; its 3 best scores continue, the best of them alone
    dropped = three["stage"] == 0
    assert int(np.sum(dropped)) == 5
    np.testing.assert_allclose(three["x"][dropped], one["x"][dropped], rtol=1e-12)
    survivors = set(np.argsort(one["score"])[:3].tolist())
    assert set(np.flatnonzero(three["stage"] >= 1).tolist()) == survivors
    assert int(np.sum(three["stage"] == 2)) == 1 and int(three["final"][0]) in survivors
    s_rms = np.sqrt(np.mean(three["residuals"][:, : aux["q"].size] ** 2, axis=1) * aux["q"].size / aux["n"])
    np.testing.assert_allclose(three["score"], s_rms / TOL["flow"], rtol=1e-12)
    k = int(three["final"][0])
    assert three["cost"][k] <= one["cost"][k] and three["n_steps"][k] > 18
    assert np.all(three["n_steps"][three["stage"] == 1] <= 18)
    assert three["termination_code"][k] in T.CONVERGED


def test_polish_pressure_ratio_has_the_autodiff_derivative(gt35v):
    # the physics polish's residual (custom JVP of the penalties' pressure ratio) against forward-mode autodiff of
    # the family's penalised residual along a random direction of the fitted coefficients (ref, line_end fixed)
    fam = mlp.CompressorMLP()
    p0, U, aux, lo, hi = _setup(gt35v, fam, "II")
    x = mlp_search.make_starts(mlp_lm.join(p0["flow"]), lo, hi, 2, seed=5)[1]
    net = {k: jnp.asarray(v) for k, v in mlp_lm.split(jnp.asarray(x), 2, 4, 2).items()}
    const = {"ref": jnp.asarray(p0["flow"]["ref"]), "line_end": jnp.asarray(p0["flow"]["line_end"])}
    data = dict({k: jnp.asarray(v) for k, v in mlp._padded(gt35v, 0.3).items()}, grid=fam._grid(gt35v),
                weight=jnp.asarray(3.0))
    rng = np.random.default_rng(2)
    direction = {k: jnp.asarray(rng.standard_normal(np.shape(v))) for k, v in net.items()}
    out = {name: jax.jit(lambda n, d, f=f: jax.jvp(lambda t: f(dict(t, **const), data), (n,), (d,)))(net, direction)
           for name, f in (("autodiff", mlp.residual_ii_physics_tanh), ("polish", mlp.residual_ii_polish_tanh))}
    np.testing.assert_allclose(out["polish"][0], out["autodiff"][0], rtol=1e-12, atol=1e-14)  # same values
    assert float(jnp.max(jnp.abs(out["autodiff"][1]))) > 1e-3  # the penalties are active at this start
    np.testing.assert_allclose(out["polish"][1], out["autodiff"][1], rtol=1e-9, atol=1e-12)
