"""Acceptance 1 (issue 23): a closed system conserves mass and energy; restriction + volume reach the
analytic steady flow. Also bad model descriptions raise ModelError."""

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.mvem import ConstantInputs, Link, Model, ModelError, SolverOptions, Volume, simulate
from jturbo.mvem import components as C
from jturbo.thermo import flow as F

R, CP = 287.0, 1004.5
CV = CP - R
K = CP / CV
GAS = {"air": {"R": R, "cp": CP}, "exhaust": {"R": 290.0, "cp": 1256.67}}
#: these small systems are not stiff: the explicit solver compiles several times faster than Kvaerno5
TIGHT = SolverOptions(rtol=1e-11, atol=1e-13, max_steps=20000, solver="tsit5")


def test_closed_pair_conserves_mass_and_energy():
    model = Model("pair", volumes=(Volume("a"), Volume("b")),
                  links=(Link("orifice", "compressible", "a", "b"),), boundaries=(), inputs=())
    params = {"gas": GAS, "boundaries": {}, "volumes": {"a": 2e-3, "b": 5e-3},
              "links": {"orifice": {"CdA": 2e-5, "delta": 0.01}}, "shafts": {}, "lags": {}}
    p0, T0 = np.array([3.0e5, 1.0e5]), np.array([400.0, 300.0])
    y0 = model.pack(p0, T0)
    ys, _ = simulate(model, params, y0, ConstantInputs(jnp.zeros(0)), jnp.linspace(0.0, 0.3, 7), TIGHT)
    ys = np.asarray(ys)
    V = np.array([2e-3, 5e-3])
    p, T = ys[:, :2] * 1e5, ys[:, 2:] * 1e3
    mass = (p * V / (R * T)).sum(1)
    energy = (p * V * CV / R).sum(1)
    assert np.all(np.isfinite(ys))
    assert abs(p[-1, 0] - p[-1, 1]) / p[-1, 1] < 0.05  # the gas really moved (near equilibrium)
    assert p[0, 0] - p[-1, 0] > 1e5
    np.testing.assert_allclose(mass, mass[0], rtol=1e-9, atol=0)
    np.testing.assert_allclose(energy, energy[0], rtol=1e-9, atol=0)


def test_sealed_volume_keeps_its_state_isothermal_too():
    for iso in (False, True):
        model = Model("one", volumes=(Volume("a", isothermal=iso),), links=(), boundaries=(), inputs=())
        params = {"gas": GAS, "boundaries": {}, "volumes": {"a": 1e-3}, "links": {}, "shafts": {}, "lags": {}}
        y0 = model.pack([2e5], [350.0])
        ys, _ = simulate(model, params, y0, ConstantInputs(jnp.zeros(0)), jnp.array([0.0, 1.0]), TIGHT)
        np.testing.assert_allclose(np.asarray(ys[-1]), np.asarray(y0), rtol=1e-12)


def analytic_series_flow(p_s, T_s, H, CdA):
    """Source -> incompressible H -> volume -> choked orifice -> sink: with T_v = T_s (adiabatic,
    same cp) and a choked orifice, W^2 = p_s (p_s - p_v) / (H T_s) = (CdA Psi* p_v)^2 / (R T_s):
    a quadratic a p_v^2 + b p_v - c = 0 with a = (CdA Psi*)^2 / R, b = p_s / H, c = p_s^2 / H."""
    psi = float(F.choked_flow_function(K))
    a, b, c = (CdA * psi) ** 2 / R, p_s / H, p_s**2 / H
    p_v = (-b + np.sqrt(b * b + 4 * a * c)) / (2 * a)
    return p_v, CdA * psi * p_v / np.sqrt(R * T_s)


@pytest.mark.parametrize("isothermal", [False, True])
def test_restriction_and_volume_reach_the_analytic_steady_flow(isothermal):
    p_s, T_s, H, CdA = 2.0e5, 320.0, 2.0e8, 3.0e-4
    model = Model("series", volumes=(Volume("v", isothermal=isothermal),),
                  links=(Link("filter", "incompressible", "source", "v"),
                         Link("nozzle", "compressible", "v", "sink")),
                  boundaries=("source", "sink"), inputs=())
    params = {"gas": GAS, "boundaries": {"source": {"p": p_s, "T": T_s}, "sink": {"p": 0.4e5, "T": 300.0}},
              "volumes": {"v": 4e-3}, "links": {"filter": {"H": H, "p_lin": 500.0},
                                                "nozzle": {"CdA": CdA, "delta": 0.01}},
              "shafts": {}, "lags": {}}
    p_v, W = analytic_series_flow(p_s, T_s, H, CdA)
    assert 0.4e5 / p_v < float(F.critical_pressure_ratio(K))  # the orifice is choked
    assert p_s - p_v > 500.0  # the filter works in its square-root region
    y0 = model.pack([1.0e5], [T_s])
    ys, _ = simulate(model, params, y0, ConstantInputs(jnp.zeros(0)), jnp.array([0.0, 5.0]),
                     SolverOptions(rtol=1e-10, atol=1e-12, solver="tsit5"))
    p_end = float(ys[-1, 0]) * 1e5
    T_end = float(ys[-1, 1]) * 1e3
    np.testing.assert_allclose(p_end, p_v, rtol=1e-8)
    np.testing.assert_allclose(T_end, T_s, rtol=1e-8)
    W_in = float(C.incompressible_flow(p_s, T_s, p_end, T_end, H, 500.0))
    np.testing.assert_allclose(W_in, W, rtol=1e-8)


def test_incompressible_restriction_is_continuous_and_odd():
    def g(p_u):
        return np.sqrt(p_u / (2e8 * 300.0))

    w = C.incompressible_flow(1e5 + 800.0, 300.0, 1e5, 300.0, 2e8, 800.0)
    np.testing.assert_allclose(float(w), g(1e5 + 800.0) * np.sqrt(800.0), rtol=1e-12)  # branches meet at p_lin
    w_lin = C.incompressible_flow(1e5 + 100.0, 300.0, 1e5, 300.0, 2e8, 800.0)
    np.testing.assert_allclose(float(w_lin), g(1e5 + 100.0) * 100.0 / np.sqrt(800.0), rtol=1e-12)
    w_rev = C.incompressible_flow(1e5, 300.0, 1e5 + 100.0, 300.0, 2e8, 800.0)
    np.testing.assert_allclose(float(w_rev), -float(w_lin), rtol=1e-12)


def test_bad_model_descriptions_raise():
    with pytest.raises(ModelError, match="unknown component kind 'nozle'"):
        Model("m", volumes=(Volume("a"),), links=(Link("x", "nozle", "a", "ambient"),))
    with pytest.raises(ModelError, match="unknown node 'b'"):
        Model("m", volumes=(Volume("a"),), links=(Link("x", "compressible", "a", "b"),))
    with pytest.raises(ModelError, match="gas must be"):
        Model("m", volumes=(Volume("a", gas="steam"),), links=())
