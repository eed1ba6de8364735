"""Compressor and turbine models for the MVEM: VEP4's own fits and any fitted family of the project.

Every model here is a pure function ``(params, inlet state, outlet pressure, omega) -> (W, eta)``
with W [kg/s] the mass flow (positive inlet -> outlet) and eta the isentropic efficiency [-]; the shaft
power and outlet temperature follow from (1.10)-(1.12) of spec 01:

- compressor: ``T_out = T_in (1 + (Pi^((k-1)/k) - 1) / eta_c)``, ``P_c = W cp (T_out - T_in)``;
- turbine: ``T_out = T_in (1 - eta_t (1 - Pi_t^((k-1)/k)))``, ``P_t = W cp eta_t T_in (1 - Pi_t^((k-1)/k))``
  with ``Pi_t = p_out / p_in <= 1``.

VEP4 compressor (Eriksson 2007; the published ``W_c_fun`` / ``PHI_model_fun`` / ``eta_c_fun``):

- (C.1) head parameter ``Psi_c = 2 cp T_in (Pi_c^((k-1)/k) - 1) / U_c^2``, ``U_c = omega D_c / 2``;
- (C.2) flow parameter on an ellipse ``K1 Psi_c^2 + K2 Phi^2 = 1``: ``Phi = sqrt(max(0, (1 - K1 Psi^2)/K2))``;
- (C.3) ``W_c = p_in / (R T_in) U_c (pi D_c^2 / 2) Phi`` for Pi_c >= 1 (the published normalisation,
  twice the inlet-area convention); for Pi_c < 1 the published choke extension
  ``W_c = W_c(Pi=1) (2 Pi_c - 1) + fix_gain (2 - 2 Pi_c)``;
- (C.4) efficiency ``eta_c = eta_max - chi^T Q chi``, ``chi = (W_corr - W_opt, sqrt(Pi_c - 1) + 1 - Pi_opt)``,
  clipped to [eta_min, 1), ``W_corr = W sqrt(T_in/T_std) / (p_in/p_std)``.

VEP4 turbine (published ``W_t_fun``, ``eta_t``):

- (T.1) ``W_t = k1 (p_in / 1 kPa) sqrt(max(1e-9, 1 - Pi_t^k2)) / sqrt(T_in)``;
- (T.2) published efficiency ``eta_t dh_is = a(omega) W_t sqrt(T_in) / (p_in/1 kPa) + b(omega)`` with
  ``dh_is = cp T_in (1 - Pi_t^((k-1)/k))`` and a, b piecewise linear in omega; clipped to (0, 1) —
  evaluated over a grid it leaves (0, 1) almost everywhere (docs/notes/mvem_vep4.md), so
- (T.3) the bounded variant uses Eriksson's blade-speed-ratio parabola
  ``eta_t = eta_max (1 - ((BSR - BSR_opt)/BSR_opt)^2)``, ``BSR = omega r_t / sqrt(2 dh_is)``, clipped
  at [eta_min, eta_max] (parameters ``maxEfficiency``, ``maxEfficiencyBSR``, ``minEfficiency``, ``D``
  of the same file, unused by the published equations).

Fitted families (:class:`FittedCompressor`, :class:`FittedTurbine`): a ``jturbo.fit`` result
(``CompressorFit`` with Model I, or ``TurbineFit``) used through its family's pure predict functions
in corrected variables: ``N_corr = N / sqrt(T_in / T_ref)`` [rpm -> map speed unit], ``W = W_corr
(p_in / p_ref) / sqrt(T_in / T_ref)``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jturbo.errors import JturboError


def isentropic_factor(Pi, k):
    """``Pi^((k-1)/k) - 1`` [-]."""
    return Pi ** ((k - 1.0) / k) - 1.0


def compressor_outlet(T_in, Pi, eta, k):
    """Compressor outlet temperature [K]: ``T_in (1 + (Pi^((k-1)/k) - 1) / eta)``."""
    return T_in * (1.0 + isentropic_factor(Pi, k) / eta)


def turbine_specific_work_isentropic(T_in, Pi_t, cp, k):
    """``dh_is = cp T_in (1 - Pi_t^((k-1)/k))`` [J/kg], Pi_t = p_out / p_in."""
    return -cp * T_in * isentropic_factor(Pi_t, k)


# ---- VEP4 compressor -------------------------------------------------------------------------------
class Vep4CompressorParams(NamedTuple):
    D: float  # impeller diameter [m]
    K1: float  # ellipse coefficient of Psi^2 [-]
    K2: float  # ellipse coefficient of Phi^2 [-]
    fix_gain: float  # flow at Pi_c = 0.5 of the choke extension [kg/s]
    eta_max: float
    eta_min: float
    W_opt: float  # corrected flow of peak efficiency [kg/s]
    Pi_opt: float  # pressure ratio of peak efficiency [-]
    Q11: float
    Q12: float
    Q22: float
    T_std: float  # [K]
    p_std: float  # [Pa]


def vep4_compressor(cp_, R, k, T_in, p_in, p_out, omega, bounded=False):
    """(W [kg/s], eta_c [-]) of the VEP4 compressor, (C.1)-(C.4); ``cp_`` a :class:`Vep4CompressorParams`.

    ``bounded`` only changes the guard of Phi^2 (the same max(0, .)); both variants clip eta_c to
    [eta_min, 1) as published (the quadratic form is positive definite, so eta_c <= eta_max).
    """
    c = cp_
    U = omega * c.D / 2.0
    Pi = p_out / p_in
    Pi_hi = jnp.maximum(Pi, 1.0 + 1e-9)
    psi = 2.0 * (k * R / (k - 1.0)) * T_in * isentropic_factor(Pi_hi, k) / (U**2)
    rad = (1.0 - c.K1 * psi**2) / c.K2
    phi = jnp.sqrt(jnp.maximum(rad, 1e-12))
    rho_flow = p_in / (R * T_in) * U * jnp.pi * c.D**2 / 2.0
    w_hi = rho_flow * phi
    w_one = rho_flow * jnp.sqrt(1.0 / c.K2)
    w_lo = w_one * (2.0 * Pi - 1.0) + c.fix_gain * (2.0 - 2.0 * Pi)
    W = jnp.where(Pi >= 1.0, w_hi, w_lo)
    W_corr = W * jnp.sqrt(T_in / c.T_std) / (p_in / c.p_std)
    x1 = W_corr - c.W_opt
    x2 = jnp.sqrt(jnp.maximum(Pi - 1.0, 0.0) + 1e-12) + 1.0 - c.Pi_opt
    eta = c.eta_max - (x1 * x1 * c.Q11 + 2.0 * x1 * x2 * c.Q12 + x2 * x2 * c.Q22)
    eta = jnp.clip(eta, c.eta_min, 1.0 - 1e-9)
    return W, eta


# ---- VEP4 turbine -------------------------------------------------------------------------------------
class Vep4TurbineParams(NamedTuple):
    k1: float  # flow coefficient [kg K^0.5 / (s kPa)]
    k2: float  # flow exponent [-]
    omega_bp: jnp.ndarray  # (7,) speed breakpoints of a, b [rad/s]
    a_omega: jnp.ndarray  # (7,) [J/kg per (kg K^0.5/(s kPa))]
    b_omega: jnp.ndarray  # (7,) [J/kg]
    D: float  # turbine wheel diameter [m]
    eta_max: float  # peak efficiency of the BSR parabola [-]
    bsr_opt: float  # blade speed ratio of peak efficiency [-]
    eta_min: float  # floor of the BSR parabola [-]


def vep4_turbine_flow(tp: Vep4TurbineParams, T_in, p_in, p_out):
    """W_t [kg/s], (T.1): ``k1 (p_in/kPa) sqrt(max(1e-9, 1 - Pi_t^k2)) / sqrt(T_in)``, Pi_t = p_out/p_in <= 1."""
    Pi = jnp.minimum(p_out / p_in, 1.0 - 1e-9)
    return tp.k1 * p_in * 1e-3 * jnp.sqrt(jnp.maximum(1e-9, 1.0 - Pi**tp.k2)) / jnp.sqrt(T_in)


def vep4_turbine_efficiency_published(tp: Vep4TurbineParams, W, T_in, p_in, p_out, omega, cp, k):
    """Published turbine efficiency (T.2), clipped to (0, 1) as published (max(TOL, min(1 - TOL, .)))."""
    raw = vep4_turbine_efficiency_raw(tp, W, T_in, p_in, p_out, omega, cp, k)
    return jnp.clip(raw, 1e-6, 1.0 - 1e-6)


def vep4_turbine_efficiency_raw(tp: Vep4TurbineParams, W, T_in, p_in, p_out, omega, cp, k):
    """(T.2) before clipping: ``(a(omega) W sqrt(T_in) / (p_in/kPa) + b(omega)) / dh_is`` [-]."""
    Pi = jnp.minimum(p_out / p_in, 1.0 - 1e-9)
    a = jnp.interp(omega, tp.omega_bp, tp.a_omega)
    b = jnp.interp(omega, tp.omega_bp, tp.b_omega)
    dh = turbine_specific_work_isentropic(T_in, Pi, cp, k)
    return (a * W * jnp.sqrt(T_in) / (p_in * 1e-3) + b) / dh


def blade_speed_ratio(omega, D, T_in, Pi_t, cp, k):
    """BSR = ``U_t / sqrt(2 dh_is)``, U_t = omega D / 2 [-]."""
    dh = turbine_specific_work_isentropic(T_in, jnp.minimum(Pi_t, 1.0 - 1e-9), cp, k)
    return omega * D / 2.0 / jnp.sqrt(2.0 * dh)


def vep4_turbine_efficiency_bounded(tp: Vep4TurbineParams, T_in, p_in, p_out, omega, cp, k):
    """Bounded turbine efficiency (T.3): BSR parabola clipped to [eta_min, eta_max]."""
    bsr = blade_speed_ratio(omega, tp.D, T_in, p_out / p_in, cp, k)
    eta = tp.eta_max * (1.0 - ((bsr - tp.bsr_opt) / tp.bsr_opt) ** 2)
    return jnp.clip(eta, tp.eta_min, tp.eta_max)


# ---- fitted families ----------------------------------------------------------------------------------
class FittedCompressor(NamedTuple):
    """A Model I compressor fit (``jturbo.fit(map, family, direction="I")``) as an MVEM compressor.

    ``family`` (static, hashable) provides ``mass_flow(params, scales, speed, Pi)`` and ``efficiency``;
    ``T_ref``/``p_ref`` [K, Pa] of the map's correction, ``rpm_per_unit`` map speed unit -> rpm.
    """

    family: object
    params: dict
    scales: object
    T_ref: float
    p_ref: float
    rpm_per_unit: float

    @classmethod
    def from_fit(cls, fit) -> "FittedCompressor":
        fam = fit.family
        if "I" not in tuple(getattr(fam, "directions", ())):
            raise JturboError(f"compressor family '{fam.name}' has no Model I (flow from pressure ratio): "
                              "the MVEM needs W_c(Pi_c, N); fit a family with Model I (e.g. canova, ellipse)")
        if not fit.has_efficiency:
            raise JturboError(f"this '{fam.name}' compressor fit has no efficiency model: the MVEM needs eta_c")
        s = fit.scales
        return cls(fam, fit.params, s, float(s.T_ref_K), float(s.p_ref_Pa), float(s.rpm_per_unit))

    def __call__(self, T_in, p_in, p_out, omega):
        theta = T_in / self.T_ref
        n_corr = omega * 30.0 / jnp.pi / jnp.sqrt(theta) / self.rpm_per_unit
        Pi = p_out / p_in
        w_corr = self.family.mass_flow(self.params, self.scales, n_corr, Pi)
        eta = self.family.efficiency(self.params, self.scales, n_corr, w_corr)
        return w_corr * (p_in / self.p_ref) / jnp.sqrt(theta), jnp.clip(eta, 0.05, 1.0)


class FittedTurbine(NamedTuple):
    """A ``TurbineFit`` (fixed geometry or one vane position) as an MVEM turbine; flow in corrected kg/s."""

    family: object
    params: dict
    scales: object
    T_ref: float
    p_ref: float
    rpm_per_unit: float
    vane: float

    @classmethod
    def from_fit(cls, fit, vane=None) -> "FittedTurbine":
        s = fit.scales
        if not fit.has_efficiency:
            raise JturboError(f"this '{fit.family.name}' turbine fit has no efficiency model: the MVEM needs eta_t")
        vanes = [float(v) for v in jnp.ravel(jnp.asarray(s.vanes))]
        if vane is None:
            if len(vanes) > 1:
                raise JturboError(f"the turbine fit is for a VGT with vane positions {vanes}: give vane=")
            vane = vanes[0]
        return cls(fit.family, fit.params, s, float(s.T_ref_K), float(s.p_ref_Pa), float(s.rpm_per_unit),
                   float(vane))

    def __call__(self, T_in, p_in, p_out, omega):
        theta = T_in / self.T_ref
        n_corr = omega * 30.0 / jnp.pi / jnp.sqrt(theta) / self.rpm_per_unit
        beta = p_in / jnp.minimum(p_out, p_in * (1.0 - 1e-9))
        w_corr = self.family.mass_flow(self.params, self.scales, n_corr, beta, self.vane)
        eta = self.family.efficiency(self.params, self.scales, n_corr, beta, self.vane)
        return w_corr * (p_in / self.p_ref) / jnp.sqrt(theta), jnp.clip(eta, 0.05, 1.0)
