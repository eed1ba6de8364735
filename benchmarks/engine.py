"""Benchmark of the turbocharged operating point (issue 21): the 10 x 10 speed x load grid of the HD diesel.

    python benchmarks/engine.py [--json] [--scipy-points N]

1. jturbo: :class:`jturbo.engine.operating_point.OperatingPointModel` (one jit-compiled vmapped call): compile
   time (first call) and points/s of the compiled grid solve (median of 3 calls).
2. SciPy reference: the same equations written here in NumPy (closed cycle with Woschni/Picard, ideal
   open-valve cycle, compressor/turbine through the fits' numpy predict path, wastegate, shaft), solved point
   by point with ``scipy.optimize.root(method="hybr")`` from the same kind of start (the jturbo start scan's
   best pair, computed here in NumPy too); ``--scipy-points`` of the grid (default 10) give its points/s.

Engine and maps as tests/engine_point/engine_setup.py (GT35V canova, TurboTools turbine canova_turbine scaled
flow 0.8 / speed 1.8). Prints a table (or one JSON object with --json).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "tests"), str(REPO / "tests" / "engine_point")]


def numpy_residuals(y, model, fuel_mg, timing, speed):
    """The residuals of :meth:`OperatingPointModel.evaluate` for a diesel without EGR/wastegate, in NumPy."""
    from jturbo import thermo
    from jturbo.combustion import geometry as geo
    from jturbo.engine import cylinder as cy

    e, air, cyl = model.engine, model.air, model.cylinder
    N, p_im, p_em, T_ivc, x_r = np.exp(y)
    g, gam, R = e.geometry, e.gamma, e.R
    th = e.crank_grid()
    V, A = geo.volume(th, g), geo.wall_area(th, g)
    V0 = V[0]
    m0 = p_im * V0 / (R * T_ivc)
    mf = fuel_mg * 1e-6

    def wiebe(ts, dur, n, a):
        yy = np.maximum((th - ts) / dur, 0.0)
        return 1.0 - np.exp(-a * yy**n)

    ts = timing + cyl.ignition_delay_deg
    xb = cyl.beta * wiebe(ts, cyl.duration_p_deg, cyl.n_p, cyl.a) + (1 - cyl.beta) * wiebe(
        ts + cyl.delay_deg, cyl.duration_p_deg + cyl.extra_deg, cyl.n_d, cyl.a)
    m = m0 + mf * xb
    Qc = e.eta_comb * mf * e.lhv_J_kg * xb

    def cum(f, x):
        return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(x))])

    Vg1, C = V ** (gam - 1), p_im * V0**gam
    Ic = cum(Vg1, Qc)
    p_mot = C / V**gam
    vp = 2 * g.stroke_m * speed / 60
    wfac = cy.WOSCHNI_C2 * g.displacement_m3 * T_ivc / (p_im * V0)

    def wall(p):
        T = p * V / (m * R)
        d = p - p_mot
        w = cy.WOSCHNI_C1 * vp + wfac * 0.5 * (d + np.sqrt(d * d + 1e6))
        h = cy.WOSCHNI_H * g.bore_m**-0.2 * (p * 1e-3) ** 0.8 * T**-0.55 * w**0.8
        return cyl.wall_heat_scale * h * A * (T - e.T_wall_K) / (6 * speed)

    p = (C + (gam - 1) * Ic) / V**gam
    for _ in range(cy.N_PICARD):
        p = (C + (gam - 1) * (Ic - cum(Vg1 * wall(p), th))) / V**gam
    T = p * V / (m * R)
    k = int(round(cy.EXPANSION_FIT_DEG / e.step_deg))
    n_exp = np.log(p[-1 - k] / p[-1]) / np.log(V[-1] / V[-1 - k])
    V_bdc, V_c, V_ivc = geo.volume(180.0, g), geo.clearance_volume(g), geo.volume(e.theta_ivc_deg, g)
    ratio = V[-1] / V_bdc
    p_bdc, T_bdc = p[-1] * ratio**n_exp, T[-1] * ratio ** (n_exp - 1)
    T_bd = T_bdc * (p_em / p_bdc) ** ((gam - 1) / gam)
    per_s = e.n_cylinders * speed / 120
    W_air = (1 - x_r) * p_im * model.V_ivc / (R * T_ivc) * per_s
    comp, turb = model.compressor, model.turbine
    p_c = p_im + air.K_ic * W_air**2 * thermo.AIR.R * air.T_coolant_K / p_im
    thc = air.T_amb_K / comp.T_ref
    n_map = N / np.sqrt(thc) / comp.rpm_per_unit / comp.scaling.speed
    w_map = W_air * np.sqrt(thc) / (air.p_amb_Pa / comp.p_ref) / comp.scaling.flow
    Pi = p_c / air.p_amb_Pa
    r1 = float(comp.fit.predict_pressure_ratio(n_map, w_map)) / Pi - 1
    eta_c = float(np.clip(comp.fit.predict_efficiency(n_map, w_map), 0.2, 0.95))
    ka, ke = thermo.AIR.k, thermo.EXHAUST.k
    T_c = air.T_amb_K * (1 + (Pi ** ((ka - 1) / ka) - 1) / eta_c)
    P_c = W_air * thermo.AIR.cp * (T_c - air.T_amb_K)
    T_f = T_c - air.ic_effectiveness * (T_c - air.T_coolant_K)
    m_r = p_em * V_c / (R * T_bd)
    m_f = (gam * p_im * V_ivc - p_em * V_c - (gam - 1) * p_im * V_c) / (gam * R * T_f)
    T_ivc_new, x_r_new = p_im * V_ivc / (R * (m_f + m_r)), m_r / (m_f + m_r)
    W_turb = W_air + mf * per_s
    p_to = air.p_amb_Pa + air.K_at * W_turb**2 * thermo.EXHAUST.R * T_bd / air.p_amb_Pa
    tht = T_bd / turb.T_ref
    nt = N / np.sqrt(tht) / turb.rpm_per_unit / turb.scaling.speed
    b = p_em / p_to
    beta = 1 + 0.5 * ((b - 1) + np.sqrt((b - 1) ** 2 + 1e-12))
    W_t = float(turb.fit.predict_mass_flow(nt, beta)) * turb.scaling.flow * (p_em / turb.p_ref) / np.sqrt(tht)
    eta_t = float(np.clip(turb.fit.predict_efficiency(nt, beta), 0.2, 0.95))
    P_t = W_t * thermo.EXHAUST.cp * eta_t * T_bd * (1 - beta ** (-(ke - 1) / ke))
    return np.array([r1, W_t / W_turb - 1, air.eta_mech * P_t / P_c - 1, T_ivc_new / T_ivc - 1, x_r_new / x_r - 1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--scipy-points", type=int, default=10)
    a = ap.parse_args(argv)
    import engine_setup as es
    import scipy.optimize

    from jturbo.engine.cylinder import Controls

    model = es.diesel_model()
    _, op = es.hd_engine()
    S, F = np.meshgrid(es.GRID_SPEEDS, op.fuel_mass_kg * 1e6 * es.GRID_LOADS, indexing="ij")
    c = Controls(fuel_mg=F, timing_deg=-8.0)
    t = time.perf_counter()
    r = model.solve(c, S)
    t_first = time.perf_counter() - t
    times = []
    for _ in range(3):
        t = time.perf_counter()
        r = model.solve(c, S)
        times.append(time.perf_counter() - t)
    t_grid = float(np.median(times))
    # SciPy: same start (the compiled start scan's pick), same equations in NumPy
    import jax
    import jax.numpy as jnp

    guess = jax.jit(jax.vmap(model.initial_guess))(Controls(*(np.broadcast_to(np.asarray(v, float), S.shape).ravel()
                                                                for v in c)), S.ravel())
    k = min(a.scipy_points, S.size)
    idx = np.linspace(0, S.size - 1, k).astype(int)
    t = time.perf_counter()
    agree, nconv = [], 0
    for i in idx:
        sol = scipy.optimize.root(numpy_residuals, np.asarray(guess[i]), args=(model, F.ravel()[i], -8.0, S.ravel()[i]),
                                  method="hybr", tol=1e-12)
        nconv += bool(sol.success)
        if sol.success and r.converged.ravel()[i]:
            agree.append(abs(np.exp(sol.x[1]) / r.values["boost_Pa"].ravel()[i] - 1))
    t_scipy = time.perf_counter() - t
    # the Newton iterations' structured Jacobian (OperatingPointModel.jacobian) equals forward mode through
    # the whole loop, at the solved data-set point
    i0 = int(np.argmin(np.abs(S.ravel() - 1500.0) + np.abs(F.ravel() - op.fuel_mass_kg * 1e6)))
    c0 = Controls(fuel_mg=jnp.asarray(F.ravel()[i0]), timing_deg=jnp.asarray(-8.0))
    y0 = jnp.log(jnp.asarray([r.raw[k].ravel()[i0] for k in ("turbo_rpm", "boost_Pa", "p_exhaust_Pa", "T_ivc_K",
                                                              "residual_fraction")]))
    J_new = np.asarray(jax.jit(lambda y: model.jacobian(y, c0, S.ravel()[i0]))(y0))
    J_ref = np.asarray(jax.jit(jax.jacfwd(lambda y: model.residuals(y, (c0, S.ravel()[i0], None))))(y0))
    jac_err = float(np.max(np.abs(J_new - J_ref)) / np.max(np.abs(J_ref)))
    res = {"grid_points": int(S.size), "converged": int(r.converged.sum()), "compile_plus_first_s": t_first,
           "grid_s": t_grid, "jturbo_points_per_s": S.size / t_grid, "scipy_points": int(k), "scipy_converged": nconv,
           "scipy_s": t_scipy, "scipy_points_per_s": k / t_scipy, "speedup": (S.size / t_grid) / (k / t_scipy),
           "max_boost_difference_rel": float(max(agree)) if agree else None,
           "structured_jacobian_max_rel_difference": jac_err}
    if a.json:
        print(json.dumps(res))
    else:
        for key, v in res.items():
            print(f"{key:28s} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
