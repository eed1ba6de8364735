"""Compressible orifice (nozzle) flow: isentropic (spec 05 (4.1)-(4.4), used by spec 03 §3.3) and
polytropic / non-isentropic for the Canova turbine (spec 03 (2.48)-(2.52)).

Conventions. ``Pi = p_d / p_u`` is downstream over upstream total pressure (spec (4.1)); forward flow
has 0 <= Pi <= 1. The turbine functions take the expansion ratio ``beta = p_in / p_out >= 1`` and use
Pi = 1 / beta. Units: pressures [Pa], temperatures [K], areas [m^2], mass flows [kg/s].

Flow function, spec (4.4)::

    Psi(Pi) = sqrt(2k/(k-1) * (Pi**(2/k) - Pi**((k+1)/k)))    for Pi > Pi_crit   (subsonic)
    Psi(Pi) = sqrt(k * (2/(k+1))**((k+1)/(k-1)))              for Pi <= Pi_crit  (choked)
    Pi_crit = (2/(k+1))**(k/(k-1))                                                (4.2)

Smoothness. The subsonic branch has its maximum exactly at Pi_crit and equals the choked value there:
d/dPi (Pi**(2/k) - Pi**((k+1)/k)) = Pi**(1/k) ((2/k) Pi**((1-k)/k) - (k+1)/k) vanishes iff
Pi**((k-1)/k) = 2/(k+1), i.e. Pi = Pi_crit, where the radicand is 2k/(k-1) (2/(k+1))**(2/(k-1)) (k-1)/(k+1)
= k (2/(k+1))**((k+1)/(k-1)). So Psi is continuous and C1 at Pi_crit with slope 0 from both sides
(tested by finite differences on both sides). At Pi -> 1 the subsonic branch behaves like sqrt(2 (1 - Pi)): the slope dPsi/dPi is unbounded,
which makes gradients infinite and ODEs stiff. :func:`flow_function_regularized` replaces the band
1 - delta < Pi <= 1 by the quadratic in x = 1 - Pi that matches value and slope at Pi = 1 - delta and
vanishes at Pi = 1::

    Psi_reg(x) = a x + b x**2,   a = (2 P - S delta) / delta,   b = (S delta - P) / delta**2

(P = Psi(1 - delta), S = -dPsi/dPi(1 - delta)), which is C1 at 1 - delta, monotone, and has the finite
slope dPsi/dPi(1) = -a (about -1.5 sqrt(2 / delta)). Within the band it lies below the exact
function by at most ~17 % of the band-edge value Psi(1 - delta) (0.14 for delta = 0.01, k = 1.4), i.e.
by at most ~0.024 in Psi; both vanish at Pi = 1. Default delta = 0.01.

Reverse flow. For Pi > 1 the downstream side is really upstream; both flow functions then return
``-Pi * Psi(1/Pi)``, which is the reverse flow normalised by the *nominal* upstream state with equal
temperatures on both sides: ``m = -Cd A p_d / sqrt(R T_u) Psi(p_u/p_d)``. The regularised version is C1
across Pi = 1 (slopes -a on both sides). :func:`orifice_mass_flow_bidirectional` uses each side's own
temperature.
"""

from __future__ import annotations

import jax.numpy as jnp

from jturbo.thermo._checks import require
from jturbo.thermo.gas import AIR, EXHAUST, R_EXHAUST, Gas

DEFAULT_DELTA = 0.01


def critical_pressure_ratio(k):
    """Critical (choking) pressure ratio ``Pi_crit = (2/(k+1))**(k/(k-1))`` [-], spec (4.2); 0.5283 for k = 1.4."""
    k = jnp.asarray(k, dtype=float)
    return (2.0 / (k + 1.0)) ** (k / (k - 1.0))


def choked_flow_function(k):
    """Choked value ``Psi* = sqrt(k (2/(k+1))**((k+1)/(k-1)))`` [-], spec (4.4); 0.6847 for k = 1.4."""
    k = jnp.asarray(k, dtype=float)
    return jnp.sqrt(k * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))


def _psi_subsonic(Pi, k):
    """Subsonic branch of (4.4) at Pi in [Pi_crit, 1]; 0 (with zero gradient) where the radicand is <= 0."""
    inner = 2.0 * k / (k - 1.0) * (Pi ** (2.0 / k) - Pi ** ((k + 1.0) / k))
    pos = inner > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, inner, 1.0)), 0.0)


def _dpsi_dPi_subsonic(Pi, k):
    """Analytic dPsi/dPi of the subsonic branch, for Pi_crit <= Pi < 1."""
    dinner = 2.0 * k / (k - 1.0) * ((2.0 / k) * Pi ** (2.0 / k - 1.0) - ((k + 1.0) / k) * Pi ** (1.0 / k))
    return dinner / (2.0 * _psi_subsonic(Pi, k))


def _psi_forward(Pi, k):
    """(4.4) for Pi <= 1 (Pi <= Pi_crit is choked)."""
    pc = critical_pressure_ratio(k)
    sub = _psi_subsonic(jnp.where(Pi > pc, Pi, pc), k)  # where, not clip: full gradient at ties
    return jnp.where(Pi > pc, sub, choked_flow_function(k))


def _with_reverse(psi_forward, Pi, *args):
    """Extend a forward flow function to Pi > 1 by ``-Pi * Psi(1/Pi)`` (reverse flow, equal temperatures)."""
    Pi = jnp.asarray(Pi, dtype=float)
    rev = Pi > 1.0
    Pi_r = jnp.where(rev, Pi, 1.0)
    forward = psi_forward(jnp.where(rev, 1.0, Pi), *args)
    reverse = -Pi_r * psi_forward(1.0 / Pi_r, *args)
    return jnp.where(rev, reverse, forward)


def flow_function(Pi, k):
    """Isentropic orifice flow function Psi(Pi) [-], spec (4.4), with the subsonic/choked switch.

    Pi = p_d / p_u; C1 at Pi_crit; Psi(1) = 0; for Pi > 1 returns the reverse flow ``-Pi Psi(1/Pi)``
    (module docstring). The slope is unbounded as Pi -> 1 (at Pi = 1 exactly the gradient returned is
    0, not the true -inf): use :func:`flow_function_regularized` wherever gradients or an ODE need it.
    """
    k = jnp.asarray(k, dtype=float)
    return _with_reverse(_psi_forward, Pi, k)


def _psi_forward_regularized(Pi, k, delta):
    Pi_d = 1.0 - delta
    P = _psi_subsonic(Pi_d, k)
    S = -_dpsi_dPi_subsonic(Pi_d, k)
    a = (2.0 * P - S * delta) / delta
    b = (S * delta - P) / delta**2
    band = Pi > Pi_d
    x = jnp.where(band, 1.0 - Pi, delta)  # Pi <= 1 here (forward part)
    poly = x * (a + b * x)
    return jnp.where(band, poly, _psi_forward(jnp.where(band, Pi_d, Pi), k))


def _checked_delta(k, delta):
    delta = jnp.asarray(delta, dtype=float)
    require(
        (delta > 0.0) & (delta < 1.0 - critical_pressure_ratio(k)),
        f"regularisation band delta must satisfy 0 < delta < 1 - Pi_crit(k), got delta={delta}",
    )
    return delta


def flow_function_regularized(Pi, k, delta=DEFAULT_DELTA):
    """Flow function (4.4) with a C1 quadratic in the band ``1 - delta < Pi <= 1`` (finite slope at Pi = 1).

    See the module docstring for the blend; equals :func:`flow_function` for Pi <= 1 - delta and is C1
    across Pi = 1 into the reverse-flow extension. Requires 0 < delta < 1 - Pi_crit (checked when
    concrete; e.g. delta < 0.47 for k = 1.4).
    """
    k = jnp.asarray(k, dtype=float)
    return _with_reverse(_psi_forward_regularized, Pi, k, _checked_delta(k, delta))


def orifice_mass_flow(p_u, T_u, p_d, Cd, A, gas: Gas = AIR):
    """Isentropic orifice mass flow [kg/s], spec (4.3): ``m = Cd A p_u / sqrt(R T_u) Psi(p_d / p_u)``.

    p_u, T_u upstream total state [Pa, K], p_d downstream pressure [Pa], Cd [-], A [m^2]. Negative for
    p_d > p_u (reverse extension of :func:`flow_function`). Infinite slope at p_d -> p_u: prefer
    :func:`orifice_mass_flow_regularized` in simulations and fits.
    """
    p_u = jnp.asarray(p_u, dtype=float)
    return Cd * A * p_u / jnp.sqrt(gas.R * jnp.asarray(T_u)) * flow_function(jnp.asarray(p_d) / p_u, gas.k)


def orifice_mass_flow_regularized(p_u, T_u, p_d, Cd, A, gas: Gas = AIR, delta=DEFAULT_DELTA):
    """Orifice mass flow (4.3) with the regularised flow function (finite gradient at p_d = p_u) [kg/s]."""
    p_u = jnp.asarray(p_u, dtype=float)
    psi = flow_function_regularized(jnp.asarray(p_d) / p_u, gas.k, delta)
    return Cd * A * p_u / jnp.sqrt(gas.R * jnp.asarray(T_u)) * psi


def orifice_mass_flow_bidirectional(p1, T1, p2, T2, Cd, A, gas: Gas = AIR, delta=DEFAULT_DELTA):
    """Signed mass flow from side 1 to side 2 [kg/s] through an orifice, either direction (spec (4.3)).

    The higher-pressure side is upstream and supplies the stagnation temperature:
    ``m = +Cd A p1 / sqrt(R T1) Psi_reg(p2/p1)`` if p1 >= p2, else ``-Cd A p2 / sqrt(R T2) Psi_reg(p1/p2)``.
    Zero at p1 = p2, with finite gradient; C1 in pressure there when T1 = T2 (the slope uses the
    upstream temperature, so it jumps by sqrt(T1/T2) otherwise).
    """
    p1 = jnp.asarray(p1, dtype=float)
    p2 = jnp.asarray(p2, dtype=float)
    fwd = p1 >= p2
    p_u = jnp.where(fwd, p1, p2)
    p_d = jnp.where(fwd, p2, p1)
    T_u = jnp.where(fwd, jnp.asarray(T1, dtype=float), jnp.asarray(T2, dtype=float))
    k = jnp.asarray(gas.k, dtype=float)
    delta = _checked_delta(k, delta)
    psi = _psi_forward_regularized(p_d / p_u, k, delta)  # p_d <= p_u: no reverse extension needed
    m = Cd * A * p_u / jnp.sqrt(gas.R * T_u) * psi
    return jnp.where(fwd, m, -m)


# --- non-isentropic (polytropic) orifice, Canova turbine -------------------------------------------


def polytropic_exponent(eta_t, k):
    """Polytropic exponent from isentropic efficiency, spec (2.50): ``n = 1 / (1 - eta_t (k - 1) / k)``.

    1 < n <= k for 0 < eta_t <= 1 (n = k at eta_t = 1).
    """
    return 1.0 / (1.0 - jnp.asarray(eta_t) * (k - 1.0) / k)


def polytropic_flow_function(beta, n, delta=None):
    """Non-isentropic orifice function f(beta) [-], spec (2.49), beta = p_in / p_out.

    ``f = sqrt(2n/(n-1) ((1/beta)**(2/n) - (1/beta)**((n+1)/n)))`` if
    ``1/beta > (2/(n+1))**(n/(n-1))`` (subsonic), else ``(2/(n+1))**(1/(n-1)) sqrt(2n/(n+1))`` (choked).
    This is the isentropic Psi of (4.4) with k -> n at Pi = 1/beta (the choked constants are
    algebraically equal), so it is C1 at the critical ratio, 0 at beta = 1 and negative (reverse flow)
    for beta < 1. ``delta`` (e.g. 0.01) selects the regularised form near beta = 1 (finite slope), as
    needed where a model evaluates beta_eff -> 1 (spec 03 §3.6); ``None`` is the exact formula.
    """
    Pi = 1.0 / jnp.asarray(beta, dtype=float)
    if delta is None:
        return flow_function(Pi, n)
    return flow_function_regularized(Pi, n, delta)


def polytropic_reduced_mass_flow(beta, Cd, area, n, R=R_EXHAUST, delta=None):
    """Reduced mass flow ``m sqrt(T_in) / p_in = Cd Omega / sqrt(R) f(beta)`` [kg K^0.5 / (s Pa)], spec (2.48).

    Cd discharge coefficient [-], area Omega [m^2] (a function of rack position in the model), R [J/(kg K)].
    """
    return Cd * area / jnp.sqrt(R) * polytropic_flow_function(beta, n, delta)


def zero_flow_expansion_ratio(N, r_in, r_out, T_in, gas: Gas = EXHAUST):
    """Expansion ratio at zero mass flow from the centrifugal field, spec (2.52).

    ``beta_0 = (1 + omega**2 (r_in**2 - r_out**2) / (2 cp T_in))**(k/(k-1))``, omega = pi N / 30;
    N [rpm], rotor inlet/outlet radii [m], T_in [K]. beta_0 -> 1 as N -> 0. A (non-physical) base <= 0
    returns 0.
    """
    omega = jnp.pi * jnp.asarray(N) / 30.0
    base = 1.0 + omega**2 * (jnp.asarray(r_in) ** 2 - jnp.asarray(r_out) ** 2) / (2.0 * gas.cp * jnp.asarray(T_in))
    k = gas.k
    pos = base > 0.0
    return jnp.where(pos, jnp.where(pos, base, 1.0) ** (k / (k - 1.0)), 0.0)


def effective_expansion_ratio(beta, beta_0):
    """Effective expansion ratio ``beta_eff = beta - beta_0 + 1`` [-], spec (2.51)."""
    return jnp.asarray(beta) - beta_0 + 1.0
