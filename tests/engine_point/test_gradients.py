"""Acceptance 2 of issue 21: gradients of BSFC, brake torque, boost pressure and turbine-outlet temperature
(implicit function theorem through the steady state, :func:`jax.lax.custom_root`) agree with central finite
differences of the solved steady state to 1e-4 relative, at three operating points each of
- the HD diesel with a VGT (vgt_nozzle fit of a SYNTHETIC VGT map): w.r.t. VGT position, EGR rate, start of
  injection and fuel mass;
- the Cursor 8 CNG SI engine with a wastegate: w.r.t. wastegate opening, EGR rate and spark advance.

One compiled program per model: a vmapped ``jax.jvp`` of the solved outputs, called once on a batch that
holds the base points with one unit tangent each (the derivatives) and the base points +- h along each
control with a zero tangent (their primal values are the finite differences' samples). No Jacobian of a
vmapped solve (``jacfwd`` over all six controls) and no second program for the FD solves.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import engine_setup as es
from jturbo.engine.cylinder import Controls

OUTPUTS = ("bsfc_g_kWh", "torque_Nm", "boost_Pa", "T_turbine_out_K")


def _jvp_program(model):
    def f(c, s, dc):
        def g(cc):
            o = model.outputs(cc, s)
            return jnp.concatenate([jnp.stack([o[k] for k in OUTPUTS]), o["residuals"]])

        return jax.jvp(g, (c,), (dc,))

    return jax.jit(jax.vmap(f))


def _check(model, base: Controls, speeds, steps: dict):
    n, m = len(speeds), len(steps)
    base = Controls(*(np.broadcast_to(np.asarray(v, float), (n,)) for v in base))
    zero = Controls(*(np.zeros(n) for _ in Controls._fields))
    rows, tangents = [], []
    for name in steps:  # m blocks of n: base, tangent e_name
        rows.append(base)
        tangents.append(zero._replace(**{name: np.ones(n)}))
    for name, h in steps.items():  # 2 m blocks of n: base +- h e_name, zero tangent
        for sign in (1.0, -1.0):
            rows.append(base._replace(**{name: getattr(base, name) + sign * h}))
            tangents.append(zero)
    cat = lambda rs: Controls(*(jnp.asarray(np.concatenate([getattr(r, f) for r in rs])) for f in Controls._fields))  # noqa: E731
    y, dy = _jvp_program(model)(cat(rows), jnp.asarray(np.tile(speeds, len(rows)), float), cat(tangents))
    y, dy = np.asarray(y).reshape(3 * m, n, -1), np.asarray(dy).reshape(3 * m, n, -1)
    k = len(OUTPUTS)
    res = y[..., k:]
    assert np.all(np.isfinite(res)) and np.max(np.abs(res)) <= model.tol, np.max(np.abs(res), axis=-1)
    for i, (name, h) in enumerate(steps.items()):
        ad = dy[i, :, :k]  # (points, outputs)
        fd = (y[m + 2 * i, :, :k] - y[m + 2 * i + 1, :, :k]) / (2 * h)
        assert np.all(np.abs(fd) > 0), (name, fd)
        err = np.abs(ad - fd) / np.abs(fd)
        assert np.all(err < 1e-4), (name, ad, fd, err)


def test_vgt_diesel_gradients_match_finite_differences():
    m = es.vgt_diesel_model()
    base = Controls(fuel_mg=np.array([100.63, 60.0, 80.0]), timing_deg=np.array([-8.0, -6.0, -10.0]),
                    egr_rate=np.array([0.1, 0.15, 0.05]), vgt=np.array([0.6, 0.5, 0.65]))  # off the map's vane nodes (0.1, 0.4, 0.7, 1): its efficiency has a kink there
    _check(m, base, np.array([1500.0, 1500.0, 1300.0]),
           {"vgt": 1e-4, "egr_rate": 1e-4, "timing_deg": 1e-3, "fuel_mg": 1e-2})


def test_si_wastegate_gradients_match_finite_differences():
    m = es.si_model()
    base = Controls(timing_deg=np.array([20.0, 25.0, 18.0]), egr_rate=np.array([0.05, 0.1, 0.02]),
                    wastegate=np.array([0.33, 0.25, 0.4]), lambda_=1.0)
    _check(m, base, np.array([1500.0, 1500.0, 1700.0]), {"wastegate": 1e-4, "egr_rate": 1e-4, "timing_deg": 1e-3})
