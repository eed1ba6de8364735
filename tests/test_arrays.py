"""jturbo.arrays: numpy on the host, jax.numpy under tracing; host set-up does no eager JAX work.

An eager ``jnp`` operation on host values is compiled (or loaded from the persistent cache) once per
process and operation; the host paths of the model helpers must stay in numpy, and give the same numbers
as the traced paths.
"""

from __future__ import annotations

import contextlib

import jax
import jax.monitoring
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo import thermo
from jturbo.arrays import array_namespace, asarray, is_jax
from jturbo.compressor import mls_kernel as K
from jturbo.compressor import reduced
from jturbo.compressor import scales as sc
from jturbo.io import read_map

_LOWERING = "/jax/core/compile/jaxpr_to_mlir_module_duration"
_events: list[str] = []
jax.monitoring.register_event_duration_secs_listener(lambda event, duration, **kw: _events.append(event))


@contextlib.contextmanager
def count_lowerings():
    """Yields a list that, after the block, holds one entry per program JAX lowered inside it."""
    start = len(_events)
    out: list[str] = []
    yield out
    out.extend(e for e in _events[start:] if e == _LOWERING)


def test_namespace_follows_the_inputs():
    assert array_namespace(1.0, np.ones(3), {"a": [2.0]}) is np
    assert array_namespace(1.0, jnp.ones(3)) is jnp
    assert array_namespace({"x": np.ones(2), "y": jnp.zeros(1)}) is jnp
    seen = []
    jax.jit(lambda x: seen.append(array_namespace(np.ones(2), x)) or x)(1.0)
    assert seen == [jnp]  # a tracer picks jax.numpy
    a = np.arange(3.0)
    assert asarray(a) is a and asarray([1.0, 2.0]).__class__ is np.ndarray
    j = jnp.ones(2)
    assert asarray(j) is j and is_jax(j) and not is_jax(a)
    assert is_jax(asarray([1.0, jnp.ones(())]))  # a sequence holding a JAX value stays in JAX
    assert float(jax.jit(lambda t: thermo.blade_tip_speed([t, 2.0 * t], 0.1)[1])(3.0)) == pytest.approx(
        np.pi * 6.0 * 0.1 / 30.0)


def test_host_groups_are_numpy_and_equal_the_traced_values():
    N = np.array([50e3, 120e3, 180e3])
    r, T, p = 0.03, 298.15, 101325.0
    host = {
        "U": thermo.blade_tip_speed(N, r),
        "Ma": thermo.inlet_mach_number(N, r, T),
        "N_back": thermo.speed_from_mach_number(thermo.inlet_mach_number(N, r, T), r, T),
        "Phi": thermo.flow_coefficient(np.array([0.05, 0.1, 0.2]), N, r, T, p),
        "Pi": thermo.pressure_ratio_from_head_coefficient(np.array([0.5, 1.0, -1e9]), N, r, T),
        "k": thermo.AIR.k,
    }
    traced = jax.jit(lambda N: {
        "U": thermo.blade_tip_speed(N, r),
        "Ma": thermo.inlet_mach_number(N, r, T),
        "N_back": thermo.speed_from_mach_number(thermo.inlet_mach_number(N, r, T), r, T),
        "Phi": thermo.flow_coefficient(jnp.array([0.05, 0.1, 0.2]), N, r, T, p),
        "Pi": thermo.pressure_ratio_from_head_coefficient(jnp.array([0.5, 1.0, -1e9]), N, r, T),
        "k": thermo.AIR.k + 0.0 * N[0],
    })(jnp.asarray(N))
    for name, v in host.items():
        assert not is_jax(v), name
        np.testing.assert_allclose(np.asarray(v), np.asarray(traced[name]), rtol=1e-14, atol=0, err_msg=name)
    np.testing.assert_allclose(host["N_back"], N, rtol=1e-14)
    assert host["Pi"][2] == 0.0  # the clipped branch of the inverse head coefficient


def test_host_set_up_lowers_no_program(gt35v_path):
    m = read_map(gt35v_path)
    scales, _ = sc.scales_for(m)
    speed, flow = np.asarray(m.speed, float), np.asarray(m.mass_flow, float)
    ref = np.array([float(np.max(m.speed)), float(np.max(flow)), 0.1, 1.2])
    with count_lowerings() as lowered:
        n = reduced.reduced_speed(scales, speed)
        q = reduced.reduced_flow(scales, flow)
        h = reduced.head_from_pressure_ratio(scales, np.asarray(m.pressure_ratio, float))
        u, v = K.coordinates(ref, speed, flow)
        eta = thermo.compressor_isentropic_efficiency(298.15, 330.0 * np.ones(m.n_points), np.asarray(m.pressure_ratio, float))
    assert lowered == [], f"host set-up lowered {len(lowered)} JAX program(s)"
    assert all(not is_jax(x) for x in (n, q, h, u, v, eta))
    assert np.all(np.isfinite(h)) and np.all((v >= 0.0) & (v <= 1.0))


@pytest.mark.parametrize("top", [2, 4])
def test_binomial_shift_matrix_equals_the_expansion(top):
    """``S(a) raw S(b)^T`` (mls_kernel._shifted_moments) equals the central moments computed directly."""
    rng = np.random.default_rng(3)
    x, y, w = rng.normal(size=30), rng.normal(size=30), rng.uniform(size=30)
    a, b = 0.37, -0.81
    raw = np.array([[np.sum(w * x**j * y**k) for k in range(top + 1)] for j in range(top + 1)])
    got = np.asarray(K._shifted_moments(jnp.asarray(raw), a, b, top))
    for p in range(top + 1):
        for q in range(top + 1 - p):
            want = np.sum(w * (x - a) ** p * (y - b) ** q)
            assert got[p, q] == pytest.approx(want, rel=1e-12, abs=1e-12)
