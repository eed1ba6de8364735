"""Jensen & Kristensen effective-area turbine flow, fixed geometry (Moraal M52–M53, spec 03 §3.3).

Adiabatic nozzle flow with an effective area that depends on expansion ratio and speed:

    m = m_ref * A_t(beta, N) * Psi(1 / beta)                                      [map flow unit]
    A_t = sum_{i=0..D} k_i(s) (beta - 1)^i,     k_i(s) = k_i0 + k_i1 s,   s = N / N_ref

Psi is the standard isentropic orifice function of spec (4.4) with the exhaust k (C1 at the critical
ratio; used in its C1-regularised form within ``delta`` of beta = 1, :func:`jturbo.thermo.flow_function_regularized`),
so the flow is 0 at beta = 1 at every speed (the nozzle's zero-flow ratio is 1). Moraal's pressure ratio
is Pi_t = p_out / p_in, so the printed "polynomial in 1/Pi_t" is a polynomial in the expansion ratio
beta; it is written about beta = 1 for conditioning. The printed form (k_t1 + k_t2 ...) has two terms:
``degree=1`` (default, four coefficients); ``degree=2`` adds a quadratic term. Including beta in the area
lets the model represent flow still rising beyond the nominal critical ratio (two nozzles in series).
Limitation (Moraal): an adiabatic nozzle cannot represent a turbine acting as a compressor.

m_ref = ``scales.flow_ref``, so the k_ij are dimensionless. The model is linear in the k_ij: the initial
guess is the linear least-squares solution of the relative error, refined by Levenberg–Marquardt (which
gives the covariance). Efficiency: the U/C quadratic of :mod:`jturbo.turbine.efficiency` (Moraal M54).

Parameters ``{"flow": {"k": (D + 1, 2)}, "eff": {"a": (1, 6)}}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jturbo import thermo
from jturbo.maps import TurbineMap
from jturbo.turbine import scales as sc
from jturbo.turbine.base import AbstractTurbineFamily, FamilyError, initial_efficiency, padded_points


def effective_area(k, scales: sc.TurbineScales, speed, expansion_ratio):
    """A_t = sum_i (k_i0 + k_i1 s) (beta - 1)^i (dimensionless, in units of m_ref)."""
    s = speed / scales.speed_ref
    coef = k[:, 0] + k[:, 1] * s
    return jnp.polyval(coef[::-1], expansion_ratio - 1.0)


def nozzle_flow_function(scales: sc.TurbineScales, expansion_ratio, delta):
    """Psi(1 / beta) of spec (4.4) with the exhaust k, C1-regularised within ``delta`` of beta = 1."""
    return thermo.flow_function_regularized(1.0 / expansion_ratio, scales.k, delta)


@jax.jit
def _psi_batch(scales, ratio, delta):
    return nozzle_flow_function(scales, ratio, delta)


@dataclass(frozen=True)
class JKEffectiveArea(AbstractTurbineFamily):
    """Jensen & Kristensen effective-area nozzle, fixed geometry (module docstring).

    Options: ``degree`` of the area polynomial in beta (1 or 2), ``delta`` (regularisation band).
    """

    name = "jk_effective_area"
    supports_vgt = False
    description = ("Jensen & Kristensen (spec 3.3): isentropic nozzle flow with an effective area polynomial "
                   "in expansion ratio, speed-linear coefficients; fixed geometry")

    degree: int = 1
    delta: float = 0.01

    def __post_init__(self):
        super().__post_init__()
        if int(self.degree) not in (1, 2):
            raise FamilyError(f"jk_effective_area: degree must be 1 or 2, got {self.degree!r}")
        if not 0.0 < float(self.delta) < 0.2:
            raise FamilyError(f"delta must be in (0, 0.2), got {self.delta!r}")

    def mass_flow(self, params, scales, speed, expansion_ratio, vane):
        a_t = effective_area(params["flow"]["k"], scales, speed, expansion_ratio)
        return scales.flow_ref * a_t * nozzle_flow_function(scales, expansion_ratio, self.delta)

    def init_params(self, m: TurbineMap, scales: sc.TurbineScales) -> dict:
        """Linear least squares of the relative flow error in the k_ij (exact for this linear model)."""
        pts = padded_points(m)
        psi = np.asarray(_psi_batch(scales, jnp.asarray(pts["ratio"]), float(self.delta)))
        s = pts["speed"] / scales.speed_ref
        x = pts["ratio"] - 1.0
        cols = [c for i in range(int(self.degree) + 1) for c in (x**i, s * x**i)]
        D = np.column_stack(cols) * (scales.flow_ref * psi / pts["flow"])[:, None]
        w = pts["weight"]
        sol, *_ = np.linalg.lstsq(D * w[:, None], w, rcond=None)
        return {"flow": {"k": sol.reshape(int(self.degree) + 1, 2)}, "eff": {"a": initial_efficiency(self, m, scales)}}
