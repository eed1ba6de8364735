"""Acceptance 2 and 3 (issue 23) on the VEP4 configuration from the bundled parameter files.

Compiled programs (each compiled once per session, shared through module fixtures and the lru caches of
jturbo.mvem): the single-point steady solver with ODE warm-up (grid and finite differences, in a Python
loop), ONE batched simulation (throttle and wastegate steps, each preceded by 60 s at rest: the state at
the step is the "ODE run to rest"), the implicit Jacobian of the steady state, and the output evaluation.
"""

import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.errors import InputValidationError
from jturbo.mvem import (InterpolatedInputs, ModelError, SolverOptions, compiled_batch_simulate, named_outputs,
                         vep4)
from jturbo.mvem import turbo as TB
from jturbo.mvem import components as C
from jturbo.mvem import model as MD
from jturbo.mvem.steady import SteadyOptions, compiled_steady_point, steady_state

NAME = "vep4_bounded"
STEP_OPTS = SolverOptions(rtol=1e-9, atol=1e-11)  # the batched rest + step simulations


@pytest.fixture(scope="module")
def cfg():
    return vep4.config(NAME)


GRID_TH, GRID_N = np.array([15.0, 30.0, 90.0]), np.array([1500.0, 3000.0, 4500.0])
U_REF = (30.0, 0.3, 3000.0)  # throttle, wastegate, speed of the single-point tests (a grid point)
T_REST = 60.0  # s at constant inputs before the steps (the slowest mode, turbo at low boost, takes seconds)


@pytest.fixture(scope="module")
def steady_point(cfg):
    model, _, _ = cfg
    return compiled_steady_point(model)


@pytest.fixture(scope="module")
def grid(cfg, steady_point):
    """Steady states on the 3 x 3 grid (one compiled single-point root solve with ODE warm-up, looped)."""
    model, params, lim = cfg
    TH, N = np.meshgrid(GRID_TH, GRID_N, indexing="ij")
    us = vep4.inputs(TH.ravel(), U_REF[1], N.ravel())
    pts = [steady_point(params, u, lim["y_init"]) for u in us]
    o = {k: np.stack([np.asarray(p[k]) for p in pts]) for k in pts[0]}
    i_ref = int(np.flatnonzero((TH.ravel() == U_REF[0]) & (N.ravel() == U_REF[2]))[0])
    return o, N, i_ref


@pytest.fixture(scope="module")
def steps(cfg):
    """ONE batched simulation from the file's initial state: T_REST s at U_REF, then a throttle step 30 -> 40 deg
    (scenario 0) or a wastegate step 0.3 -> 0.6 (scenario 1). Returns local time (step at 0.5 s), the scaled
    state at the step (the ODE run to rest) and the named outputs of both scenarios."""
    model, params, lim = cfg
    u0 = vep4.inputs(*U_REF)
    t_loc = jnp.linspace(0.0, 4.0, 801)
    t_out = jnp.concatenate([jnp.zeros(1), T_REST - 0.5 + t_loc])
    t_in = jnp.array([0.0, T_REST, T_REST + 5e-4, T_REST + 3.5])
    u_thr, u_wg = u0.at[0].set(40.0), u0.at[1].set(0.6)
    us = jnp.stack([jnp.stack([u0, u0, u1, u1]) for u1 in (u_thr, u_wg)])
    y0 = jnp.broadcast_to(lim["y_init"], (2, lim["y_init"].size))
    ys = compiled_batch_simulate(model, STEP_OPTS)(params, y0, InterpolatedInputs(jnp.stack([t_in, t_in]), us), t_out)
    ys = ys[:, 1:]
    out = jax.jit(jax.vmap(jax.vmap(lambda y, u: named_outputs(model, params, y, u))))
    u_end = jnp.broadcast_to(jnp.stack([u_thr, u_wg])[:, None, :], (2, t_loc.size, u0.size))
    o = {k: np.asarray(v) for k, v in out(ys, u_end).items()}
    i_step = int(np.flatnonzero(np.asarray(t_loc) <= 0.5)[-1])
    return np.asarray(t_loc), np.asarray(ys[:, i_step]), [{k: v[j] for k, v in o.items()} for j in range(2)]


def test_grid_steady_states_are_physically_plausible(cfg, grid):
    model, params, lim = cfg
    o, N, _ = grid
    assert o["converged"].all()
    p_amb = params["boundaries"]["ambient"]["p"]
    V_d = params["links"]["engine"]["V_d"]
    # throttle is a restriction: manifold below the pressure before the throttle; boost >= ~ambient
    assert np.all(o["p_im_Pa"] <= o["p_ic_Pa"] + 1.0)
    assert np.all(o["p_ic_Pa"] > 0.97 * p_amb) and np.all(o["p_ic_Pa"] < 3.0 * p_amb)
    assert np.all(o["p_em_Pa"] > p_amb)
    assert np.all((o["omega_tc_rad_s"] >= lim["omega_min"]) & (o["omega_tc_rad_s"] <= lim["omega_max"]))
    # air flow vs displacement: a four-stroke engine swallows eta_vol * rho_im * V_d * N/2 with eta_vol in (0, 1]
    rho_im = o["p_im_Pa"] / (params["gas"]["air"]["R"] * o["T_im_K"])
    swept = rho_im * V_d * N.ravel() / 60.0 / 2.0
    ratio = o["W_air_kg_s"] / swept
    assert np.all((ratio > 0.4) & (ratio <= 1.0))
    # mass balance at rest: throttle, compressor and engine flows agree
    np.testing.assert_allclose(o["W_throttle_kg_s"], o["W_air_kg_s"], rtol=1e-8)
    np.testing.assert_allclose(o["W_c_kg_s"], o["W_air_kg_s"], rtol=1e-8)
    # more throttle -> more air at every speed; wide open throttle gives positive torque
    W = o["W_air_kg_s"].reshape(3, 3)
    assert np.all(np.diff(W, axis=0) > 0)
    assert np.all(o["torque_Nm"].reshape(3, 3)[-1] > 50.0)


def test_steady_state_equals_the_ode_run_to_rest(cfg, grid, steps):
    model, params, lim = cfg
    o, _, i = grid
    _, y_rest, _ = steps
    for y in y_rest:  # both scenarios: T_REST s at U_REF from the file's initial state
        np.testing.assert_allclose(y, o["y"][i], rtol=1e-6)
    np.testing.assert_allclose(o["p_ic_Pa"][i], o["y"][i][model.volume_index("intercooler")] * 1e5, rtol=1e-12)


def test_steady_gradients_match_central_differences(cfg, grid, steady_point):
    model, params, lim = cfg
    o, _, i_ref = grid
    opts = SteadyOptions(warmup_s=0.0)  # start at the converged root: no ODE in this program

    def f(u, y0):
        y, ok = steady_state(model, params, u, y0, opts)
        out = named_outputs(model, params, y, u)
        return jnp.stack([out["p_ic_Pa"], out["torque_Nm"]])

    u0 = vep4.inputs(*U_REF)
    y_guess = jnp.asarray(o["y"][i_ref])
    jac = np.asarray(jax.jit(jax.jacfwd(f))(u0, y_guess))  # (2 outputs, 4 inputs), implicit differentiation
    steps = {"throttle_deg": 0.01, "wastegate": 1e-4, "speed_rpm": 0.5}
    for wrt, h in steps.items():
        e = jnp.zeros_like(u0).at[model.input_index(wrt)].set(h)
        # the shared steady solver (warm-up from the root, Newton to 1e-11): no extra compiled program
        hi, lo = (steady_point(params, u0 + s * e, y_guess) for s in (1.0, -1.0))
        assert bool(hi["converged"]) and bool(lo["converged"])
        fd = np.array([(float(hi[k]) - float(lo[k])) / (2 * h) for k in ("p_ic_Pa", "torque_Nm")])
        ad = jac[:, model.input_index(wrt)]
        np.testing.assert_allclose(ad, fd, rtol=1e-4, err_msg=wrt)
        assert np.all(np.abs(fd) > 0)  # boost and torque really depend on this input here


def _time_constant(t, x, t_step):
    """Time after ``t_step`` at which ``x`` has covered 63.2 % of its total change."""
    x0, x1 = x[t <= t_step][-1], x[-1]
    frac = (x - x0) / (x1 - x0)
    after = (t > t_step) & (frac >= 1 - np.exp(-1))
    return t[after][0] - t_step


def test_throttle_and_wastegate_steps_have_expected_signs_and_time_constants(cfg, steps, record_property):
    model, params, lim = cfg
    t, _, (thr, wg) = steps
    # throttle opening: manifold pressure, air flow and torque rise; the manifold fills fast (< 0.1 s),
    # the turbo follows with its lag (slower than the manifold)
    assert thr["p_im_Pa"][-1] > thr["p_im_Pa"][0] and thr["W_air_kg_s"][-1] > thr["W_air_kg_s"][0]
    assert thr["torque_Nm"][-1] > thr["torque_Nm"][0]
    assert thr["omega_tc_rad_s"][-1] > thr["omega_tc_rad_s"][0]
    tau_im = _time_constant(t, thr["p_im_Pa"], 0.5)
    tau_tc_thr = _time_constant(t, thr["omega_tc_rad_s"], 0.5)
    assert tau_im < 0.1 < tau_tc_thr < 3.0
    # wastegate opening: less turbine flow -> turbo slows, boost falls, exhaust back-pressure falls
    assert wg["omega_tc_rad_s"][-1] < wg["omega_tc_rad_s"][0]
    assert wg["p_ic_Pa"][-1] < wg["p_ic_Pa"][0] and wg["p_em_Pa"][-1] < wg["p_em_Pa"][0]
    tau_wg = _time_constant(t, wg["p_ic_Pa"], 0.5)
    assert params["lags"]["wastegate"]["tau"] < tau_wg < 3.0  # actuator lag plus turbo lag
    record_property("tau_im_throttle_s", float(tau_im))
    record_property("tau_tc_throttle_s", float(tau_tc_thr))
    record_property("tau_boost_wastegate_s", float(tau_wg))
    print(f"tau_im={tau_im:.4f} s, tau_tc(throttle)={tau_tc_thr:.3f} s, tau_boost(wastegate)={tau_wg:.3f} s")


def test_published_fits_leave_the_unit_interval_and_the_bounded_variant_does_not():
    _, params, _ = vep4.config("vep4")
    tp = TB.Vep4TurbineParams(**params["links"]["turbine"])
    ge = params["gas"]["exhaust"]
    cp, k = ge["cp"], ge["cp"] / (ge["cp"] - ge["R"])
    beta = np.linspace(1.05, 3.0, 40)
    omega = np.linspace(3000.0, 22000.0, 40)
    B, O = np.meshgrid(beta, omega)
    T_in, p_out = 1100.0, 1.05e5
    p_in = B * p_out
    W = TB.vep4_turbine_flow(tp, T_in, p_in, p_out)
    raw = np.asarray(TB.vep4_turbine_efficiency_raw(tp, W, T_in, p_in, p_out, O, cp, k))
    frac_out = np.mean((raw <= 0) | (raw >= 1))
    assert frac_out > 0.5  # the published turbine-efficiency fit is outside (0, 1) on most of the grid
    bounded = np.asarray(TB.vep4_turbine_efficiency_bounded(tp, T_in, p_in, p_out, O, cp, k))
    assert np.all((bounded >= tp.eta_min) & (bounded <= tp.eta_max))
    poly = params["links"]["engine"]["eta_vol_poly"]
    p_kpa = np.linspace(25.0, 350.0, 66)
    c = np.asarray(C.polynomial(poly, jnp.asarray(p_kpa)))
    np.testing.assert_allclose(c, np.polyval(np.asarray(poly), p_kpa), rtol=1e-12)
    assert c.max() > 2.0  # the published polynomial: eta_vol factor > 2 at 350 kPa
    # the engine component's volumetric efficiency: published leaves (0, 1], bounded stays in [0.05, 1]
    model_b, _, _ = vep4.config("vep4_bounded")
    model_p, _, _ = vep4.config("vep4")
    link_b = [lk for lk in model_b.links if lk.kind == "engine"][0]
    link_p = [lk for lk in model_p.links if lk.kind == "engine"][0]
    ctx = {"u": {"speed_rpm": 3000.0, "lambda": 1.0}}
    eb, ep = [], []
    for p in (30e3, 100e3, 200e3, 260e3, 320e3):
        up, dn = MD.Node(jnp.asarray(p), jnp.asarray(310.0)), MD.Node(jnp.asarray(1.1 * p), jnp.asarray(1100.0))
        eb.append(float(MD.link_engine(link_b, params, params["links"]["engine"], up, dn, ctx).extra["eta_vol"]))
        ep.append(float(MD.link_engine(link_p, params, params["links"]["engine"], up, dn, ctx).extra["eta_vol"]))
    assert max(ep) > 1.0
    assert all(0.05 <= e <= 1.0 for e in eb)


def test_bad_parameter_files_raise(tmp_path):
    for f in vep4.DATA_DIR.glob("*.csv"):
        shutil.copy(f, tmp_path / f.name)
    sp = tmp_path / vep4.SCALAR_FILE
    lines = sp.read_text().splitlines()
    sp.write_text("\n".join(ln for ln in lines if not ln.startswith("Turbo.inertia_tc,")) + "\n")
    with pytest.raises(InputValidationError, match="parameter 'Turbo.inertia_tc' is missing"):
        vep4.read_parameter_files(tmp_path)
    sp.write_text("\n".join(ln.replace("controlVolumes.intakeManifold.V,0.0018", "controlVolumes.intakeManifold.V,-0.0018")
                            for ln in lines) + "\n")
    with pytest.raises(ModelError, match="intake_manifold.*-0.0018"):
        vep4.build_params(vep4.read_parameter_files(tmp_path))
    sp.write_text("\n".join(ln.replace("geometry.V_d,0.001953", "geometry.V_d,abc") for ln in lines) + "\n")
    with pytest.raises(InputValidationError, match="line .*not a number"):
        vep4.read_parameter_files(tmp_path)
    with pytest.raises(ModelError, match="unknown MVEM configuration"):
        vep4.config("vep5")
