"""Issue 21 (c): the predictive multi-zone diesel cycle (issue 20) as the cylinder model of the operating point
(:class:`jturbo.engine.multizone_cylinder.MultiZoneDiesel`) on the HD diesel of engine_setup.

Fast test (every run): the operating point's own residuals (:meth:`OperatingPointModel.evaluate`) with the
multi-zone cylinder inside, and one compiled program, ``jax.jacfwd`` of (residuals, outputs) w.r.t.
(log-unknowns, fuel, SOI). A host-side Newton on it, started from the Wiebe model's steady state, closes every
balance to the model's 1e-10; the implicit-function-theorem gradients of BSFC, torque, boost and
turbine-outlet temperature w.r.t. fuel and SOI, ``d out/dc = J_oc - J_oy J_ry^-1 J_rc`` from that one
Jacobian, agree with central finite differences of the re-solved steady state to 1e-4 relative. One
compilation of the cycle's forward derivative (the fully compiled vmapped solve holds several copies of the
cycle and takes minutes to compile: that path is the ``manual`` test below). The cycle runs with one pulse,
one parcel and 2 deg RK4 steps (the derivatives are those of this discrete model; FD checks the same).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import engine_setup as es
from jturbo.engine.cylinder import Controls
from jturbo.engine.inputs import CycleConfig
from jturbo.engine.multizone_cylinder import MultiZoneDiesel
from jturbo.engine.operating_point import OperatingPointModel


OUTPUTS = ("bsfc_g_kWh", "torque_Nm", "boost_Pa", "T_turbine_out_K")
FUEL, SOI, SPEED = 100.63, -8.0, 1500.0
STEPS = (1e-2, 1e-3)  # fuel [mg], SOI [deg]
CYLINDER = MultiZoneDiesel(config=CycleConfig(n_pulses=1, n_axial=1, n_radial=1, step_deg=2.0))


def _model():
    base = es.diesel_model()
    e, _ = es.hd_engine()
    return OperatingPointModel(e, CYLINDER, base.compressor, base.turbine, base.air, friction=base.friction)


def _jacobian_program(model):
    def f(z):
        r, out = model.evaluate(z[:5], Controls(fuel_mg=z[5], timing_deg=z[6]), SPEED)
        v = jnp.concatenate([r, jnp.stack([out[k] for k in OUTPUTS])])
        return v, v

    return jax.jit(jax.jacfwd(f, has_aux=True))


def _newton(lin, y, fuel, soi, tol, max_iter=25):
    """Damped Newton on the 5 residuals with the compiled (Jacobian, values); returns (y, J, v)."""
    z = lambda y: jnp.concatenate([jnp.asarray(y), jnp.array([fuel, soi])])  # noqa: E731
    J, v = (np.asarray(a) for a in lin(z(y)))
    for _ in range(max_iter):
        r = v[:5]
        if np.all(np.isfinite(r)) and np.max(np.abs(r)) <= tol:
            return y, J, v
        d = -np.linalg.solve(J[:5, :5], r)
        d *= min(1.0, 0.5 / np.max(np.abs(d)))
        a = 1.0
        while True:
            Jn, vn = (np.asarray(b) for b in lin(z(y + a * d)))
            if (np.all(np.isfinite(vn[:5])) and np.sum(vn[:5] ** 2) <= (1 - 1e-4 * a) * np.sum(r**2)) or a < 1e-3:
                break
            a *= 0.5
        y, J, v = y + a * d, Jn, vn
    raise AssertionError(f"no convergence: residuals {v[:5]}")


@pytest.fixture(scope="module")
def solved():
    model = _model()
    start = es.diesel_model().solve(Controls(fuel_mg=np.array([FUEL]), timing_deg=SOI), np.array([SPEED]),
                                    pad_to=es.BATCH)
    assert start.converged[0]
    y0 = np.log([start.values[k][0] for k in ("turbo_rpm", "boost_Pa", "p_exhaust_Pa", "T_ivc_K", "residual_fraction")])
    lin = _jacobian_program(model)
    y, J, v = _newton(lin, y0, FUEL, SOI, model.tol)
    fd = []
    for i, h in enumerate(STEPS):
        pair = []
        for sign in (1.0, -1.0):
            f, s = FUEL + sign * h * (i == 0), SOI + sign * h * (i == 1)
            pair.append(_newton(lin, y, f, s, model.tol)[2][5:])
        fd.append((pair[0] - pair[1]) / (2 * h))
    return model, y0, y, J, v, np.asarray(fd)


def test_multizone_operating_point_converges_with_closed_balances(solved):
    model, y0, y, J, v, _ = solved
    assert np.max(np.abs(v[:5])) <= model.tol
    bsfc, torque, boost, T_out = v[5:]
    # a heavy-duty diesel at full load (the data set: 1.73 bar, 224 g/kWh, 772 N m); the multi-zone cycle is
    # not tuned to it, so only the physical range is asserted, and that it is a different cylinder than Wiebe's
    assert 1.2e5 < boost < 3.5e5 and 150.0 < bsfc < 320.0 and 400.0 < torque < 1200.0 and 500.0 < T_out < 1000.0
    assert np.max(np.abs(y - y0)) > 1e-3


def test_multizone_gradients_match_finite_differences(solved):
    model, y0, y, J, v, fd = solved
    J_ry, J_rc, J_oy, J_oc = J[:5, :5], J[:5, 5:], J[5:, :5], J[5:, 5:]
    ad = (J_oc - J_oy @ np.linalg.solve(J_ry, J_rc)).T  # (controls, outputs)
    assert np.all(np.abs(fd) > 0), fd
    err = np.abs(ad - fd) / np.abs(fd)
    assert np.all(err < 1e-4), (ad, fd, err)


@pytest.mark.manual
def test_multizone_compiled_solve_and_custom_root_gradients():
    """The fully compiled path: :meth:`OperatingPointModel.outputs` (start scan, Newton in ``lax.while_loop``,
    ``custom_root``) with the multi-zone cylinder, as a vmapped ``jax.jvp``; the same point and tolerances."""
    model = _model()

    def f(c, s, dc):
        def g(cc):
            o = model.outputs(cc, s)
            return jnp.concatenate([jnp.stack([o[k] for k in OUTPUTS]), o["residuals"]])

        return jax.jvp(g, (c,), (dc,))

    base = Controls(fuel_mg=FUEL, timing_deg=SOI)
    zero = Controls(*(0.0 for _ in Controls._fields))
    rows = [base, base, base._replace(fuel_mg=FUEL + STEPS[0]), base._replace(fuel_mg=FUEL - STEPS[0]),
            base._replace(timing_deg=SOI + STEPS[1]), base._replace(timing_deg=SOI - STEPS[1])]
    tangents = [zero._replace(fuel_mg=1.0), zero._replace(timing_deg=1.0)] + [zero] * 4
    stack = lambda rs: Controls(*(jnp.asarray([getattr(r, k) for r in rs], float) for k in Controls._fields))  # noqa: E731
    y, dy = (np.asarray(a) for a in jax.jit(jax.vmap(f))(stack(rows), jnp.full(6, SPEED), stack(tangents)))
    assert np.max(np.abs(y[:, 4:])) <= model.tol
    for i, h in enumerate(STEPS):
        fd = (y[2 + 2 * i, :4] - y[3 + 2 * i, :4]) / (2 * h)
        assert np.all(np.abs(dy[i, :4] - fd) < 1e-4 * np.abs(fd)), (dy[i, :4], fd)
