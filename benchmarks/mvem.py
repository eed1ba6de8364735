"""MVEM benchmark (issue 23 "Performance"): 20 s of the VEP4 model, diffrax vs SciPy, in one run.

Scenario: the built-in ``benchmark`` profile of :mod:`jturbo.mvem.profile` (3000 rpm; throttle 30 -> 60 deg
at 2 s, wastegate command 0.3 -> 0.1 at 8 s, throttle 60 -> 40 deg at 14 s; 20 s), from the steady state of
its first row, outputs at 100 Hz.

Measured:

- diffrax (``jturbo.mvem.compiled_simulate``, Kvaerno5 + Newton stage solves, PI step control,
  rtol 1e-7 / atol 1e-9 on the scaled state): compile time, wall time of one scenario (best of
  ``--repeat``), real-time factor; a ``vmap`` batch of ``--batch`` scenarios (throttle and wastegate
  step sizes varied) compiled and run.
- SciPy: ``scipy.integrate.solve_ivp`` (``--scipy-method``, default BDF, same tolerances, Jacobian by
  SciPy's finite differences) on a NumPy implementation of the same right-hand side: the benchmark
  builds it by executing the source of ``jturbo.thermo.flow``, ``jturbo.mvem.components``,
  ``jturbo.mvem.turbo`` and ``jturbo.mvem.model`` with ``jax.numpy`` replaced by ``numpy`` (the same
  equations line by line, evaluated by NumPy on float64 scalars); it checks that this RHS equals the JAX
  one to 1e-12 at the start state and that both solutions agree at the end. SciPy "batched" = the
  batch size times one SciPy scenario (SciPy has no batch mode).

Prints a table (or ``--json``: one object). Not a timed test; numbers go to docs/notes/mvem.md.

    PYTHONPATH=. python benchmarks/mvem.py [--batch 64] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
import time
import types

import jax
import jax.numpy as jnp
import numpy as np


def numpy_modules():
    """NumPy executions of the MVEM equation modules (module docstring); returns the model module."""
    import jturbo.mvem.components as c_mod
    import jturbo.mvem.model as m_mod
    import jturbo.mvem.turbo as t_mod
    import jturbo.thermo.flow as f_mod

    def load(mod, name, extra=None):
        src = inspect.getsource(mod).replace("import jax.numpy as jnp", "import numpy as jnp")
        new = types.ModuleType(name)
        new.__dict__["__name__"] = name
        sys.modules[name] = new  # dataclasses look their module up there
        exec(compile(src, f"<numpy {mod.__name__}>", "exec"), new.__dict__)
        for k, v in (extra or {}).items():
            new.__dict__[k] = v
        return new

    f_np = load(f_mod, "np_flow")
    c_np = load(c_mod, "np_components", {"_flow": f_np})
    t_np = load(t_mod, "np_turbo")
    m_np = load(m_mod, "np_model", {"C": c_np, "TB": t_np})
    m_np.__dict__["jax"] = types.SimpleNamespace(Array=object)  # annotations only
    return m_np


def to_numpy(tree):
    return jax.tree_util.tree_map(lambda x: np.asarray(x) if np.ndim(x) else float(x), tree)


def scenario_batch(model, n):
    """``n`` variants of the benchmark profile (throttle step to 45..75 deg, wastegate step to 0.05..0.2)."""
    from jturbo.mvem import profile as PF
    from jturbo.mvem.transient import model_inputs

    base = PF.scenario("benchmark")
    us = []
    rng = np.random.default_rng(0)
    for i in range(n):
        u = base.u.copy()
        th, wg = (60.0, 0.1) if i == 0 else (rng.uniform(45.0, 75.0), rng.uniform(0.05, 0.2))
        col_th, col_wg = PF.CHANNELS.index("throttle_deg"), PF.CHANNELS.index("wastegate")
        u[(base.t > 2.0) & (base.t <= 14.0), col_th] = th
        u[(base.t > 8.0), col_wg] = wg
        us.append(model_inputs(model, u))
    return base.t, np.stack(us)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="vep4_bounded")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scipy-method", default="BDF")
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    from scipy.integrate import solve_ivp

    from jturbo.mvem import InterpolatedInputs, SolverOptions, compiled_batch_simulate, vep4
    from jturbo.mvem.model import rhs
    from jturbo.mvem.steady import compiled_steady_point

    model, params, lim = vep4.config(a.config)
    opts = SolverOptions()
    ts_in, us_b = scenario_batch(model, a.batch)
    t_out = np.arange(int(round(20.0 * a.rate)) + 1) / a.rate
    y0 = compiled_steady_point(model)(params, jnp.asarray(us_b[0, 0]), lim["y_init"])
    assert bool(y0["converged"]), "steady start state did not converge"
    y0 = np.asarray(y0["y"])
    res = {"config": a.config, "duration_s": 20.0, "n_out": int(t_out.size), "solver": opts.solver,
           "rtol": opts.rtol, "atol": opts.atol, "device": jax.devices()[0].device_kind, "batch": a.batch}

    # --- diffrax, one scenario
    from jturbo.mvem.model import simulate

    one = jax.jit(lambda p, y, ts, us, t: simulate(model, p, y, InterpolatedInputs(ts, us), t, opts))
    args1 = (params, jnp.asarray(y0), jnp.asarray(ts_in), jnp.asarray(us_b[0]), jnp.asarray(t_out))
    t0 = time.perf_counter()
    ys, sol = one(*args1)
    ys.block_until_ready()
    first = time.perf_counter() - t0
    runs = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        ys, sol = one(*args1)
        ys.block_until_ready()
        runs.append(time.perf_counter() - t0)
    res["diffrax_one_run_s"] = min(runs)
    res["diffrax_one_compile_s"] = first - min(runs)
    res["diffrax_steps"] = int(sol.stats["num_steps"])
    res["diffrax_rejected"] = int(sol.stats["num_rejected_steps"])
    res["realtime_factor_one"] = 20.0 / res["diffrax_one_run_s"]
    ys_jax = np.asarray(ys)
    assert np.all(np.isfinite(ys_jax)), "diffrax integration failed"

    # --- diffrax, vmapped batch
    batch = compiled_batch_simulate(model, opts)
    y0b = jnp.asarray(np.repeat(y0[None], a.batch, 0))
    inb = InterpolatedInputs(jnp.asarray(np.repeat(ts_in[None], a.batch, 0)), jnp.asarray(us_b))
    t0 = time.perf_counter()
    yb = batch(params, y0b, inb, jnp.asarray(t_out))
    yb.block_until_ready()
    first = time.perf_counter() - t0
    runs = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        yb = batch(params, y0b, inb, jnp.asarray(t_out))
        yb.block_until_ready()
        runs.append(time.perf_counter() - t0)
    res["diffrax_batch_run_s"] = min(runs)
    res["diffrax_batch_compile_s"] = first - min(runs)
    res["diffrax_batch_per_scenario_s"] = min(runs) / a.batch
    res["batch_all_finite"] = bool(np.all(np.isfinite(np.asarray(yb))))
    # scenario 0 of the batch is the single scenario; under vmap the adaptive steps differ, so agreement is
    # to the global error of the integration, not bitwise
    res["batch_vs_single_max_rel_diff"] = float(np.max(np.abs(np.asarray(yb)[0] - ys_jax) / (np.abs(ys_jax) + 1e-6)))
    assert res["batch_vs_single_max_rel_diff"] < 1e-3, res["batch_vs_single_max_rel_diff"]

    # --- SciPy on the NumPy right-hand side
    m_np = numpy_modules()
    p_np = to_numpy(params)
    u0 = us_b[0]

    def f_np(t, y):
        u = np.array([np.interp(t, ts_in, u0[:, k]) for k in range(u0.shape[1])])
        return m_np.rhs(model, p_np, y, u)

    # the two right-hand sides at the start state with the inputs after the first throttle step (not at rest)
    u_chk = u0[np.searchsorted(ts_in, 3.0)]
    f_jax = np.asarray(jax.jit(lambda y, u: rhs(model, params, y, u))(jnp.asarray(y0), jnp.asarray(u_chk)))
    diff = float(np.max(np.abs(m_np.rhs(model, p_np, y0, u_chk) - f_jax)) / np.max(np.abs(f_jax)))
    res["numpy_rhs_max_diff_rel_to_max"] = diff
    assert diff < 1e-12, diff
    n_calls = [0]

    def counted(t, y):
        n_calls[0] += 1
        return f_np(t, y)

    t0 = time.perf_counter()
    s = solve_ivp(counted, (0.0, 20.0), y0, method=a.scipy_method, t_eval=t_out, rtol=opts.rtol, atol=opts.atol)
    res["scipy_one_s"] = time.perf_counter() - t0
    res["scipy_method"] = a.scipy_method
    res["scipy_rhs_calls"] = n_calls[0]
    res["scipy_success"] = bool(s.success)
    t0 = time.perf_counter()
    for _ in range(200):
        f_np(1.0, y0)
    res["numpy_rhs_call_us"] = (time.perf_counter() - t0) / 200 * 1e6
    res["scipy_vs_diffrax_max_rel_diff"] = float(np.max(np.abs(s.y.T - ys_jax) / (np.abs(ys_jax) + 1e-6)))
    res["scipy_batch_s_estimate"] = res["scipy_one_s"] * a.batch
    res["speedup_one"] = res["scipy_one_s"] / res["diffrax_one_run_s"]
    res["speedup_batch"] = res["scipy_batch_s_estimate"] / res["diffrax_batch_run_s"]
    res["realtime_factor_batch"] = 20.0 * a.batch / res["diffrax_batch_run_s"]

    if a.json:
        print(json.dumps(res))
    else:
        rows = [("diffrax one scenario: compile [s]", res["diffrax_one_compile_s"]),
                ("diffrax one scenario: run [s]", res["diffrax_one_run_s"]),
                ("  steps (rejected)", f"{res['diffrax_steps']} ({res['diffrax_rejected']})"),
                ("  real-time factor", res["realtime_factor_one"]),
                (f"diffrax batch {a.batch}: compile [s]", res["diffrax_batch_compile_s"]),
                (f"diffrax batch {a.batch}: run [s]", res["diffrax_batch_run_s"]),
                ("  real-time factor (all scenarios)", res["realtime_factor_batch"]),
                (f"SciPy {a.scipy_method} one scenario [s]", res["scipy_one_s"]),
                ("  RHS calls / NumPy RHS call [us]", f"{res['scipy_rhs_calls']} / {res['numpy_rhs_call_us']:.0f}"),
                (f"SciPy x {a.batch} (sequential) [s]", res["scipy_batch_s_estimate"]),
                ("speed-up one scenario (SciPy / diffrax)", res["speedup_one"]),
                (f"speed-up batch {a.batch}", res["speedup_batch"]),
                ("max rel. state difference SciPy vs diffrax", res["scipy_vs_diffrax_max_rel_diff"]),
                ("NumPy vs JAX RHS max difference / max |f|", res["numpy_rhs_max_diff_rel_to_max"])]
        print(f"MVEM benchmark: {a.config}, 20 s, device {res['device']}")
        for k, v in rows:
            print(f"  {k:45s} {v:.4g}" if isinstance(v, float) else f"  {k:45s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
