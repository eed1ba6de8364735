"""Gas constants, the Gas pytree, and NASA-7 temperature-dependent properties (spec 01 §1.5)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo import thermo
from jturbo.thermo import nasa

# compiled once per module: eager dispatch would compile every primitive separately
cp_air = jax.jit(thermo.cp_air)
species_cp = jax.jit(nasa.species_cp_molar)
species_h = jax.jit(nasa.species_h_molar)
species_s0 = jax.jit(nasa.species_s0_molar)
mixture_cp = jax.jit(thermo.mixture_cp)
exhaust_X = jax.jit(thermo.diesel_exhaust_mole_fractions)


@jax.jit
def _derivative_checks(T):
    """(dh/dT, ds0/dT, cp) per species and (dh_air/dT, cp_air) at scalar T."""
    dh = jax.jacfwd(nasa.species_h_molar)(T)
    ds = jax.jacfwd(nasa.species_s0_molar)(T)
    return dh, ds, nasa.species_cp_molar(T), jax.grad(thermo.h_air)(T), thermo.cp_air(T)


def test_constant_gases():
    # k_air = 1005 / (1005 - 287.05) = 1005 / 717.95 = 1.399819
    assert float(thermo.AIR.k) == pytest.approx(1.399819, abs=1e-6)
    # k_exh = 1150 / (1150 - 288) = 1150 / 862 = 1.334107
    assert float(thermo.EXHAUST.k) == pytest.approx(1.334107, abs=1e-6)
    assert float(thermo.AIR.cv) == pytest.approx(717.95)
    # from_k: cp = k R / (k - 1) = 1.4 * 287.05 / 0.4 = 1004.675
    g = thermo.Gas.from_k(287.05, 1.4)
    assert g.cp == pytest.approx(1004.675)
    assert float(g.k) == pytest.approx(1.4, abs=1e-12)


def test_gas_is_pytree_and_differentiable():
    assert jax.tree_util.tree_leaves(thermo.AIR) == [287.05, 1005.0]
    # dk/dcp = d/dcp [cp / (cp - R)] = -R / (cp - R)^2
    dk = jax.jit(jax.grad(lambda gas: gas.k))(thermo.Gas(R=287.05, cp=1005.0))
    assert float(dk.cp) == pytest.approx(-287.05 / 717.95**2, rel=1e-12)
    assert float(dk.R) == pytest.approx(1005.0 / 717.95**2, rel=1e-12)
    ks = jax.jit(jax.vmap(lambda g: g.k))(thermo.Gas(R=jnp.array([287.0, 288.0]), cp=jnp.array([1005.0, 1150.0])))
    np.testing.assert_allclose(ks, [1005 / 718, 1150 / 862], rtol=1e-12)


def test_air_gas_constant_from_composition():
    # M_air = 28.965 g/mol -> R = 8.31446 / 0.028965 = 287.05 J/(kg K)
    assert float(nasa.mixture_R(nasa.X_AIR)) == pytest.approx(287.05, rel=1e-4)


# ideal-gas air table (Cengel & Boles, Table A-2b), kJ/(kg K)
AIR_CP_TABLE = [(300, 1.005), (400, 1.013), (500, 1.029), (600, 1.051), (800, 1.099), (1000, 1.142)]


def test_cp_air_against_table():
    T = jnp.array([t for t, _ in AIR_CP_TABLE], dtype=float)
    cp = np.asarray(cp_air(T)) / 1000.0
    np.testing.assert_allclose(cp, [c for _, c in AIR_CP_TABLE], rtol=5e-3)
    assert float(thermo.k_air(300.0)) == pytest.approx(1.400, abs=2e-3)  # table: 1.400 at 300 K


# JANAF (Chase 1998) cp [J/(mol K)] at 300 K and 1000 K, species order N2, O2, CO2, H2O, Ar
JANAF_CP = {
    300.0: [29.125, 29.385, 37.221, 33.596, 20.786],
    1000.0: [32.697, 34.870, 54.308, 41.268, 20.786],
}
# JANAF standard entropies at 298.15 K [J/(mol K)] and formation enthalpies [kJ/mol]
JANAF_S298 = [191.609, 205.147, 213.795, 188.834, 154.845]
JANAF_HF298 = [0.0, 0.0, -393.522, -241.826, 0.0]


@pytest.mark.parametrize("T", sorted(JANAF_CP))
def test_species_cp_against_janaf(T):
    np.testing.assert_allclose(species_cp(T), JANAF_CP[T], rtol=3e-3)


def test_species_h_and_s_against_janaf():
    np.testing.assert_allclose(np.asarray(species_h(298.15)) / 1000.0, JANAF_HF298, atol=0.05)
    np.testing.assert_allclose(species_s0(298.15), JANAF_S298, rtol=1e-3)


@pytest.mark.parametrize("T", [150.0, 250.0, 700.0, 1500.0, 3000.0, 4200.0])
def test_h_and_s_derivatives_are_cp(T):
    # dh/dT = cp and ds0/dT = cp/T inside the range and in the constant-cp continuation outside it
    dh, ds, cp, dh_air, cp_a = _derivative_checks(T)
    np.testing.assert_allclose(dh, cp, rtol=1e-10)
    np.testing.assert_allclose(ds, cp / T, rtol=1e-10)
    assert float(dh_air) == pytest.approx(float(cp_a), rel=1e-10)


def test_continuity_at_range_switch_and_bounds():
    T = jnp.array([nasa.T_MID - 1e-9, nasa.T_MID])
    for f in (species_cp, species_h, species_s0):
        lo, hi = f(T)
        np.testing.assert_allclose(lo, hi, rtol=1e-7, atol=1e-6)
    # outside 200-3500 K cp is held at the bound value; h, s0 stay finite and continuous
    cp = species_cp(jnp.array([150.0, 200.0, 3500.0, 5000.0]))
    np.testing.assert_array_equal(cp[0], cp[1])
    np.testing.assert_array_equal(cp[3], cp[2])
    h = species_h(jnp.array([3500.0, 3500.0 + 1e-7]))
    np.testing.assert_allclose(h[1], h[0], atol=1e-4)
    assert np.all(np.isfinite(species_s0(jnp.array([50.0, 6000.0]))))


def test_exhaust_composition_worked_example():
    # lam = 1, CH1.8: O2 demand 1.45, air 1.45 / 0.209482 = 6.92183 mol; products
    # N2 5.40500, CO2 1.00217, H2O 0.9, Ar 0.06465 (total 7.37183)
    X = exhaust_X(1.0, 1.8)
    moles = np.array([5.40500, 0.0, 1.00217, 0.9, 0.06465])
    np.testing.assert_allclose(X, moles / 7.37183, atol=2e-5)
    assert float(jnp.sum(X)) == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("lam,y", [(1.0, 1.8), (1.7, 1.9), (3.0, 2.0)])
def test_exhaust_composition_conserves_atoms(lam, y):
    X = np.asarray(exhaust_X(lam, y))
    xa = nasa.X_AIR
    n_air = X[0] / xa[0]  # air moles per product mole, from nitrogen
    c_fuel = X[2] - n_air * xa[2]  # carbon from fuel
    assert 2 * X[3] / c_fuel == pytest.approx(y, rel=1e-12)  # H/C of the fuel
    o_products = 2 * X[1] + 2 * X[2] + X[3]
    assert o_products == pytest.approx(n_air * (2 * xa[1] + 2 * xa[2]), rel=1e-12)  # oxygen atoms from air
    assert X[4] / X[0] == pytest.approx(xa[4] / xa[0], rel=1e-12)  # argon follows nitrogen
    assert X[1] * 1.0 == pytest.approx(n_air * xa[1] - (1 + y / 4) * c_fuel, abs=1e-12)  # excess O2


def test_rich_mixture_raises():
    with pytest.raises(thermo.ThermoInputError, match="lambda"):
        thermo.diesel_exhaust_mole_fractions(0.9)


def test_mixture_cp_mass_weighted_and_fraction_round_trip():
    X = exhaust_X(1.5, 1.8)
    Y = jax.jit(thermo.mole_to_mass_fractions)(X)
    np.testing.assert_allclose(jax.jit(thermo.mass_to_mole_fractions)(Y), X, rtol=1e-12)
    T = 850.0
    cp_mass_species = species_cp(T) / nasa.MOLAR_MASS  # J/(kg K) per species
    assert float(mixture_cp(T, X)) == pytest.approx(float(jnp.sum(Y * cp_mass_species)), rel=1e-12)
    # lean exhaust lies between air and stoichiometric exhaust
    X1 = exhaust_X(1.0, 1.8)
    assert float(cp_air(T)) < float(mixture_cp(T, X)) < float(mixture_cp(T, X1))
    # k(T) of exhaust within the spec range 1.28-1.36 at turbine temperatures
    k_exh, gas = jax.jit(lambda T: (thermo.k_exhaust(T, 1.5), thermo.exhaust_gas(T, 1.5)))(T)
    assert 1.28 < float(k_exh) < 1.36
    assert float(gas.k) == pytest.approx(float(k_exh), rel=1e-12)


def test_vmap_and_broadcasting():
    T = jnp.linspace(250.0, 2500.0, 7)
    np.testing.assert_allclose(jax.jit(jax.vmap(thermo.cp_air))(T), cp_air(T), rtol=1e-14)
    lam = jnp.array([1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0])
    X = exhaust_X(lam, 1.8)
    assert X.shape == (7, 5)
    cp = mixture_cp(T, X)  # (7,) with (7, 5): pointwise
    cp_vmap = jax.jit(jax.vmap(thermo.mixture_cp))(T, X)
    np.testing.assert_allclose(cp, cp_vmap, rtol=1e-13)
    np.testing.assert_allclose(cp[3], mixture_cp(T[3], X[3]), rtol=1e-13)
    # one composition against many temperatures broadcasts
    assert mixture_cp(T, X[0]).shape == (7,)
