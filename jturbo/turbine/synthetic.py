"""SYNTHETIC variable-geometry turbine maps from the Canova turbine equations (spec 03 §3.1–3.2).

No cleanly licensed multi-vane VGT map exists publicly, so the VGT tests and examples use maps made
here. **Their output is synthetic, never measured data**: the map's name, source and notes say
SYNTHETIC. Given the seed, a map is reproducible bit for bit.

The turbine (documented defaults, :class:`SyntheticVGT`) is a small automotive VGT of the size used on
1.5–2.0 l diesel engines:

- rotor inlet diameter 39 mm (r_in = 19.5 mm); rotor geometry factor g = 1 - (r_out/r_in)^2 = 0.6
  (r_out/r_in = 0.63) for the zero-flow ratio beta_0(N) of (2.52);
- map reference state T_ref = 873.15 K, p_ref = 101325 Pa, exhaust gas R = 288, cp = 1150 J/(kg K);
- 4 vane positions xi = 0.1, 0.4, 0.7, 1.0 (1 = open), 5 corrected speed lines 80–200 krpm
  (tip speed 163–408 m/s), 7 points a line;
- effective inlet area Omega(xi) = (1.6 + 3.2 xi - 0.6 xi^2) cm^2 (1.9–4.2 cm^2, rising with opening);
- discharge coefficient Cd = (0.75 + 0.05 xi) + (0.12 - 0.04 xi)(beta - 1) - 0.01 (beta - 1)^2
  (0.75–0.99 on the map, rising with beta up to beta = 5);
- efficiency eta = eta*(xi, s) - c(s) (U/C - x*(xi))^2 with s = N / 200 krpm,
  eta* = 0.60 + 0.16 xi - 0.12 xi^2 + 0.05 s (peak 0.64–0.70), x* = 0.66 - 0.04 xi (peak U/C
  0.62–0.66), c = 1.6 - 0.4 s — i.e. (2.46) with coefficients quadratic in xi;
- polytropic exponent (2.50) ``exponent="mean"``: n of each vane position from the mean of its points'
  true efficiency (the source's convention), or ``"local"``: from the true efficiency at each point.

Point spacing: each speed line spans the expansion ratios at which U/C runs from 0.9 to 0.42 (clipped to
1.08–3.6, so low-speed lines sit at low expansion ratio and high-speed lines reach 3.6, as on a gas
stand), 7 points evenly spaced with a seeded jitter of +-15 % of the spacing. Noise (seeded, Gaussian):
relative flow noise ``flow_noise`` (default 0.5 %) and absolute efficiency noise ``efficiency_noise``
(0.5 points). ``low_ratio_artefact`` subtracts ``A exp(-(beta - 1) / 0.15)`` from the measured
efficiency, a heat-transfer-like artefact at low expansion ratio (spec 03 §3.5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jturbo import thermo
from jturbo.maps import MapMeta, TurbineMap

SPEEDS_RPM = (80e3, 110e3, 140e3, 170e3, 200e3)
VANES = (0.1, 0.4, 0.7, 1.0)
T_REF_K = 873.15
P_REF_PA = 101325.0
DIAMETER_M = 0.039
ARTEFACT_SCALE = 0.15


def _poly(c, x):
    return sum(ci * np.asarray(x, float) ** i for i, ci in enumerate(c))


@dataclass(frozen=True)
class SyntheticVGT:
    """Physical parameters of the synthetic turbine (defaults in the module docstring).

    Polynomial coefficient tuples are lowest power first, in the vane position xi (area, Cd terms,
    eta*, x*) or in the relative speed s (eta* speed term, curvature c).
    """

    diameter_m: float = DIAMETER_M
    geometry: float = 0.6
    T_ref_K: float = T_REF_K
    p_ref_Pa: float = P_REF_PA
    gas: thermo.Gas = thermo.EXHAUST
    area_cm2: tuple = (1.6, 3.2, -0.6)
    cd0: tuple = (0.75, 0.05)
    cd1: tuple = (0.12, -0.04)
    cd2: tuple = (-0.01,)
    eta_peak: tuple = (0.60, 0.16, -0.12)
    eta_peak_speed: float = 0.05
    uc_peak: tuple = (0.66, -0.04)
    curvature: tuple = (1.6, -0.4)
    speed_ref_rpm: float = SPEEDS_RPM[-1]
    exponent: str = "mean"

    @property
    def radius_m(self) -> float:
        return self.diameter_m / 2.0

    # ---- the true model (numpy, spec (2.45)-(2.52)) --------------------------------------------------
    def blade_speed_ratio(self, speed_rpm, beta):
        return np.asarray(thermo.blade_speed_ratio(np.asarray(speed_rpm, float), self.radius_m,
                                                   np.asarray(beta, float), self.T_ref_K, self.gas))

    def eff_coefficients(self, xi) -> np.ndarray:
        """a1..a6 of (2.46) (s = N / speed_ref_rpm) at vane position(s) xi: shape xi.shape + (6,)."""
        xi = np.asarray(xi, float)
        e0, e1 = _poly(self.eta_peak, xi), self.eta_peak_speed + 0.0 * xi
        xs = _poly(self.uc_peak, xi)
        c0, c1 = self.curvature[0] + 0.0 * xi, self.curvature[1] + 0.0 * xi
        return np.stack([e0 - c0 * xs**2, e1 - c1 * xs**2, 2 * c0 * xs, 2 * c1 * xs, -c0, -c1], axis=-1)

    def efficiency(self, speed_rpm, beta, xi):
        a = self.eff_coefficients(xi)
        s = np.asarray(speed_rpm, float) / self.speed_ref_rpm
        x = self.blade_speed_ratio(speed_rpm, beta)
        terms = np.stack([np.ones_like(x), s, x, s * x, x * x, s * x * x], axis=-1)
        return np.sum(terms * a, axis=-1)

    def discharge_coefficient(self, beta, xi):
        b = np.asarray(beta, float) - 1.0
        return _poly(self.cd0, xi) + _poly(self.cd1, xi) * b + _poly(self.cd2, xi) * b**2

    def cd_polynomial(self, xi) -> np.ndarray:
        """(c2, c1, c0) of Cd = c0 + c1 beta + c2 beta^2 at one vane position (``numpy.polyval`` order)."""
        a0, a1, a2 = _poly(self.cd0, xi), _poly(self.cd1, xi), _poly(self.cd2, xi)
        return np.array([a2, a1 - 2 * a2, a0 - a1 + a2])

    def area_m2(self, xi):
        return _poly(self.area_cm2, xi) * 1e-4

    def zero_flow_ratio(self, speed_rpm):
        r_out = self.radius_m * np.sqrt(1.0 - self.geometry)
        return np.asarray(thermo.zero_flow_expansion_ratio(np.asarray(speed_rpm, float), self.radius_m, r_out,
                                                           self.T_ref_K, self.gas))

    def mass_flow(self, speed_rpm, beta, xi, n):
        """Corrected mass flow [kg/s]: m_corr = Cd Omega f(beta_eff; n) p_ref / sqrt(R T_ref), spec (2.48)."""
        beta_eff = np.asarray(beta, float) - self.zero_flow_ratio(speed_rpm) + 1.0
        f = np.asarray(thermo.polytropic_flow_function(beta_eff, np.asarray(n, float), 0.01))
        return (self.discharge_coefficient(beta, xi) * self.area_m2(xi) * f * self.p_ref_Pa
                / np.sqrt(float(self.gas.R) * self.T_ref_K))


@dataclass
class SyntheticTruth:
    """What a synthetic map was made from: the turbine, the exponent of each point and vane position."""

    turbine: SyntheticVGT
    vanes: np.ndarray
    speeds_rpm: np.ndarray
    n_vane: np.ndarray
    n_point: np.ndarray
    efficiency: np.ndarray
    mass_flow: np.ndarray
    options: dict = field(default_factory=dict)

    def canova_flow_params(self, ratio_ref: float, flow_ref: float) -> dict:
        """The true per-vane flow parameters in the convention of :mod:`jturbo.turbine.canova`.

        ``area`` = Omega Cd(beta_ref) p_ref / (sqrt(R T_ref) m_ref), ``cd`` = [Cd'(beta_ref) beta_ref,
        c2 beta_ref^2] / Cd(beta_ref), ``n`` per vane, ``g``.
        """
        t = self.turbine
        br = float(ratio_ref)
        area, cd = [], []
        for xi in self.vanes:
            c = t.cd_polynomial(xi)
            c_br = float(np.polyval(c, br))
            area.append(t.area_m2(xi) * c_br * t.p_ref_Pa / np.sqrt(float(t.gas.R) * t.T_ref_K) / flow_ref)
            cd.append([float(np.polyval(np.polyder(c), br)) * br / c_br, c[0] * br**2 / c_br])
        return {"area": np.asarray(area), "cd": np.asarray(cd), "n": np.asarray(self.n_vane), "g": t.geometry}

    def mass_flow_at(self, speed_rpm, beta, xi):
        """True flow [kg/s] anywhere; the exponent is the local one (``exponent="local"``) or, for "mean",
        that of the nearest measured vane position interpolated linearly."""
        t = self.turbine
        if t.exponent == "local":
            n = thermo.polytropic_exponent(t.efficiency(speed_rpm, beta, xi), t.gas.k)
        else:
            n = np.interp(xi, self.vanes, self.n_vane)
        return t.mass_flow(speed_rpm, beta, xi, n)


def line_ratios(t: SyntheticVGT, speed_rpm: float, n: int, rng, uc_range=(0.9, 0.42), clip=(1.08, 3.6)):
    """Expansion ratios of one speed line: U/C from 0.9 to 0.42, clipped, evenly spaced, +-15 % jitter."""
    u = float(thermo.blade_tip_speed(speed_rpm, t.radius_m))
    lo_hi = [float(thermo.expansion_ratio_from_blade_speed_ratio(x, speed_rpm, t.radius_m, t.T_ref_K, t.gas))
             for x in uc_range]
    lo, hi = max(min(lo_hi), clip[0]), min(max(lo_hi), clip[1])
    if not hi > lo or not np.isfinite(u):
        raise ValueError(f"speed {speed_rpm:g} rpm gives no expansion ratio range within {clip}")
    b = np.linspace(lo, hi, n)
    step = (hi - lo) / max(n - 1, 1)
    b[1:-1] += rng.uniform(-0.15, 0.15, n - 2) * step
    return b


def synthetic_vgt_map(turbine: SyntheticVGT | None = None, *, vanes=VANES, speeds_rpm=SPEEDS_RPM,
                      points_per_line: int = 7, flow_noise: float = 0.005, efficiency_noise: float = 0.005,
                      low_ratio_artefact: float = 0.0, seed: int = 0) -> tuple[TurbineMap, SyntheticTruth]:
    """A SYNTHETIC VGT map and its truth (see module docstring); reproducible for a given seed."""
    t = SyntheticVGT() if turbine is None else turbine
    if t.exponent not in ("mean", "local"):
        raise ValueError(f"exponent must be 'mean' or 'local', got {t.exponent!r}")
    vanes = np.asarray(sorted(vanes), float)
    if not 1 <= vanes.size <= 6 or np.any((vanes < 0) | (vanes > 1)):
        raise ValueError(f"1 to 6 vane positions in [0, 1] expected (3-6 for a VGT map), got {vanes.tolist()}")
    if points_per_line < 3:
        raise ValueError("points_per_line must be >= 3")
    rng = np.random.default_rng(seed)
    speed, beta, xi = [], [], []
    for v in vanes:
        for s in speeds_rpm:
            b = line_ratios(t, float(s), points_per_line, rng)
            speed.append(np.full(b.size, float(s)))
            beta.append(b)
            xi.append(np.full(b.size, v))
    speed, beta, xi = (np.concatenate(a) for a in (speed, beta, xi))
    eta = t.efficiency(speed, beta, xi)
    if t.exponent == "mean":
        n_vane = np.array([float(thermo.polytropic_exponent(eta[xi == v].mean(), t.gas.k)) for v in vanes])
        n_point = n_vane[np.searchsorted(vanes, xi)]
    else:
        n_point = np.asarray(thermo.polytropic_exponent(eta, t.gas.k))
        n_vane = np.array([n_point[xi == v].mean() for v in vanes])
    flow = t.mass_flow(speed, beta, xi, n_point)
    flow_meas = flow * (1.0 + flow_noise * rng.standard_normal(flow.size))
    eta_meas = (eta - low_ratio_artefact * np.exp(-(beta - 1.0) / ARTEFACT_SCALE)
                + efficiency_noise * rng.standard_normal(eta.size))
    options = {"seed": seed, "flow_noise": flow_noise, "efficiency_noise": efficiency_noise,
               "low_ratio_artefact": low_ratio_artefact, "points_per_line": points_per_line,
               "exponent": t.exponent}
    meta = MapMeta(
        kind="turbine",
        name=f"SYNTHETIC VGT map (jturbo.turbine.synthetic, seed {seed}) - not measured data",
        source="SYNTHETIC: generated by jturbo.turbine.synthetic from the Canova turbine equations (thesis "
               "(2.45)-(2.52)) with documented parameters of a small automotive VGT; not measured",
        T_ref_K=t.T_ref_K, p_ref_Pa=t.p_ref_Pa, diameter_m=t.diameter_m,
        speed_column="speed_corr_rpm", flow_column="mass_flow_corr_kg_s",
        notes=(("synthetic", "SYNTHETIC data, not measured"), ("expansion_ratio", "p_in/p_out"),
               ("efficiency", "isentropic, synthetic"),
               ("generator", ", ".join(f"{k}={v}" for k, v in options.items()))),
    )
    m = TurbineMap(speed=speed, mass_flow=flow_meas, expansion_ratio=beta, efficiency=eta_meas, vane_position=xi,
                   meta=meta)
    truth = SyntheticTruth(t, vanes, np.asarray(speeds_rpm, float), n_vane, n_point, eta, flow, options)
    return m, truth
