"""Species thermo, burned-gas equilibrium and Zeldovich NO against Cantera (GRI-Mech 3.0), issue 20 acceptance 3."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.engine import equilibrium as eq
from jturbo.engine import nox
from jturbo.engine import species as sp

ct = pytest.importorskip("cantera")
R_U = 8.314462618
NAMES = [n.upper() if n != "Ar" else "AR" for n in sp.SPECIES[:12]]
# (equivalence ratio of C12H26 in air, T [K], p [Pa])
STATES = [(1.0, 2500.0, 60e5), (0.6, 2200.0, 80e5), (1.2, 2700.0, 40e5), (0.9, 3000.0, 1e5)]


@pytest.fixture(scope="module")
def gas():
    return ct.Solution("gri30.yaml")


def _elements(phi):
    n = np.array(sp.X_AIR) * (sp.FUEL_O2_STOICH / phi / sp.X_AIR[sp.I_O2])
    n[sp.I_FUEL] = 1.0
    return n @ sp.ELEMENTS_MATRIX


def _cantera_equilibrium(gas, b, T, p):
    o_left = b[2] - 2 * b[0] - b[1] / 2
    x0 = {"H2O": b[1] / 2, "N2": b[3] / 2, "AR": b[4]}
    if o_left >= 0:
        x0.update(CO2=b[0], O2=o_left / 2)
    else:
        x0.update(CO2=b[0] + o_left, CO=-o_left)
    gas.TPX = T, p, x0
    gas.equilibrate("TP")
    return np.array([gas[n].X[0] for n in NAMES])


def test_species_enthalpy_matches_gri(gas):
    for T in (300.0, 900.0, 1500.0, 2800.0):
        gas.TP = T, 1e5
        idx = [gas.species_index(n) for n in NAMES]
        h_ct = gas.standard_enthalpies_RT[idx] * R_U * T
        np.testing.assert_allclose(np.array(sp.species_h(T))[:12], h_ct, rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(np.array(sp.species_cp(T))[:12], gas.standard_cp_R[idx] * R_U, rtol=1e-9)


def test_temperature_from_enthalpy_inverts():
    n = jnp.array(sp.X_AIR) * 0.02
    for T in (320.0, 950.0, 2400.0):
        H = jnp.sum(n * sp.species_h(T))
        assert abs(float(sp.temperature_from_enthalpy(H, n)) - T) < 1e-8


@pytest.mark.parametrize("state", STATES)
def test_equilibrium_against_cantera(gas, state):
    phi, T, p = state
    b = _elements(phi)
    X = np.array(eq.equilibrium_mole_fractions(T, p, jnp.array(b)))
    Xc = _cantera_equilibrium(gas, b, T, p)
    major = Xc > 1e-5
    assert major.sum() >= 9
    rel = np.abs(X[major] / Xc[major] - 1.0)
    assert rel.max() < 0.02, dict(zip(np.array(NAMES)[major], rel))
    y = eq.element_potentials(T, p, jnp.array(b))
    assert float(eq.residual_norm(T, p, jnp.array(b), y)) < 1e-10


def test_equilibrium_gradient_by_implicit_function_matches_fd():
    b = jnp.array(_elements(0.9))

    def f(T, p, bO):
        return eq.equilibrium_mole_fractions(T, p, b.at[2].set(bO))[sp.I_NO]

    T, p, bO = 2500.0, 50e5, float(b[2])
    g = jax.grad(f, argnums=(0, 1, 2))(T, p, bO)
    for i, (x, h) in enumerate([(T, 0.01), (p, 100.0), (bO, 1e-4)]):
        args = [T, p, bO]
        args[i] = x + h
        fp = f(*args)
        args[i] = x - h
        fm = f(*args)
        fd = (fp - fm) / (2 * h)
        assert abs(float(g[i]) / float(fd) - 1.0) < 1e-5


def _cantera_initial_no_rate(gas, Xeq_full, T, p):
    """Cantera net NO production [mol/(m^3 s)] at equilibrium C-H-O-N2 with all other N species removed and N
    in quasi-steady state (bisection on wdot_N = 0)."""
    nsp = [i for i, s in enumerate(gas.species()) if "N" in s.composition and s.name != "N2"]
    X0 = Xeq_full.copy()
    X0[nsp] = 0.0
    iN, iNO = gas.species_index("N"), gas.species_index("NO")

    def wN(xn):
        X = X0.copy()
        X[iN] = xn
        gas.TPX = T, p, X
        return gas.net_production_rates[iN]

    lo, hi = 0.0, 1e-6
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if wN(mid) > 0 else (lo, mid)
    wN(lo)
    rate = gas.net_production_rates[iNO] * 1e3
    gas.TPX = T, p, X0
    r = gas.reaction_equations().index("N + NO <=> N2 + O")
    k1f_gri = gas.reverse_rate_constants[r] * 1e3  # m^3/(kmol s) -> cm^3/(mol s)
    return rate, k1f_gri


@pytest.mark.parametrize("state", [(1.0, 2500.0, 60e5), (0.6, 2200.0, 80e5), (0.8, 2700.0, 100e5)])
def test_zeldovich_initial_rate_against_cantera(gas, state):
    phi, T, p = state
    b = _elements(phi)
    _cantera_equilibrium(gas, b, T, p)
    Xeq_full = gas.X.copy()
    X = np.array(eq.equilibrium_mole_fractions(T, p, jnp.array(b)))
    C = jnp.array(X * p / (R_U * T))
    rate_ct, k1f_gri = _cantera_initial_no_rate(gas, Xeq_full, T, p)
    # the model form (2.24)-(2.27) with GRI's k1+: within 10 %
    ours_gri_k1 = float(nox.no_formation_rate(T, C, 0.0, k1f=k1f_gri))
    assert abs(ours_gri_k1 / rate_ct - 1.0) < 0.10
    # the spec's (Heywood) constants: the whole difference is k1+ (ratio k1_spec / k1_gri)
    ours = float(nox.no_formation_rate(T, C, 0.0))
    k1_spec = float(nox.zeldovich_rates(T)[0])
    assert abs((ours / rate_ct) / (k1_spec / k1f_gri) - 1.0) < 0.10
    assert 0.55 < ours / rate_ct < 0.75


def test_zeldovich_rate_vanishes_at_equilibrium_no():
    b = jnp.array(_elements(0.8))
    T, p = 2600.0, 70e5
    C = eq.equilibrium_mole_fractions(T, p, b) * p / (R_U * T)
    assert abs(float(nox.no_formation_rate(T, C, C[sp.I_NO]))) < 1e-12 * float(nox.no_formation_rate(T, C, 0.0))
    assert float(nox.no_formation_rate(T, C, 2 * C[sp.I_NO])) < 0.0
