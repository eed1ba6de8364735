"""Acceptance 2 of issue 21: gradients of BSFC, brake torque, boost pressure and turbine-outlet temperature
(implicit function theorem through the steady state, :func:`jax.lax.custom_root`) agree with central finite
differences of the solved steady state to 1e-4 relative, at three operating points each of
- the HD diesel with a VGT (vgt_nozzle fit of a SYNTHETIC VGT map): w.r.t. VGT position, EGR rate, start of
  injection and fuel mass;
- the Cursor 8 CNG SI engine with a wastegate: w.r.t. wastegate opening, EGR rate and spark advance.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import engine_setup as es
from jturbo.engine.cylinder import Controls

OUTPUTS = ("bsfc_g_kWh", "torque_Nm", "boost_Pa", "T_turbine_out_K")
FD_BATCH = es.BATCH  # the batch size of the other tests: one compiled solve per model


def _outputs(model):
    def f(c, s):
        o = model.outputs(c, s)
        return jnp.stack([o[k] for k in OUTPUTS])

    return jax.jit(jax.vmap(jax.jacfwd(f)))


def _check(model, base: Controls, speeds, steps: dict):
    n = len(speeds)
    base = Controls(*(np.broadcast_to(np.asarray(v, float), (n,)) for v in base))
    J = _outputs(model)(Controls(*(jnp.asarray(v) for v in base)), jnp.asarray(speeds, float))
    rows = []
    for name, h in steps.items():
        for sign in (1.0, -1.0):
            rows.append(base._replace(**{name: np.asarray(getattr(base, name), float) + sign * h}))
    batch = Controls(*(np.concatenate([np.broadcast_to(getattr(r, f), (n,)) for r in rows]) for f in Controls._fields))
    r = model.solve(batch, np.tile(speeds, len(rows)), pad_to=FD_BATCH)
    assert r.converged.all(), set(r.reason)
    vals = np.stack([r.values[k] for k in OUTPUTS], -1).reshape(len(steps), 2, n, len(OUTPUTS))
    for i, (name, h) in enumerate(steps.items()):
        fd = (vals[i, 0] - vals[i, 1]) / (2 * h)  # (points, outputs)
        ad = np.asarray(getattr(J, name))  # (points, outputs)
        err = np.abs(ad - fd) / np.abs(fd)
        assert np.all(err < 1e-4), (name, ad, fd, err)
        assert np.all(np.abs(fd) > 0), (name, fd)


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
