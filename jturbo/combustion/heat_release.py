"""Apparent heat release, burned fraction, burn angles, IMEP and pressure peak (spec 04 §4.2).

First law for the closed cylinder (ideal gas, no mass exchange, sensible internal energy, wall heat
and crevice flow lumped into the *apparent* heat release)::

    dQ/dtheta = gamma/(gamma - 1) * p * dV/dtheta + 1/(gamma - 1) * V * dp/dtheta            spec 04 §4.2

With gamma = gamma(T) this is still exact for an ideal gas of fixed composition (du = c_v(T) dT,
T = pV/(mR)); gamma(T) is taken from :func:`jturbo.thermo.k_air` (NASA-7 polynomials; or
:func:`jturbo.thermo.k_exhaust` for a given air excess ratio), with the mean gas temperature
T = p V / (m R) and the trapped mass m fixed by a reference state (p, V, T) at a reference angle.

Pipeline of :func:`analyze_trace`: pegging (:mod:`jturbo.combustion.pegging`, optional) -> optional TDC
shift -> Savitzky-Golay smoothing and differentiation (:mod:`jturbo.combustion.smoothing`) -> apparent
heat-release rate [J/deg] -> cumulative heat release [J] -> burned fraction (normalised between its
minimum before and its maximum after the burn) -> CA10/CA50/CA90 -> IMEP and peak pressure.

IMEP (spec 04 §4.2): IMEP = (1/V_d) * integral p dV, trapezoidal in V over the samples:
    *net* over the full 720 deg cycle (needs a full-cycle trace), *gross* over -180...+180 deg
    (compression and expansion strokes), and always the value over the samples present ("window").
A constant pegging offset does not change the net or gross IMEP (closed or V(-180) = V(180) paths).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jturbo import thermo
from jturbo.combustion import geometry as geo
from jturbo.combustion.pegging import PeggingCheck, detect_pegging
from jturbo.combustion.smoothing import savgol_filter
from jturbo.errors import JturboError, TraceValidationError
from jturbo.traces import EngineGeometry, PressureTrace

DEFAULT_GAMMA = 1.35


# --- pure kernels ------------------------------------------------------------------------------------


def hrr_from_derivatives(p, dp_dtheta, V, dV_dtheta, gamma):
    """Apparent heat-release rate [J/deg] from p [Pa], dp/dtheta [Pa/deg], V [m^3], dV/dtheta [m^3/deg] (spec 04 §4.2)."""
    return gamma / (gamma - 1.0) * p * dV_dtheta + 1.0 / (gamma - 1.0) * V * dp_dtheta


def gas_temperature(p, V, mass_R):
    """Mean gas temperature T = p V / (m R) [K]; ``mass_R`` = m R [J/K]."""
    return p * V / mass_R


def gamma_of_temperature(T, lam=None):
    """gamma(T): dry air (``lam=None``) or diesel exhaust at air excess ratio ``lam`` (jturbo.thermo, NASA-7).

    JAX in, JAX out; numpy in, numpy out (evaluated by one jitted call)."""
    if isinstance(T, jax.Array):
        return thermo.k_air(T) if lam is None else thermo.k_exhaust(T, lam)
    return np.asarray(_gamma_jit(jnp.asarray(T, float), None if lam is None else float(lam)))


@partial(jax.jit, static_argnums=1)
def _gamma_jit(T, lam):
    return thermo.k_air(T) if lam is None else thermo.k_exhaust(T, lam)


def cumulative_trapezoid(y, x):
    """Running integral of y dx from x[0] (same length as x, starting at 0); numpy or JAX like the inputs."""
    xp = geo.array_namespace(y, x)
    y, x = xp.asarray(y), xp.asarray(x)
    inc = 0.5 * (y[1:] + y[:-1]) * (x[1:] - x[:-1])
    return xp.concatenate([xp.zeros(1), xp.cumsum(inc)])


def pv_work(p, V):
    """integral p dV [J] along the samples (trapezoidal in V)."""
    xp = geo.array_namespace(p, V)
    p, V = xp.asarray(p), xp.asarray(V)
    return xp.sum(0.5 * (p[1:] + p[:-1]) * (V[1:] - V[:-1]))


# --- analysis on arrays --------------------------------------------------------------------------------


def apparent_heat_release_rate(theta_deg, p_Pa, geometry: EngineGeometry, *, gamma=DEFAULT_GAMMA,
                               window: int = 9, order: int = 3, mass_R=None, lam=None, smooth: bool = True):
    """(dQ/dtheta [J/deg], smoothed p [Pa], T [K] or None) on a uniform grid.

    ``gamma``: a number (constant) or ``"T"`` for gamma(T) (then ``mass_R`` = m R [J/K] of the trapped
    charge is required; see :func:`trapped_mass_R`). The pressure and its derivative come from one
    Savitzky-Golay fit (``window`` samples, degree ``order``; ``smooth=False`` uses central differences).
    """
    th = np.asarray(theta_deg, float)
    p = np.asarray(p_Pa, float)
    d = np.diff(th)
    step = float(np.median(d))
    if np.max(np.abs(d - step)) > 1e-6 * max(step, 1e-12):
        raise TraceValidationError("heat-release analysis needs a uniform crank-angle grid", column="crank_angle",
                                   expected="a constant sample spacing")
    if smooth:
        ps = savgol_filter(p, window, order, 0, step)
        dps = savgol_filter(p, window, order, 1, step)
    else:
        ps, dps = p, np.gradient(p, step)
    V = geo.volume(th, geometry)
    dV = geo.dvolume_dtheta(th, geometry)
    if isinstance(gamma, str):
        if gamma != "T":
            raise JturboError(f"gamma must be a number or 'T' (temperature dependent), got '{gamma}'")
        if mass_R is None:
            raise JturboError("gamma(T) needs the trapped mass: pass mass_R = m R (see trapped_mass_R)")
        T = gas_temperature(ps, V, mass_R)
        g = gamma_of_temperature(T, lam)
    else:
        T = None if mass_R is None else gas_temperature(ps, V, mass_R)
        g = float(gamma)
    return hrr_from_derivatives(ps, dps, V, dV, g), ps, T


def trapped_mass_R(theta_deg, p_Pa, geometry: EngineGeometry, T_ref_K: float, theta_ref_deg: float) -> float:
    """m R = p V / T at the reference angle (e.g. IVC with the intake temperature) [J/K]."""
    th = np.asarray(theta_deg, float)
    p_ref = float(np.interp(theta_ref_deg, th, np.asarray(p_Pa, float)))
    return p_ref * float(geo.volume(theta_ref_deg, geometry)) / float(T_ref_K)


def burned_fraction(theta_deg, Q_J, *, hrr=None, search_deg=None):
    """Burned mass fraction from the cumulative apparent heat release.

    End of combustion (EOC): the maximum of Q. Start (SOC): with ``hrr`` given, the last sample before
    the heat-release-rate peak where the rate is <= 0 (robust against a slow drift of Q during
    compression); otherwise, or when the rate never drops to 0, the minimum of Q before EOC. Then
    x = (Q - Q_soc)/(Q_eoc - Q_soc), 0 before SOC, 1 after EOC. ``search_deg`` = (lo, hi) limits where
    SOC and EOC are looked for (default: the whole trace). Returns (x, theta_soc, theta_eoc).
    """
    th, Q = np.asarray(theta_deg, float), np.asarray(Q_J, float)
    m = np.ones_like(th, bool) if search_deg is None else (th >= search_deg[0]) & (th <= search_deg[1])
    idx = np.flatnonzero(m)
    if idx.size < 3:
        raise JturboError("burned fraction: the search window holds fewer than 3 samples")
    i_max = idx[int(np.argmax(Q[idx]))]
    before = idx[idx <= i_max]
    i_min = before[int(np.argmin(Q[before]))]
    if hrr is not None:
        r = np.asarray(hrr, float)
        i_peak = before[int(np.argmax(r[before]))]
        nonpos = before[(before < i_peak) & (r[before] <= 0.0)]
        if nonpos.size:
            i_min = int(nonpos[-1])
    span = Q[i_max] - Q[i_min]
    if not span > 0:
        raise JturboError("burned fraction: the cumulative heat release does not rise (no combustion found)")
    x = np.clip((Q - Q[i_min]) / span, 0.0, 1.0)
    x[: i_min + 1] = 0.0
    x[i_max:] = 1.0
    return x, float(th[i_min]), float(th[i_max])


def burn_angles(theta_deg, xb, fractions=(0.1, 0.5, 0.9)) -> dict[str, float]:
    """Crank angles where the burned fraction first reaches each fraction (linear interpolation): CA10, CA50, ..."""
    th, x = np.asarray(theta_deg, float), np.asarray(xb, float)
    out = {}
    for f in fractions:
        k = np.flatnonzero(x >= f)
        if k.size == 0 or k[0] == 0:
            out[f"CA{round(100 * f):d}"] = float(th[k[0]]) if k.size else float("nan")
            continue
        i = int(k[0])
        x0, x1 = x[i - 1], x[i]
        out[f"CA{round(100 * f):d}"] = float(th[i - 1] + (f - x0) / (x1 - x0) * (th[i] - th[i - 1]))
    return out


@dataclass(frozen=True)
class ImepResult:
    """IMEP [Pa]: net (full cycle), gross (-180...180 deg), and over the samples present (window)."""

    net_Pa: float | None
    gross_Pa: float | None
    window_Pa: float
    window_deg: tuple[float, float]
    work_window_J: float
    displacement_m3: float

    @property
    def indicated_work_J(self) -> float:
        """Net indicated work per cycle if a full cycle is present, else the work over the window [J]."""
        return (self.net_Pa if self.net_Pa is not None else self.window_Pa) * self.displacement_m3


def imep(theta_deg, p_Pa, geometry: EngineGeometry) -> ImepResult:
    """Net, gross and window IMEP of a single-cycle trace (module docstring)."""
    th, p = np.asarray(theta_deg, float), np.asarray(p_Pa, float)
    V = np.asarray(geo.volume(th, geometry))
    vd = float(geo.displacement(geometry))
    step = float(np.median(np.diff(th)))
    w_all = float(pv_work(p, V))
    net = None
    if th[-1] - th[0] >= 720.0 - 1.5 * step:
        # close the cycle: the last sample joins the first one, 720 deg later
        Vc = np.append(V, V[0])
        pc = np.append(p, p[0])
        net = float(pv_work(pc, Vc)) / vd
    gross = None
    if th[0] <= -180.0 + 1e-9 and th[-1] >= 180.0 - 1e-9:
        m = (th >= -180.0 - 1e-9) & (th <= 180.0 + 1e-9)
        gross = float(pv_work(p[m], V[m])) / vd
    return ImepResult(net, gross, w_all / vd, (float(th[0]), float(th[-1])), w_all, vd)


def peak_pressure(theta_deg, p_Pa) -> tuple[float, float]:
    """(p_max [Pa], theta at p_max [deg]) with a parabola through the three samples around the maximum."""
    th, p = np.asarray(theta_deg, float), np.asarray(p_Pa, float)
    i = int(np.argmax(p))
    if 0 < i < p.size - 1:
        y0, y1, y2 = p[i - 1], p[i], p[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            s = 0.5 * (y0 - y2) / den
            h = th[i + 1] - th[i]
            return float(y1 - 0.25 * (y0 - y2) * s), float(th[i] + s * h)
    return float(p[i]), float(th[i])


# --- the whole analysis of a trace -----------------------------------------------------------------------


@dataclass(frozen=True)
class HeatReleaseAnalysis:
    """Result of :func:`analyze_trace` (arrays over the analysed window; SI units, angles in deg)."""

    theta_deg: np.ndarray
    pressure_Pa: np.ndarray           # pegged (and TDC-shifted) pressure, unsmoothed
    pressure_smooth_Pa: np.ndarray
    volume_m3: np.ndarray
    hrr_J_deg: np.ndarray
    cumulative_J: np.ndarray
    burned_fraction: np.ndarray
    temperature_K: np.ndarray | None
    gamma: object
    soc_deg: float
    eoc_deg: float
    burn_angles_deg: dict
    q_apparent_J: float               # Q_max - Q_min of the cumulative apparent heat release
    imep: ImepResult
    p_max_Pa: float
    theta_p_max_deg: float
    pegging: PeggingCheck | None
    tdc_shift_deg: float
    fuel_energy_J: float | None
    notes: tuple = field(default_factory=tuple)

    @property
    def apparent_combustion_efficiency(self) -> float | None:
        """Q_apparent / (m_f LHV): a lower bound of the fuel energy release (wall heat loss not included)."""
        return None if self.fuel_energy_J is None else self.q_apparent_J / self.fuel_energy_J

    @property
    def indicated_efficiency(self) -> float | None:
        """Net (or, for partial traces, window) indicated work / (m_f LHV)."""
        return None if self.fuel_energy_J is None else self.imep.indicated_work_J / self.fuel_energy_J

    def summary(self) -> dict:
        out = {
            "p_max_bar": self.p_max_Pa / 1e5, "theta_p_max_deg": self.theta_p_max_deg,
            "imep_net_bar": None if self.imep.net_Pa is None else self.imep.net_Pa / 1e5,
            "imep_gross_bar": None if self.imep.gross_Pa is None else self.imep.gross_Pa / 1e5,
            "imep_window_bar": self.imep.window_Pa / 1e5, "soc_deg": self.soc_deg, "eoc_deg": self.eoc_deg,
            **{k + "_deg": v for k, v in self.burn_angles_deg.items()},
            "q_apparent_J": self.q_apparent_J, "fuel_energy_J": self.fuel_energy_J,
            "pegging_offset_bar": None if self.pegging is None else self.pegging.applied.offset_Pa / 1e5,
            "pegging_detected": None if self.pegging is None else self.pegging.detected,
            "tdc_shift_deg": self.tdc_shift_deg,
        }
        return out


def analyze_trace(trace: PressureTrace, *, peg: str | None = "auto", gamma="auto", window_deg=None,
                  tdc_shift_deg: float = 0.0, sg_window: int | None = None, sg_order: int = 3,
                  T_ref_K: float | None = None, theta_ref_deg: float | None = None, lam=None,
                  burn_search_deg=None, progress=None) -> HeatReleaseAnalysis:
    """Analyse a single-cycle trace (module docstring).

    Args:
        peg: ``"auto"`` (:func:`~jturbo.combustion.pegging.detect_pegging`, correct when detected),
            ``"always"`` (apply its offset), ``None`` (use the pressure as given).
        gamma: constant ratio of specific heats, ``"T"`` for gamma(T) (needs a reference temperature:
            ``T_ref_K`` or the operating point's intake/initial temperature), or ``"auto"``: gamma(T) when a
            reference temperature is known, else the constant ``DEFAULT_GAMMA``.
        window_deg: (lo, hi) angles analysed for heat release (default: -90...+120 deg, clipped to the trace).
        tdc_shift_deg: delta with theta_true = theta_meas - delta (e.g. from the single-zone fit).
        sg_window: Savitzky-Golay window in samples (default: the odd number closest to 3 deg).
        theta_ref_deg: angle of the reference state for m R (default IVC if known, else the window start).
        burn_search_deg: where the burned-fraction extrema are sought (default: the window).
        progress: ``progress(message)`` called at the start of each stage (pegging check, heat release)
            and with its outcome (e.g. the CLI prints the lines on stderr); None: silent.
    """
    say = progress if progress is not None else (lambda message: None)
    g = trace.require_geometry()
    if trace.cycle is not None:
        trace = trace.mean_cycle()
    th_all = np.asarray(trace.crank_angle_deg, float) - float(tdc_shift_deg)
    p_all = np.asarray(trace.pressure_Pa, float)
    op = trace.operating
    notes = []
    check = None
    if peg is not None:
        say("pegging check (intake BDC / polytropic compression)")
        check = detect_pegging(th_all, p_all, g, op.intake_pressure_Pa)
        if peg == "always" or (peg == "auto" and check.detected):
            p_all = p_all + check.applied.offset_Pa
            notes.append(check.message)
        elif peg not in ("auto", "always"):
            raise JturboError(f"peg must be 'auto', 'always' or None, got {peg!r}")
    lo, hi = window_deg if window_deg is not None else (-90.0, 120.0)
    lo, hi = max(lo, th_all[0]), min(hi, th_all[-1])
    m = (th_all >= lo) & (th_all <= hi)
    th, p = th_all[m], p_all[m]
    step = float(np.median(np.diff(th)))
    if sg_window is None:
        sg_window = max(5, int(round(3.0 / step)) // 2 * 2 + 1)
    mass_R = None
    T_ref = T_ref_K if T_ref_K is not None else (op.intake_temperature_K or op.initial_temperature_K)
    if T_ref is not None:
        ref = theta_ref_deg if theta_ref_deg is not None else (op.ivc_deg if op.ivc_deg is not None and
                                                                 op.ivc_deg >= th_all[0] else float(th[0]))
        mass_R = trapped_mass_R(th_all, p_all, g, T_ref, ref)
    if gamma == "auto":
        gamma = "T" if mass_R is not None else DEFAULT_GAMMA
    if isinstance(gamma, str) and mass_R is None:
        raise JturboError("gamma='T' needs a reference gas temperature (T_ref_K, or intake/initial temperature "
                          "in the engine file)")
    say(f"apparent heat release on {th[0]:g}...{th[-1]:g} deg ({th.size} samples, "
        f"{'gamma(T)' if isinstance(gamma, str) else f'gamma {gamma:g}'})")
    hrr, ps, T = apparent_heat_release_rate(th, p, g, gamma=gamma, window=sg_window, order=sg_order,
                                            mass_R=mass_R, lam=lam)
    hrr = np.asarray(hrr)
    Q = np.asarray(cumulative_trapezoid(hrr, th))
    xb, soc, eoc = burned_fraction(th, Q, hrr=hrr, search_deg=burn_search_deg)
    i0, i1 = np.searchsorted(th, soc), np.searchsorted(th, eoc)
    ca = burn_angles(th, xb)
    im = imep(th_all, p_all, g)
    pmax, thmax = peak_pressure(th_all, p_all)
    return HeatReleaseAnalysis(
        theta_deg=th, pressure_Pa=p, pressure_smooth_Pa=np.asarray(ps), volume_m3=np.asarray(geo.volume(th, g)),
        hrr_J_deg=hrr, cumulative_J=Q, burned_fraction=xb, temperature_K=None if T is None else np.asarray(T),
        gamma=gamma, soc_deg=soc, eoc_deg=eoc, burn_angles_deg=ca, q_apparent_J=float(Q[i1] - Q[i0]),
        imep=im, p_max_Pa=pmax, theta_p_max_deg=thmax, pegging=check, tdc_shift_deg=float(tdc_shift_deg),
        fuel_energy_J=op.fuel_energy_J, notes=tuple(notes))


#: apparent heat release above this fraction of the fuel energy is reported as a warning (physically impossible)
Q_APPARENT_WARN_RATIO = 1.0
#: ... and above this one as an error-level warning (no measurement error explains it: wrong units)
Q_APPARENT_ERROR_RATIO = 1.5


def energy_balance_warnings(balance: dict) -> list[dict]:
    """Plausibility of an :func:`energy_balance`: ``[{"level", "code", "message"}]`` (empty when plausible).

    The apparent heat release is the first-law heat release *net of* the wall heat loss (and of crevice
    and blow-by losses), so it cannot exceed the chemical energy of the fuel, m_f LHV, even with complete
    combustion. Above ``Q_APPARENT_WARN_RATIO`` (1.0) x the fuel energy: level ``"warning"`` (a
    measurement or set-up error of some per cent: fuel mass or LHV, pegging, TDC phasing, gamma, the
    compression ratio); above ``Q_APPARENT_ERROR_RATIO`` (1.5): level ``"error"`` - no such error explains
    it; the likely cause is an engine geometry in wrong units (e.g. a bore given in m that holds a value in
    mm scales the volume by 1e9). No fuel energy: no check.
    """
    fe, q = balance.get("fuel_energy_J"), balance.get("q_apparent_J")
    if not fe or q is None or not np.isfinite(q):
        return []
    ratio = q / fe
    head = (f"apparent heat release {q:.4g} J is {100 * ratio:.4g} % of the fuel energy {fe:.4g} J "
            f"(m_f LHV)")
    if ratio > Q_APPARENT_ERROR_RATIO:
        return [{"level": "error", "code": "apparent_heat_release_far_above_fuel_energy", "ratio": ratio,
                 "message": f"{head}, more than {Q_APPARENT_ERROR_RATIO:g} x: impossible, and far beyond any "
                            "measurement error; the engine geometry is probably in wrong units (bore, stroke or "
                            "conrod length in m holding mm values?) - check the engine file's unit column, then "
                            "the fuel mass and LHV units; the heat-release results are not meaningful"}]
    if ratio > Q_APPARENT_WARN_RATIO:
        return [{"level": "warning", "code": "apparent_heat_release_above_fuel_energy", "ratio": ratio,
                 "message": f"{head}: physically impossible, since the apparent heat release is net of the "
                            "wall heat loss; check the fuel mass and LHV, the pegging, the TDC phasing, gamma "
                            "and the compression ratio"}]
    return []


def energy_balance(analysis: HeatReleaseAnalysis, *, wall_heat_J: float | None = None) -> dict:
    """Energy balance of a trace against the fuel energy m_f LHV (all J per cycle and cylinder).

    Returns fuel energy, apparent heat release (net of wall losses), indicated work (net if a full cycle
    is present, else over the window) and their ratios; ``wall_heat_J`` (e.g. from a single-zone fit)
    adds a gross heat release estimate.
    """
    fe = analysis.fuel_energy_J
    work = analysis.imep.indicated_work_J
    out = {"fuel_energy_J": fe, "q_apparent_J": analysis.q_apparent_J, "indicated_work_J": work,
           "work_basis": "net cycle" if analysis.imep.net_Pa is not None else "window"}
    if fe:
        out["q_apparent_over_fuel"] = analysis.q_apparent_J / fe
        out["indicated_efficiency"] = work / fe
    if wall_heat_J is not None:
        out["wall_heat_J"] = wall_heat_J
        out["q_gross_J"] = analysis.q_apparent_J + wall_heat_J
        if fe:
            out["q_gross_over_fuel"] = out["q_gross_J"] / fe
    return out
