"""The Canova turbine family fitted by the source's staged procedure (thesis §2.5, spec 03 §3.2).

The stages (n per vane position from its mean efficiency, m_max from a parabola in expansion ratio, Omega
from an extra point far out, Cd at every point and as a parabola in expansion ratio, the geometry factor g
by a grid search) are in :mod:`jturbo.turbine.canova_stages`. The efficiency coefficients are fitted per
vane position exactly as in the joint family (the source's per-position fit with linear interpolation
between positions). The source reports flow errors "up to 15 %"; every fit records its RMS and maximum
flow error against that in its notes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jturbo.maps import TurbineMap
from jturbo.turbine import scales as sc
from jturbo.turbine.base import (FamilyError, TurbineFit, check_direction, finish, fit_efficiency_stage,
                                 has_efficiency_data, initial_efficiency, padded_points)
from jturbo.turbine.canova import CanovaTurbine, mean_exponents
from jturbo.turbine.canova_stages import (  # noqa: F401  (the stages, re-exported)
    BETA_FAR,
    CD_FAR,
    G_GRID,
    SOURCE_MAX_ERROR_PCT,
    staged_flow_search,
    to_joint_convention,
)


@dataclass(frozen=True)
class CanovaTurbineStaged(CanovaTurbine):
    """Canova turbine fitted with the source's staged procedure (module docstring).

    Options: ``exducer_ratio`` r_out / r_in for beta_0 (None: grid choice of g), ``beta_far`` (20). The
    source's method implies ``vane_model="interp"``, ``exponent="mean"`` and the plain quadratic Cd
    (``monotone_cd=False``).
    """

    name = "canova_turbine_staged"
    description = ("Canova turbine grey box (spec 3.2) with the source's staged fit: n per vane from the mean "
                   "efficiency, Omega from a 2nd-order flow extrapolation and an extra point Cd(20) = 1, Cd "
                   "quadratic in expansion ratio per vane position")

    exducer_ratio: float | None = None
    beta_far: float = BETA_FAR
    monotone_cd: bool = False

    def __post_init__(self):
        super().__post_init__()
        if self.vane_model != "interp" or self.exponent != "mean" or self.monotone_cd:
            raise FamilyError("canova_turbine_staged is the source's procedure: vane_model='interp', exponent='mean', "
                              "monotone_cd=False")
        if self.exducer_ratio is not None and not 0.0 <= float(self.exducer_ratio) < 1.0:
            raise FamilyError(f"exducer_ratio r_out/r_in must be in [0, 1), got {self.exducer_ratio!r}")
        if not float(self.beta_far) > 2.0:
            raise FamilyError(f"beta_far must be well beyond the critical ratio (> 2), got {self.beta_far!r}")

    def fit_procedure(self, m: TurbineMap, direction: str = "I", *, max_steps: int | None = None, **lsq) -> TurbineFit:
        check_direction(self, direction)
        self.check_map(m)
        max_steps = self.max_steps if max_steps is None else int(max_steps)
        scales, nominal = sc.scales_for(m)
        notes, results = [], {}
        eff = {"a": initial_efficiency(self, m, scales)}
        eff_fitted = False
        if has_efficiency_data(self, m):
            a, res_e, n_e = fit_efficiency_stage(self, m, scales, padded_points(m), max_steps=max_steps, **lsq)
            eff, eff_fitted = {"a": a}, True
            results["efficiency"] = res_e
            notes += n_e
        else:
            notes.append(f"{self.name}: the map has no efficiency data; this fit predicts no efficiency")
        n, n_notes = mean_exponents(m, scales, self.eff_weights(m))
        notes += n_notes
        g = None if self.exducer_ratio is None else 1.0 - float(self.exducer_ratio) ** 2
        st = staged_flow_search(m, scales, n, g, beta_far=self.beta_far, delta=self.delta)
        flow = to_joint_convention(st, scales)
        flow["g"] = np.asarray(st["g"])
        how = "from exducer_ratio" if g is not None else "chosen on the grid 0..0.95 (smallest staged RMS error)"
        notes.append(f"{self.name}: rotor geometry factor g = 1 - (r_out/r_in)^2 = {st['g']:.2f} {how}")
        for j, xi in enumerate(np.asarray(scales.vanes)):
            notes.append(f"vane {xi:g}: n = {st['n'][j]:.4f}, m_max = {st['m_max'][j]:.6g}"
                         f"{'' if st['concave'][j] else ' (flow parabola not concave: largest measured flow)'}, "
                         f"Omega = {st['omega'][j]:.6g} [map flow unit per unit f] with Cd({self.beta_far:g}) = 1, "
                         f"Cd = {st['c'][j][0]:.5g} beta^2 + {st['c'][j][1]:.5g} beta + {st['c'][j][2]:.5g}")
        notes.append(f"{self.name}: staged flow error RMS {st['rms_pct']:.2f} %, max {st['max_pct']:.2f} % "
                     f"(the source reports errors up to {SOURCE_MAX_ERROR_PCT:g} %)")
        params = {"flow": flow, "eff": eff}
        return finish(self, m, scales, nominal, params, results, notes, efficiency_fitted=eff_fitted,
                      extra={"staged": st})
