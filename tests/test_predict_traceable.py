"""The fitted model's predict methods are traceable (issue 18 item 13): ``jax.jit``, ``jax.grad`` and
``jax.vmap`` through ``fit.predict_pressure_ratio`` (Model II), ``fit.predict_mass_flow`` (Model I and
every turbine family) and ``fit.predict_efficiency``, for every registered family.

Truth: the gradient w.r.t. speed and flow (or pressure / expansion ratio) is compared with central finite
differences of the numpy path of the same method; jit and vmap values with the numpy path.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fit_cache as fc


def _methods(fit, name):
    """(method name, x name) of the flow predictions of this fit, plus efficiency when it has one."""
    if fc.kind_of_family(name) == "turbine":
        out = [("predict_mass_flow", "ratio")]
        x = "ratio"
    elif fit.direction == "II":
        out = [("predict_pressure_ratio", "mass_flow")]
        x = "mass_flow"
    else:
        out = [("predict_mass_flow", "ratio")]
        x = "ratio"
    if fit.has_efficiency:
        out.append(("predict_efficiency", "ratio" if fc.kind_of_family(name) == "turbine" else "mass_flow"))
    return out, x


def _points(m, x: str, k: int = 3):
    """k map points (speed, x) from different speed lines, inside the measured map."""
    idx = [int(m.line_points(i)[len(m.line_points(i)) // 2]) for i in np.linspace(0, m.n_lines - 1, k).astype(int)]
    s = np.asarray(m.speed, float)[idx]
    xs = np.asarray(m.mass_flow if x == "mass_flow" else m.ratio, float)[idx]
    return s, xs


@pytest.mark.parametrize("name", fc.family_params())
def test_grad_jit_vmap_through_the_predict_methods(name):
    fit = fc.family_fit(name)
    m = fc.bundled_map(fc.kind_of_family(name))
    methods, _ = _methods(fit, name)
    for method, x in methods:
        f = getattr(fit, method)
        s, xs = _points(m, x)
        ref = f(s, xs)  # the numpy path
        # jit of the method on arrays, and vmap of a scalar function, give the numpy values
        np.testing.assert_allclose(np.asarray(jax.jit(f)(jnp.asarray(s), jnp.asarray(xs))), ref, rtol=1e-12)
        # one compiled program: jit(vmap(grad)) at k points, against central differences
        val_grad = jax.jit(jax.vmap(jax.value_and_grad(lambda a, b: f(a, b), argnums=(0, 1))))
        val, (g_s, g_x) = val_grad(jnp.asarray(s), jnp.asarray(xs))
        np.testing.assert_allclose(np.asarray(val), ref, rtol=1e-12)
        hs, hx = 1e-6 * s, 1e-6 * xs
        fd_s = (f(s + hs, xs) - f(s - hs, xs)) / (2 * hs)
        fd_x = (f(s, xs + hx) - f(s, xs - hx)) / (2 * hx)
        # scale of each derivative: |df/dx| x x / f (the relative sensitivity); FD error ~1e-8 of it
        for g, fd, v, name_ in ((g_s, fd_s, s, "speed"), (g_x, fd_x, xs, x)):
            scale = np.abs(fd) + 1e-3 * np.abs(ref) / np.abs(v)
            assert np.all(np.abs(np.asarray(g) - fd) <= 1e-5 * scale), (
                f"{name}.{method}: d/d{name_} = {np.asarray(g)}, central differences {fd}")
        assert np.all(np.isfinite(np.asarray(g_s))) and np.all(np.isfinite(np.asarray(g_x)))


@pytest.mark.parametrize("name", fc.family_params(fc.COMPRESSOR_FAMILIES))
def test_grad_of_a_scalar_point_and_a_2d_batch_keep_their_shapes(name):
    """A user's scalar function of one operating point, and a 2-D grid through jit: shapes are kept."""
    fit = fc.family_fit(name)
    m = fc.bundled_map("compressor")
    method = "predict_pressure_ratio" if fit.direction == "II" else "predict_mass_flow"
    x = "mass_flow" if fit.direction == "II" else "ratio"
    s, xs = _points(m, x, k=4)
    f = getattr(fit, method)
    out = jax.jit(f)(jnp.asarray(s).reshape(2, 2), jnp.asarray(xs).reshape(2, 2))
    assert out.shape == (2, 2)
    np.testing.assert_allclose(np.asarray(out).ravel(), f(s, xs), rtol=1e-12)
    g = jax.grad(lambda q: f(s[0], q))(float(xs[0]))  # eager grad of a scalar (no jit)
    assert np.shape(g) == () and np.isfinite(g)
