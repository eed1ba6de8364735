"""Speed and accuracy of the multi-zone diesel cycle (issue 20, Performance) against a SciPy reference.

    python benchmarks/cycle.py [--batches 64 256] [--repeats 3] [--skip-reference] [--json]
    python benchmarks/cycle.py --integrators [--only NAME...] [--grad-only NAME...] [--no-gradients] [--json]

``--integrators``: the integrator study alone (:func:`compare_integrators`): the shipped fixed-step RK4 and
diffrax Tsit5 (fixed step, PID-adaptive) on the same right-hand side, against RK4 at 0.05 deg: accuracy of
IMEP, NO, soot, T_EVO and p_max, warm and compile time, and jacfwd against central differences (a table;
numbers in docs/notes/2026-12-22-cycle-integrator.md).

Reference case of ``tests/engine/test_cycle.py`` (hd_diesel geometry, 1500 rpm, p_IVC 1.7 bar, T_IVC 340 K,
EGR 10 %, 80 mg at SOI -8 deg, 1 pulse x 2 x 2 parcels, RK4 at 0.5 deg). Reported:

* jturbo: compile time and warm time of one cycle (cycles/s), of a ``jax.vmap`` batch of 64 and 256
  operating points (EGR 0...30 %, SOI -14...-2 deg), and of the forward-mode Jacobian of (IMEP, NO, soot,
  T_EVO) with respect to (SOI, injected volume, EGR, p_IVC) in units of one cycle;
* reference: the *same equations* (the cycle's own right-hand side ``jturbo.engine.cycle._rhs`` - zones,
  sub-models, pressure closure - jit-compiled once and called with NumPy arrays) integrated by
  ``scipy.integrate.solve_ivp`` (RK45, adaptive) at rtol 1e-6 (a user's default choice) and 1e-9 (the
  accuracy reference); NO is the passive tracer of the cycle (``_no_step``, equilibrium per step) evaluated
  along the reference solution on the same grid. It is *not* an independent NumPy re-implementation of
  the sub-models: it measures the fixed-step scan against an adaptive SciPy driver of identical physics,
  and the 0.5 deg RK4 step against a tight-tolerance solution (p, IMEP, NO).

Numbers go to docs/notes/engine_cycle.md; this is not a timed test.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from scipy.integrate import solve_ivp

import jturbo  # noqa: F401  (float64)
from jturbo.combustion import geometry as geo
from jturbo.engine import cycle as cy
from jturbo.engine import species as sp
from jturbo.engine.inputs import CalibrationConstants, CycleConfig, EngineSpec, InjectionPattern, OperatingPoint
from jturbo.traces import EngineGeometry

GEOM = EngineGeometry(bore_m=0.108, stroke_m=0.13, conrod_m=0.2097, compression_ratio=16.0)
ENGINE = EngineSpec(GEOM)
CALIB = CalibrationConstants()
OP = OperatingPoint(speed_rpm=1500.0, p_ivc_Pa=1.7e5, T_ivc_K=340.0, egr_rate=0.1)
RHO_F = ENGINE.injector.fuel_density
V_REF = 80e-6 / RHO_F
CFG = CycleConfig(n_pulses=1, n_axial=2, n_radial=2, step_deg=0.5)


def injection(soi=-8.0, vol=V_REF):
    return InjectionPattern(jnp.atleast_1d(jnp.asarray(soi, float)), jnp.atleast_1d(jnp.asarray(vol, float)),
                            jnp.ones(1))


def _timed(fn, repeats):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        warm.append(time.perf_counter() - t0)
    return out, first, statistics.median(warm)


def bench_jturbo(batches, repeats):
    res = {}
    one, first, warm = _timed(lambda: cy.simulate_cycle(ENGINE, CALIB, OP, injection(), CFG), repeats)
    res["single"] = {"compile_and_first_s": first, "warm_s": warm, "cycles_per_s": 1.0 / warm}
    axes = OperatingPoint(*[0 if f == "egr_rate" else None for f in OperatingPoint._fields])
    run = jax.jit(jax.vmap(lambda o, i: cy.simulate_cycle(ENGINE, CALIB, o, i, CFG), in_axes=(axes, 0)))
    for n in batches:
        egr = jnp.linspace(0.0, 0.3, n)
        soi = jnp.linspace(-14.0, -2.0, n)[jnp.argsort(jnp.sin(jnp.arange(n) * 1.7))]
        inj = InjectionPattern(soi[:, None], jnp.full((n, 1), V_REF), jnp.ones((n, 1)))
        _, f, w = _timed(lambda: run(OP._replace(egr_rate=egr), inj), max(1, repeats // 2))
        res[f"batch_{n}"] = {"compile_and_first_s": f, "warm_s": w, "cycles_per_s": n / w}

    def outputs(x):
        soi, vol_mg, egr, p_bar = x
        r = cy.simulate_cycle(ENGINE, CALIB, OP._replace(egr_rate=egr, p_ivc_Pa=p_bar * 1e5),
                              injection(soi, vol_mg * 1e-6 / RHO_F), CFG)
        return jnp.stack([r.imep_gross_bar, r.no_ppm, r.soot_mg, r.T_evo_K])

    jac = jax.jit(jax.jacfwd(outputs))
    x = jnp.array([-8.0, 80.0, 0.1, 1.7])
    _, f, w = _timed(lambda: jac(x), repeats)
    res["jacobian_4x4"] = {"compile_and_first_s": f, "warm_s": w, "cost_in_cycles": w / res["single"]["warm_s"]}
    return res, one


def reference(rtol):
    """solve_ivp (RK45) of the cycle's own right-hand side (module docstring); returns outputs and timing."""
    st = cy._setup(ENGINE, CALIB, OP, injection(), CFG)
    s0 = cy._initial_state(ENGINE, CALIB, OP, CFG, st)
    y0, unravel = ravel_pytree(s0)
    P = CFG.n_parcels
    Z = 1 + 2 * P

    @jax.jit
    def f(theta, y, T_guess):
        d, T = cy._rhs(theta, unravel(y), ENGINE, CALIB, OP, CFG, st, T_guess)
        return ravel_pytree(d)[0], T

    T_last = [jnp.full(Z, OP.T_ivc_K)]
    n_eval = [0]

    def rhs(theta, y):
        n_eval[0] += 1
        dy, T = f(theta, jnp.asarray(y), T_last[0])
        T_last[0] = T
        return np.asarray(dy)

    scale = np.abs(np.asarray(y0)) + 1e-12
    n_steps = int(np.round(275.0 / CFG.step_deg))
    grid = OP.theta_ivc_deg + (OP.theta_evo_deg - OP.theta_ivc_deg) / n_steps * np.arange(n_steps + 1)
    f(grid[0], y0, T_last[0])  # compile outside the timing
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (grid[0], grid[-1]), np.asarray(y0), method="RK45", t_eval=grid, rtol=rtol,
                    atol=rtol * scale)
    seconds = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    states = [unravel(jnp.asarray(y)) for y in sol.y.T]
    p = np.array([float(s.p) for s in states])
    W = float(states[-1].W)
    # NO tracer of the cycle along the reference solution (same explicit update on the same grid)
    ib = 1 + P + jnp.arange(P)
    b0 = cy.eqm.element_moles(s0.n[ib][:, :12])
    yq = jax.vmap(lambda b_: cy.eqm.initial_guess(jnp.asarray(2000.0), s0.p, cy.eqm._floored(b_)))(b0)
    yq = jax.vmap(lambda b_, y_: cy.eqm.element_potentials(cy.NO_T_FLOOR, s0.p, b_, y_))(b0, yq)
    no_step = jax.jit(lambda th, s, T, no, y, dt: cy._no_step(th, s, T, no, y, CALIB, CFG, dt))
    temp = jax.jit(lambda s, Tg: sp.temperature_from_enthalpy(s.H, s.n, Tg))
    no = jnp.zeros(P)
    Tg = jnp.full(Z, OP.T_ivc_K)
    h = grid[1] - grid[0]
    for k in range(1, grid.size):
        Tg = temp(states[k], Tg)
        no, yq = no_step(grid[k], states[k], Tg, no, yq, h / (6.0 * OP.speed_rpm))
    N_end = float(jnp.sum(states[-1].n))
    return {"rtol": rtol, "seconds": seconds, "n_rhs": n_eval[0], "cycles_per_s": 1.0 / seconds,
            "imep_bar": W / float(geo.displacement(GEOM)) / 1e5, "no_ppm": float(jnp.sum(no)) / N_end * 1e6,
            "p_Pa": p}



# --- integrator study (issue 20: "diffrax or a fixed-step scheme - measure both") ----------------------------

GRID_DEG = 0.5  # outputs of every integrator are sampled on the 0.5 deg grid (p_max) and NO is its tracer there
FD_STEPS = (0.002, 0.01, 3e-4, 1e-3)  # as tests/engine/test_cycle.py: SOI deg, volume mg, EGR, p_IVC bar
X_REF = (-8.0, 80.0, 0.1, 1.7)


def _controls(x):
    soi, vol_mg, egr, p_bar = x
    return OP._replace(egr_rate=egr, p_ivc_Pa=p_bar * 1e5), injection(soi, vol_mg * 1e-6 / RHO_F)


def rk4_outputs(x, step_deg):
    """(IMEP bar, NO ppm, soot mg, T_EVO K, p_max bar on the 0.5 deg grid) of the shipped fixed-step RK4."""
    op, inj = _controls(x)
    r = cy.simulate_cycle(ENGINE, CALIB, op, inj, CFG._replace(step_deg=step_deg))
    every = int(round(GRID_DEG / step_deg))
    return jnp.stack([r.imep_gross_bar, r.no_ppm, r.soot_mg, r.T_evo_K, jnp.max(r.p_Pa[::every]) / 1e5])


def _state_scales(st, s0):
    """Per-leaf scales of the cycle state, so that one rtol/atol fits every component (moles, J, Pa, kg)."""
    m_f = jnp.maximum(jnp.sum(st.m_parcel), 1e-6)
    e_f = m_f * cy.FUEL_LHV
    n = st.n_charge
    return cy._State(n + 0 * s0.n, n * cy.R_U * 1000.0 + 0 * s0.H, s0.p, m_f + 0 * s0.m_liq, 1.0 + 0 * s0.ign,
                     s0.k, s0.eps, 1e-6 + 0 * s0.soot, e_f, e_f, e_f, m_f)


def diffrax_outputs(x, solver="tsit5", rtol=None, dt_deg=GRID_DEG, return_steps=False):
    """The same right-hand side (``cycle._rhs``) integrated by diffrax: adaptive (PID controller, rtol = atol on
    the scaled state) when ``rtol`` is given, else fixed steps of ``dt_deg``. Saved on the 0.5 deg grid, where
    the NO tracer of the cycle (``cycle._no_step``) is advanced as in ``simulate_cycle``. Zone temperatures by
    Newton from 1200 K (8 steps reach 1e-10 K for 250-3500 K), not from the previous step's."""
    import diffrax

    op, inj = _controls(x)
    st = cy._setup(ENGINE, CALIB, op, inj, CFG)
    s0 = cy._initial_state(ENGINE, CALIB, op, CFG, st)
    P = CFG.n_parcels
    Z = 1 + 2 * P
    scales = _state_scales(st, s0)
    mul = partial(jax.tree_util.tree_map, lambda a, b: a * b)
    T_g = jnp.full(Z, 1200.0)

    def vf(theta, y, args):
        d, _ = cy._rhs(theta, mul(y, scales), ENGINE, CALIB, op, CFG, st, T_g)
        return jax.tree_util.tree_map(lambda a, b: a / b, d, scales)

    n = int(round(275.0 / GRID_DEG))
    h = (op.theta_evo_deg - op.theta_ivc_deg) / n
    grid = op.theta_ivc_deg + h * jnp.arange(n + 1)
    y0 = jax.tree_util.tree_map(lambda a, b: a / b, s0, scales)
    slv = {"tsit5": diffrax.Tsit5(), "dopri5": diffrax.Dopri5(), "dopri8": diffrax.Dopri8()}[solver]
    if rtol is None:
        ctrl, dt0 = diffrax.ConstantStepSize(), dt_deg * (op.theta_evo_deg - op.theta_ivc_deg) / 275.0
    else:
        ctrl, dt0 = diffrax.PIDController(rtol=rtol, atol=rtol, pcoeff=0.3, icoeff=0.4), 0.05
    sol = diffrax.diffeqsolve(diffrax.ODETerm(vf), slv, grid[0], grid[-1], dt0, y0, saveat=diffrax.SaveAt(ts=grid),
                              stepsize_controller=ctrl, max_steps=40000, adjoint=diffrax.ForwardMode())
    ys = jax.tree_util.tree_map(lambda a, b: a * b, sol.ys, scales)
    ib = 1 + P + jnp.arange(P)
    b0 = cy.eqm.element_moles(s0.n[ib][:, :12])
    yq = jax.vmap(lambda b_: cy.eqm.initial_guess(jnp.asarray(2000.0), s0.p, cy.eqm._floored(b_)))(b0)
    yq = jax.vmap(lambda b_, y_: cy.eqm.element_potentials(cy.NO_T_FLOOR, s0.p, b_, y_))(b0, yq)

    def no_step(carry, k):
        no, yq, Tg = carry
        s = jax.tree_util.tree_map(lambda a: a[k], ys)
        # the adaptive solver's dense output can dip a seed zone's trace species below 0 between its steps
        s = s._replace(n=jnp.maximum(s.n, 0.0))
        T = sp.temperature_from_enthalpy(s.H, s.n, Tg)
        no, yq = cy._no_step(grid[k], s, T, no, yq, CALIB, CFG, h / (6.0 * op.speed_rpm))
        return (no, yq, T), None

    (no, _, _), _ = jax.lax.scan(no_step, (jnp.zeros(P), yq, jnp.full(Z, op.T_ivc_K)), jnp.arange(1, n + 1))
    end = jax.tree_util.tree_map(lambda a: a[-1], ys)
    N_end = jnp.sum(end.n)
    V_end = geo.volume(grid[-1], GEOM)
    out = jnp.stack([end.W / geo.displacement(GEOM) / 1e5, jnp.sum(no) / N_end * 1e6, jnp.sum(end.soot) * 1e6,
                     end.p * V_end / (cy.R_U * N_end), jnp.max(ys.p) / 1e5])
    return (out, sol.stats["num_steps"]) if return_steps else out


INTEGRATORS = {
    "rk4 0.5 deg (shipped)": partial(rk4_outputs, step_deg=0.5),
    "rk4 0.25 deg": partial(rk4_outputs, step_deg=0.25),
    "diffrax tsit5 fixed 0.5 deg": partial(diffrax_outputs, solver="tsit5"),
    "diffrax tsit5 PID rtol 1e-6": partial(diffrax_outputs, solver="tsit5", rtol=1e-6),
    "diffrax tsit5 PID rtol 1e-8": partial(diffrax_outputs, solver="tsit5", rtol=1e-8),
}
REFERENCE_STEP_DEG = 0.05  # fine-step RK4: the accuracy reference
OUT_NAMES = ("IMEP", "NO", "soot", "T_EVO", "p_max")


def _fd_gradient_agreement(fn, jac):
    """max over the 16 (output, control) pairs of |jacfwd - central FD| / |FD| (FD steps of the tests), and the
    same for FD at h vs 2h (a kink or jump shows here)."""
    x0 = np.array(X_REF)
    worst, plateau = 0.0, 0.0
    for j, h in enumerate(FD_STEPS):
        fd = []
        for step in (h, 2 * h):
            e = np.zeros(4)
            e[j] = step
            fd.append((np.array(fn(tuple(x0 + e)))[:4] - np.array(fn(tuple(x0 - e)))[:4]) / (2 * step))
        worst = max(worst, float(np.max(np.abs(jac[:4, j] - fd[0]) / np.abs(fd[0]))))
        plateau = max(plateau, float(np.max(np.abs(fd[1] - fd[0]) / np.abs(fd[0]))))
    return worst, plateau


def compare_integrators(repeats, gradients=True, names=None, grad_names=None):
    """Accuracy against the fine-step RK4 reference, compile and warm time per cycle, and gradient agreement
    (jacfwd vs central FD) of every integrator in :data:`INTEGRATORS`."""
    ref_fn = jax.jit(partial(rk4_outputs, step_deg=REFERENCE_STEP_DEG))
    _, ref_first, ref_warm = _timed(lambda: ref_fn(X_REF), 1)
    ref = np.array(ref_fn(X_REF))
    rows = {f"rk4 {REFERENCE_STEP_DEG} deg (reference)": {"values": ref.tolist(), "compile_s": ref_first - ref_warm,
                                                         "warm_s": ref_warm}}
    for name, fn in INTEGRATORS.items():
        if names and not any(k in name for k in names):
            continue
        f = jax.jit(fn)
        out, first, warm = _timed(lambda: f(X_REF), repeats)
        v = np.array(out)
        row = {"values": v.tolist(), "rel_err": (v / ref - 1.0).tolist(), "compile_s": first - warm, "warm_s": warm}
        if name.startswith("diffrax"):
            row["n_steps"] = int(jax.jit(partial(fn, return_steps=True))(X_REF)[1])
        if gradients and (not grad_names or any(k in name for k in grad_names)):
            jf = jax.jit(jax.jacfwd(lambda x: fn(tuple(x[i] for i in range(4)))))
            jac, jfirst, jwarm = _timed(lambda: jf(jnp.array(X_REF)), 1)
            row["jac_compile_s"], row["jac_warm_s"] = jfirst - jwarm, jwarm
            row["grad_vs_fd_max_rel"], row["fd_plateau_max_rel"] = _fd_gradient_agreement(lambda x: f(x), np.array(jac))
        rows[name] = row
        print(name, json.dumps(row), flush=True)
    return rows


def print_integrators(rows):
    hdr = (f"{'integrator':30s} " + " ".join(f"{'d' + k + ' rel':>10s}" for k in OUT_NAMES)
           + f" {'steps':>6s} {'warm s':>7s} {'compile s':>9s} {'grad vs FD':>10s} {'FD h/2h':>8s} {'jac warm s':>10s}")
    print(hdr)
    for name, r in rows.items():
        errs = " ".join(f"{e:10.1e}" for e in r.get("rel_err", [0.0] * 5))
        print(f"{name:30s} {errs} {r.get('n_steps', ''):>6} {r['warm_s']:7.2f} {r['compile_s']:9.1f} "
              f"{r.get('grad_vs_fd_max_rel', float('nan')):10.1e} {r.get('fd_plateau_max_rel', float('nan')):8.1e} "
              f"{r.get('jac_warm_s', float('nan')):10.2f}")

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, nargs="*", default=[64, 256])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-reference", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--integrators", action="store_true",
                    help="only the integrator study: fixed-step RK4 vs diffrax (accuracy, time, gradients)")
    ap.add_argument("--no-gradients", action="store_true", help="integrator study without the Jacobians")
    ap.add_argument("--only", nargs="*", help="integrator study: names containing one of these words")
    ap.add_argument("--grad-only", nargs="*", help="integrator study: Jacobians only for names containing these")
    a = ap.parse_args(argv)
    if a.integrators:
        rows = compare_integrators(a.repeats, gradients=not a.no_gradients, names=a.only,
                                   grad_names=a.grad_only)
        print(json.dumps(rows, indent=1)) if a.json else print_integrators(rows)
        return 0
    out = {"device": str(jax.devices()[0]), "config": CFG._asdict()}
    jt, one = bench_jturbo(a.batches, a.repeats)
    out["jturbo"] = jt
    p1 = np.asarray(one.p_Pa)
    out["jturbo_values"] = {"imep_bar": float(one.imep_gross_bar), "no_ppm": float(one.no_ppm)}
    if not a.skip_reference:
        refs = [reference(1e-6), reference(1e-9)]
        tight = refs[-1]
        for r in refs:
            r["p_rms_rel_vs_tight"] = float(np.sqrt(np.mean((r["p_Pa"] - tight["p_Pa"]) ** 2)) / np.sqrt(np.mean(tight["p_Pa"] ** 2)))
        out["reference"] = [{k: v for k, v in r.items() if k != "p_Pa"} for r in refs]
        out["jturbo_vs_tight"] = {
            "p_rms_rel": float(np.sqrt(np.mean((p1 - tight["p_Pa"]) ** 2)) / np.sqrt(np.mean(tight["p_Pa"] ** 2))),
            "imep_rel": float(one.imep_gross_bar) / tight["imep_bar"] - 1.0,
            "no_rel": float(one.no_ppm) / tight["no_ppm"] - 1.0}
        ref_speed = refs[0]["cycles_per_s"]
        out["speedup_vs_reference_rtol1e-6"] = {k: v["cycles_per_s"] / ref_speed for k, v in jt.items()
                                               if "cycles_per_s" in v}
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"device {out['device']}")
    print(f"{'jturbo':14s} {'compile+1st [s]':>16s} {'warm [s]':>10s} {'cycles/s':>10s}")
    for k, v in jt.items():
        extra = f"{v['cycles_per_s']:10.2f}" if "cycles_per_s" in v else f"  = {v['cost_in_cycles']:.2f} cycles"
        print(f"{k:14s} {v['compile_and_first_s']:16.2f} {v['warm_s']:10.4f} {extra}")
    if "reference" in out:
        for r in out["reference"]:
            print(f"solve_ivp RK45 rtol {r['rtol']:.0e}: {r['seconds']:.2f} s ({r['n_rhs']} rhs calls), IMEP "
                  f"{r['imep_bar']:.5f} bar, NO {r['no_ppm']:.2f} ppm, p RMS vs tight {r['p_rms_rel_vs_tight']:.2e}")
        d = out["jturbo_vs_tight"]
        print(f"jturbo RK4 0.5 deg vs tight: p RMS {d['p_rms_rel']:.2e}, IMEP {d['imep_rel']:+.2e}, NO {d['no_rel']:+.2e}")
        print("speed-up vs solve_ivp rtol 1e-6: " + ", ".join(f"{k} {v:.1f}x" for k, v in
                                                             out["speedup_vs_reference_rtol1e-6"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
