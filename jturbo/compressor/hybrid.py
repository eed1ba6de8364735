"""Hybrid grey box + MLS (thesis §2.4.2 and Figure 2.22, spec 02 §2.2): Canova at low speed, MLS in the map.

The thesis uses the Canova grey box "in the low speed area and the black box model in the operating
range" with a hard switch; here the two are blended C²-smoothly over a speed band (spec 02 §2.2: "a C¹
blend over a speed band, not a hard switch")::

    b(N)   = smoothstep5((N - N_a) / (N_b - N_a)),   smoothstep5(t) = 6t⁵ - 15t⁴ + 10t³ on [0, 1]
             (0 below, 1 above; value, first and second derivative continuous at both band edges)
    Pi(N, q)  = (1 - b) Pi_Canova(N, q)  + b Pi_MLS(N, q)
    eta(N, q) = (1 - b) eta_Canova(N, q) + b eta_MLS(N, q)

Both members are C¹ in (N, q) (Canova with its C² guards, MLS with C² Wendland weights), so the blend is
C¹ everywhere (and C² in N through the band). Efficiency of both lies in (0, 1), hence so does the blend.

Band rule: ``N_b`` = the lowest mapped speed line (the MLS is used alone on and above it: the whole
mapped range), ``N_a = N_b - band x`` (median spacing of the mapped speed lines), ``band`` = 1 by
default — i.e. the switch happens in the first line spacing below the map, where the MLS correction
is already fading into its trend. A map with a single line uses spacing = 25 % of its speed.

Flow limits: the upper line end is blended the same way, ``(1 - b) hi_Canova + b hi_MLS`` (each family's
own line end: Canova's Pi = 1 / pole guard, MLS's trend Pi = 1), lower limit 0.

Parameters: ``{"flow": {"canova": ..., "mls": ..., "band": [N_a, N_b]}, "eff": {"canova": ..., "mls": ...}}``.
Both members are fitted on all points of the map (each by its own fit; the MLS member with its default
trend, Canova on and below the map and the similarity trend above it, :mod:`jturbo.compressor.mls_trend`);
``physics_weight`` is passed to
the MLS member (its native penalised trend refit) and to the Canova member (the generic polish of
:mod:`jturbo.compressor.physics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from jturbo.compressor.base import AbstractCompressorFamily, CompressorFit, FamilyError, PhysicsPenalty
from jturbo.compressor.canova import Canova
from jturbo.compressor.memo import fit_once
from jturbo.family import NO_PENALTY
from jturbo.guards import smoothstep5
from jturbo.compressor.mls import MLS, line_spacing
from jturbo.maps import CompressorMap


def blend_weight(band, speed):
    """b(N) of the module docstring; ``band = [N_a, N_b]``."""
    return smoothstep5((speed - band[0]) / (band[1] - band[0]))


def speed_band(m: CompressorMap, band: float) -> np.ndarray:
    """[N_a, N_b] of the band rule (module docstring) [map speed unit]."""
    speeds = np.asarray(m.line_speeds, float)
    lo = float(speeds.min())
    spacing = line_spacing(m) * float(speeds.max()) if speeds.size > 1 else 0.25 * lo
    return np.array([lo - band * spacing, lo])


@dataclass(frozen=True)
class Hybrid(AbstractCompressorFamily):
    """Canova below the map, MLS in it, C² blend in speed (see module docstring).

    Options:
        band: width of the blend band below the lowest mapped line, in line spacings (> 0).
        mls: the MLS member (its options: weight, basis, trend, ...).
        canova: the Canova member.
    """

    name = "hybrid"
    directions = ("II",)
    predicts_efficiency = True
    flags_extrapolation = True
    relative_cost = 1.5
    description = ("hybrid (thesis Figure 2.22): Canova grey box at low speed, MLS in the mapped range, "
                   "C2 smoothstep blend over one line spacing below the map")

    band: float = 1.0
    mls: MLS = field(default_factory=MLS)
    canova: Canova = field(default_factory=Canova)

    def __post_init__(self):
        if not (np.isfinite(self.band) and self.band > 0):
            raise FamilyError(f"hybrid: band must be > 0 line spacings, got {self.band!r}")

    def init_params(self, m: CompressorMap, scales) -> dict:
        pc = self.canova.init_params(m, scales)
        pm = self.mls.init_params(m, scales)
        return {"flow": {"canova": pc["flow"], "mls": pm["flow"], "band": speed_band(m, self.band)},
                "eff": {"canova": pc["eff"], "mls": pm["eff"]}}

    @staticmethod
    def _members(params):
        f, e = params["flow"], params["eff"]
        return {"flow": f["canova"], "eff": e["canova"]}, {"flow": f["mls"], "eff": e["mls"]}

    def pressure_ratio(self, params, scales, speed, mass_flow):
        pc, pm = self._members(params)
        b = blend_weight(params["flow"]["band"], speed)
        return ((1.0 - b) * self.canova.pressure_ratio(pc, scales, speed, mass_flow)
                + b * self.mls.pressure_ratio(pm, scales, speed, mass_flow))

    def efficiency(self, params, scales, speed, mass_flow):
        pc, pm = self._members(params)
        b = blend_weight(params["flow"]["band"], speed)
        return ((1.0 - b) * self.canova.efficiency(pc, scales, speed, mass_flow)
                + b * self.mls.efficiency(pm, scales, speed, mass_flow))

    def flow_limits(self, params, scales, speed):
        pc, pm = self._members(params)
        b = blend_weight(params["flow"]["band"], speed)
        _, hc = self.canova.flow_limits(pc, scales, speed)
        _, hm = self.mls.flow_limits(pm, scales, speed)
        return jnp.zeros_like(speed), (1.0 - b) * hc + b * hm

    memory_reason = ("its MLS member's radius fit evaluates the MLS kernel at every pair of "
                                    "map points")

    def fit_memory_bytes(self, n_points: int, n_lines: int) -> float:
        """Estimated peak memory of :meth:`fit` [bytes]: that of the MLS member (the Canova member's is
        linear in the points and small)."""
        return self.mls.fit_memory_bytes(n_points, n_lines)

    def member_families(self) -> tuple:
        """The families this one fits inside its own fit (the lab fits them in the same process first,
        so that :func:`jturbo.compressor.memo.fit_once` can reuse their fits)."""
        return (self.canova, self.mls)

    def extrapolating(self, params, scales, speed, mass_flow):
        """True outside the data hull (that of the MLS member)."""
        _, pm = self._members(params)
        return self.mls.extrapolating(pm, scales, speed, mass_flow)

    def fit_procedure(self, m: CompressorMap, direction: str = "II", **options) -> CompressorFit:
        """Both members by their own plain fits (no penalty), blended."""
        return self.fit_map(m, direction, NO_PENALTY, **options)

    def fit_map(self, m: CompressorMap, direction: str, penalty: PhysicsPenalty, **options) -> CompressorFit:
        """Each member fitted with ``penalty`` (the MLS member by its penalised trend refit, the Canova
        member by the generic polish), then blended."""
        # inside a comparison the lab has usually fitted these very members on this very map already
        fc = fit_once(self.canova, m, "II", penalty=penalty, **options)
        fm = fit_once(self.mls, m, "II", penalty=penalty, **options)
        params = {"flow": {"canova": fc.params["flow"], "mls": fm.params["flow"],
                           "band": speed_band(m, self.band)},
                  "eff": {"canova": fc.params["eff"], "mls": fm.params["eff"]}}
        results = {f"canova_{k}": r for k, r in fc.results.items()}
        results.update({f"mls_{k}": r for k, r in fm.results.items()})
        fit = CompressorFit(self, params, fm.scales, "II", results, fm.nominal, map_name=m.meta.name,
                            efficiency_fitted=bool(fc.has_efficiency and fm.has_efficiency))
        a, b = params["flow"]["band"]
        fit.notes.append(f"hybrid: Canova below {a:.6g}, MLS above {b:.6g} (map speed unit), C2 blend between")
        fit.notes.extend(f"[canova] {n}" for n in fc.notes)
        fit.notes.extend(f"[mls] {n}" for n in fm.notes)
        return fit
