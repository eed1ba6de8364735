"""Heat-release analysis (spec 04 §4.2): analytic cases, pegging, TDC offset, real traces."""

from __future__ import annotations

import numpy as np
import pytest
from testpaths import ENGINE
from scipy.integrate import solve_ivp

from jturbo import thermo
from jturbo.combustion import geometry as geo
from jturbo.combustion import heat_release as hr
from jturbo.combustion.pegging import detect_pegging, peg_polytropic, peg_to_intake, tdc_offset_symmetry
from jturbo.combustion.single_zone import SingleZoneInputs, SingleZoneParams, simulate_cycle
from jturbo.combustion.wiebe import DoubleWiebe
from jturbo.io.traces import read_trace
from jturbo.traces import EngineGeometry, OperatingPoint, PressureTrace

G = EngineGeometry(0.108, 0.13, 0.2097, 16.0)
TH = np.arange(-150.0, 150.0 + 1e-9, 0.5)
HD = ENGINE / "hd_diesel_6cyl_1500rpm"
SMALL = ENGINE / "small_diesel_3396rpm_wiebepy"


def motored(gamma=1.35, p0=2e5, theta=TH, shift=0.0):
    V = np.asarray(geo.volume(theta - shift, G))
    return p0 * (V[0] / V) ** gamma


def test_motored_polytropic_trace_gives_zero_heat_release():
    p = motored()
    hrr, ps, _ = hr.apparent_heat_release_rate(TH, p, G, gamma=1.35, window=7, order=3)
    scale = np.max(np.abs(1.35 / 0.35 * p * np.asarray(geo.dvolume_dtheta(TH, G))))  # size of the p dV term
    assert np.max(np.abs(np.asarray(hrr))) < 1e-4 * scale
    Q = np.asarray(hr.cumulative_trapezoid(hrr, TH))
    assert np.max(np.abs(Q)) < 0.05  # J, against ~1 kJ of compression work
    # a wrong gamma shows up as a large apparent heat release
    hrr_wrong, _, _ = hr.apparent_heat_release_rate(TH, p, G, gamma=1.30)
    assert np.max(np.abs(np.asarray(hrr_wrong))) > 100 * np.max(np.abs(np.asarray(hrr)))


def test_isentrope_with_gamma_of_T_gives_zero_heat_release_only_with_gamma_T():
    mR = 2e5 * float(geo.volume(TH[0], G)) / 350.0
    Tg = np.linspace(250.0, 1500.0, 12501)
    kg = np.asarray(thermo.k_air(Tg))  # tabulated once (0.1 K steps) so that the ODE right-hand side is numpy
    a, l, ap = 0.065, 0.2097, np.pi * 0.108**2 / 4

    def rhs(t, y):
        s, c = np.sin(np.radians(t)), np.cos(np.radians(t))
        r = np.sqrt(l * l - (a * s) ** 2)
        V = float(geo.clearance_volume(G)) + ap * (l + a - a * c - r)
        dV = ap * a * s * (1 + a * c / r) * np.pi / 180
        k = np.interp(y[0] * V / mR, Tg, kg)
        return [-k * y[0] * dV / V]

    sol = solve_ivp(rhs, (TH[0], TH[-1]), [2e5], t_eval=TH, rtol=1e-11, atol=1e-6, method="DOP853")
    p = sol.y[0]
    hrr_T, _, T = hr.apparent_heat_release_rate(TH, p, G, gamma="T", mass_R=mR)
    hrr_c, _, _ = hr.apparent_heat_release_rate(TH, p, G, gamma=1.35)
    assert float(np.max(T)) > 800.0
    err_T, err_c = np.max(np.abs(np.asarray(hrr_T))), np.max(np.abs(np.asarray(hrr_c)))
    print(f"\nisentrope with gamma(T): max |HRR| {err_T:.2e} J/deg with gamma(T), {err_c:.3f} J/deg with 1.35")
    assert err_T < 0.01 and err_c > 50 * err_T


def _burn(q=3000.0, heat_transfer=False):
    w = DoubleWiebe(-4.0, 5.0, 8.0, 40.0, 2.5, 1.6, 0.3)
    P = SingleZoneParams(w, q, 16.0, 2.0e5, 0.0, 0.0, 1.0, 1.35)
    out = simulate_cycle(P, SingleZoneInputs(TH, G, 1500.0, 340.0, 450.0), oversample=8, n_picard=8,
                         heat_transfer=heat_transfer)
    return {k: np.asarray(v) for k, v in out.items()}, w


def test_synthetic_wiebe_burn_is_recovered_by_the_analysis():
    out, _ = _burn()
    p = out["p_Pa"][::8]
    trace = PressureTrace.from_arrays(TH, p, geometry=G, operating=OperatingPoint(speed_rpm=1500.0))
    a = hr.analyze_trace(trace, peg=None, gamma=1.35, window_deg=(-150, 150), sg_window=5)
    assert a.q_apparent_J == pytest.approx(3000.0, rel=2e-3)
    x_true = out["Qc_J"][::8] / 3000.0
    ca_true = hr.burn_angles(TH, x_true)
    for k in ("CA10", "CA50", "CA90"):
        assert a.burn_angles_deg[k] == pytest.approx(ca_true[k], abs=0.25)
    # with wall heat the apparent (net) heat release is Q_c - Q_w
    out2, _ = _burn(heat_transfer=True)
    p2 = out2["p_Pa"][::8]
    hrr, _, _ = hr.apparent_heat_release_rate(TH, p2, G, gamma=1.35, window=5)
    Q = np.asarray(hr.cumulative_trapezoid(hrr, TH))
    net = out2["Qc_J"][::8] - out2["Qw_J"][::8]
    assert np.max(np.abs(Q - net)) < 0.004 * 3000.0
    assert out2["Qw_J"][-1] > 100.0


def test_pegging_offsets_are_recovered_exactly():
    p = motored(1.35) - 0.5e5
    r = peg_polytropic(TH, p, G, window_deg=(-100, -60), n=1.35)
    assert r.offset_Pa == pytest.approx(0.5e5, abs=1e-3)
    r2 = peg_polytropic(TH, p, G, window_deg=(-140, -40), n=None)
    assert r2.polytropic_n == pytest.approx(1.35, abs=1e-4) and r2.offset_Pa == pytest.approx(0.5e5, rel=1e-3)
    th = np.arange(-360.0, 360.0, 1.0)
    pm = np.where(np.abs(th + 180) < 20, 1.7e5 - 0.9e5, 5e5)
    r3 = peg_to_intake(th, pm, 1.7e5)
    assert r3.offset_Pa == pytest.approx(0.9e5)
    chk = detect_pegging(TH, p, G, None)
    assert chk.detected and chk.applied.method == "polytropic"
    assert not detect_pegging(TH, motored(1.35), G, None).detected


def test_tdc_offset_from_motored_symmetry():
    p = motored(1.35, shift=0.7)
    assert tdc_offset_symmetry(TH, p) == pytest.approx(0.7, abs=0.01)
    assert tdc_offset_symmetry(TH, p, loss_angle_deg=0.5) == pytest.approx(1.2, abs=0.01)


def test_imep_of_a_closed_polytropic_loop_is_zero_and_window_work_is_exact():
    th = np.arange(-360.0, 360.0, 0.5)
    V = np.asarray(geo.volume(th, G))
    p = 1e5 * (V[0] / V) ** 1.3
    im = hr.imep(th, p, G)
    assert abs(im.net_Pa) < 5.0 and abs(im.gross_Pa) < 5.0
    # constant pressure: work = p * (V_end - V_start) exactly for the trapezoid rule
    im2 = hr.imep(TH, np.full(TH.size, 3e5), G)
    assert im2.work_window_J == pytest.approx(3e5 * (V[np.searchsorted(th, 150)] - V[np.searchsorted(th, -150)]), rel=1e-12)


@pytest.fixture(scope="module")
def hd():
    return read_trace(HD / "pressure_trace.csv", engine=HD / "engine.csv")


def test_hd_diesel_pegging_detected_imep_and_energy_balance(hd):
    a = hr.analyze_trace(hd)
    chk = a.pegging
    assert chk.detected and chk.applied.method == "intake_bdc"
    th, p = np.asarray(hd.crank_angle_deg), np.asarray(hd.pressure_Pa)
    intake_stroke = p[(th > -340) & (th < -200)].mean()
    assert intake_stroke < 0.9e5 < hd.operating.intake_pressure_Pa  # the raw trace is ~0.8 bar vs 1.73 bar boost
    offsets = {c.method: c.offset_Pa for c in chk.candidates}
    assert 0.5e5 < offsets["intake_bdc"] < 1.0e5 and 0.8e5 < offsets["polytropic"] < 1.3e5
    # provenance (independent trapezoidal computation): net ~16.4 bar, gross ~17.5 bar, p_max ~146.3 bar @ +11
    assert a.imep.net_Pa / 1e5 == pytest.approx(16.4, abs=0.1)
    assert a.imep.gross_Pa / 1e5 == pytest.approx(17.5, abs=0.1)
    pmax_raw, th_max = hr.peak_pressure(th, p)
    assert pmax_raw / 1e5 == pytest.approx(146.3, abs=0.1) and th_max == pytest.approx(11.0, abs=0.3)
    e = hr.energy_balance(a)
    print(f"\nhd_diesel energy balance: fuel {e['fuel_energy_J']:.0f} J, apparent heat release "
          f"{e['q_apparent_J']:.0f} J ({100 * e['q_apparent_over_fuel']:.1f} %), net indicated work "
          f"{e['indicated_work_J']:.0f} J ({100 * e['indicated_efficiency']:.1f} %); CA10/50/90 "
          f"{a.burn_angles_deg}; {chk.message}")
    assert 0.40 < e["indicated_efficiency"] < 0.50
    assert 0.70 < e["q_apparent_over_fuel"] < 1.0
    assert -5.0 < a.burn_angles_deg["CA10"] < a.burn_angles_deg["CA50"] < a.burn_angles_deg["CA90"] < 40.0


def test_small_diesel_window_imep_and_peak():
    t = read_trace(SMALL / "pressure_trace.csv", engine=SMALL / "engine.csv")
    a = hr.analyze_trace(t, peg=None)
    assert a.imep.net_Pa is None and a.imep.gross_Pa is None  # high-pressure loop only
    assert a.imep.window_Pa / 1e5 == pytest.approx(5.1, abs=0.05)  # provenance: ~5.1 bar, ~208 J
    assert a.imep.work_window_J == pytest.approx(208.0, abs=2.0)
    assert a.p_max_Pa / 1e5 == pytest.approx(56.0, abs=0.1) and a.theta_p_max_deg == pytest.approx(12.0, abs=0.3)
