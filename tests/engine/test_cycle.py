"""Closed multi-zone diesel cycle (issue 20 acceptance 1, 2, 5 (sweeps), 7): one compiled cycle per configuration,
shared by module fixtures; 1 pulse x 2 axial x 2 radial parcels, 0.5 deg RK4 steps. The finite differences of
the gradient test call the jit-compiled cycle with Python floats, reusing the program of the fixed-input tests."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.combustion import single_zone as sz
from jturbo.combustion.wiebe import SingleWiebe
from jturbo.engine import species as sp
from jturbo.engine.cycle import charge_composition, simulate_cycle
from jturbo.engine.inputs import CalibrationConstants, CycleConfig, EngineSpec, InjectionPattern, OperatingPoint
from jturbo.traces import EngineGeometry

GEOM = EngineGeometry(bore_m=0.108, stroke_m=0.13, conrod_m=0.2097, compression_ratio=16.0)
ENGINE = EngineSpec(GEOM)
CALIB = CalibrationConstants()
OP = OperatingPoint(speed_rpm=1500.0, p_ivc_Pa=1.7e5, T_ivc_K=340.0, egr_rate=0.1)
RHO_F = ENGINE.injector.fuel_density
V_REF = 80e-6 / RHO_F  # 80 mg per cylinder and cycle
SOI_REF = -8.0
CFG = CycleConfig(n_pulses=1, n_axial=2, n_radial=2, step_deg=0.5)


def injection(soi=SOI_REF, vol=V_REF):
    return InjectionPattern(jnp.atleast_1d(jnp.asarray(soi, float)), jnp.atleast_1d(jnp.asarray(vol, float)),
                            jnp.ones(1))


@pytest.fixture(scope="module")
def fired():
    return simulate_cycle(ENGINE, CALIB, OP, injection(), CFG)


def test_motored_matches_single_zone_model():
    """Acceptance 1: no combustion, frozen cp (constant gamma) and Hohenberg wall heat as the single-zone model."""
    T_frozen = 600.0
    op = OP._replace(egr_rate=0.0)
    cfg = CFG._replace(heat_transfer="hohenberg", frozen_T=T_frozen, combustion=False)
    r = simulate_cycle(ENGINE, CALIB, op, injection(vol=0.0), cfg)
    x = charge_composition(op)
    cp = float(jnp.sum(x * sp.species_cp(T_frozen)))
    gamma = cp / (cp - sp.R_UNIVERSAL)
    params = sz.SingleZoneParams(SingleWiebe(0.0, 40.0, 2.0), 0.0, GEOM.compression_ratio, op.p_ivc_Pa, gamma=gamma)
    inputs = sz.SingleZoneInputs(r.theta_deg, GEOM, op.speed_rpm, op.T_ivc_K, ENGINE.T_wall_K)
    p_sz = sz.simulate_pressure_rk4(params, inputs, substeps=4)
    rms = float(jnp.sqrt(jnp.mean((r.p_Pa - p_sz) ** 2)) / jnp.sqrt(jnp.mean(p_sz**2)))
    assert rms < 0.005
    assert float(r.wall_heat_J) > 0.0
    assert abs(float(r.energy_residual_pct)) < 0.1


def test_motored_nasa_energy_residual():
    r = simulate_cycle(ENGINE, CALIB, OP, injection(vol=0.0), CFG._replace(combustion=False))
    assert abs(float(r.energy_residual_pct)) < 0.1
    assert float(r.imep_gross_bar) < 0.0  # wall heat makes the motored closed-cycle work negative


def test_fired_energy_balance_and_outputs(fired):
    """Acceptance 2: fuel enthalpy in = dU + work + wall heat (+ liquid left) to 0.5 % of the fuel energy."""
    r = fired
    assert abs(float(r.energy_residual_pct)) < 0.5
    assert float(r.fuel_burned_kg[-1]) > 0.75 * float(r.fuel_injected_kg)  # default C_a: ~80 % burned by EVO
    assert 5.0 < float(r.imep_gross_bar) < 25.0
    assert float(r.ca10_deg) < float(r.ca50_deg) < float(r.ca90_deg)
    assert float(r.p_max_bar) > float(jnp.max(r.p_Pa[: 10]) / 1e5)
    for name in ("no_ppm", "soot_mg", "T_evo_K", "p_evo_Pa", "no_g_kWh", "soot_g_kWh"):
        v = float(getattr(r, name))
        assert np.isfinite(v) and v > 0.0, name


@pytest.fixture(scope="module")
def batch():
    egr = jnp.array([0.0, 0.1, 0.2, 0.3, 0.1, 0.1, 0.1, 0.1])
    soi = jnp.array([SOI_REF] * 4 + [-14.0, -11.0, -5.0, -2.0])
    ops = OP._replace(egr_rate=egr)
    inj = InjectionPattern(soi[:, None], jnp.full((8, 1), V_REF), jnp.ones((8, 1)))
    run = jax.vmap(lambda o, i: simulate_cycle(ENGINE, CALIB, o, i, CFG), in_axes=(OperatingPoint(*[0 if f == "egr_rate" else None for f in OperatingPoint._fields]), 0))
    return egr, soi, run(ops, inj)


def test_vmap_equals_loop(batch):
    """Acceptance 7 (batch of 8): vmapped results equal one-by-one calls to 1e-10."""
    egr, soi, rb = batch
    for i in (0, 3, 5):
        r = simulate_cycle(ENGINE, CALIB, OP._replace(egr_rate=float(egr[i])), injection(float(soi[i])), CFG)
        for name in ("p_Pa", "imep_gross_bar", "no_ppm", "soot_mg", "T_evo_K"):
            np.testing.assert_allclose(np.array(getattr(rb, name)[i]), np.array(getattr(r, name)), rtol=1e-10,
                                       atol=1e-10 * float(jnp.max(jnp.abs(getattr(r, name)))))


def test_sweep_trends(batch):
    """Acceptance 5 (sweeps): EGR 0-30 % -> NO falls, soot rises; SOI -14..-2 deg -> NO falls with retard."""
    _, _, rb = batch
    no, soot = np.array(rb.no_ppm), np.array(rb.soot_mg)
    assert np.all(np.diff(no[:4]) < 0) and np.all(np.diff(soot[:4]) > 0)
    no_soi = no[[4, 5, 1, 6, 7]]  # SOI -14, -11, -8, -5, -2
    assert np.all(np.diff(no_soi) < 0)


def test_imep_rises_with_injected_volume():
    """Acceptance 5 (5-point sweep of the injected volume, 60-100 mg): IMEP rises monotonically."""
    imep = [float(simulate_cycle(ENGINE, CALIB, OP, injection(vol=m * 1e-6 / RHO_F), CFG).imep_gross_bar)
            for m in (60.0, 70.0, 80.0, 90.0, 100.0)]
    assert np.all(np.diff(imep) > 0.0), imep


def _outputs(controls):
    """(IMEP, NO, soot, T_EVO) of the reference case; plain Python floats into the jit-compiled cycle, so that
    the finite differences below reuse the compiled program of the ``fired`` fixture."""
    soi, vol_mg, egr, p_ivc_bar = controls
    op = OP._replace(egr_rate=egr, p_ivc_Pa=p_ivc_bar * 1e5)
    r = simulate_cycle(ENGINE, CALIB, op, injection(soi, vol_mg * 1e-6 / RHO_F), CFG)
    return jnp.stack([r.imep_gross_bar, r.no_ppm, r.soot_mg, r.T_evo_K])


X_REF = jnp.array([SOI_REF, 80.0, 0.1, 1.7])
# central-difference steps (SOI deg, volume mg, EGR, p_IVC bar): inside the plateau of a step sweep (h/5...5h
# agree to <= 6e-5 relative; docs/notes/2026-12-22-cycle-integrator.md)
FD_STEPS = (0.002, 0.01, 3e-4, 1e-3)


@pytest.fixture(scope="module")
def jacobian():
    # forward mode (4 controls): compiles in about half the time of jax.jacrev on this model
    return np.array(jax.jit(jax.jacfwd(_outputs))(X_REF))


def _central(j, h):
    x = [float(v) for v in X_REF]
    up, down = list(x), list(x)
    up[j] += h
    down[j] -= h
    return (np.array(_outputs(up)) - np.array(_outputs(down))) / (2 * h)


def test_gradients_match_central_differences(fired, jacobian):
    """Acceptance 4: d(IMEP, NO, soot, T_EVO)/d(SOI, volume, EGR, p_IVC) vs central differences, all 16 entries
    to 1e-3 relative. The differences are first shown to be converged: at h and 2h they agree to 2e-4
    (a kink or jump of the cycle in a control would break this plateau, as the bulk zone draining through
    zero did before its cap; docs/notes/2026-12-22-cycle-integrator.md)."""
    for j, h in enumerate(FD_STEPS):
        fd, fd2 = _central(j, h), _central(j, 2 * h)
        assert np.all(np.abs(fd - fd2) < 2e-4 * np.abs(fd)), (j, fd, fd2)
        rel = np.abs(jacobian[:, j] - fd) / np.abs(fd)
        assert np.all(rel < 1e-3), (j, jacobian[:, j], fd, rel)


def test_gradient_trend_signs(jacobian):
    """Acceptance 5 (gradient signs): NO falls with EGR, rises with advanced SOI; soot rises with EGR; IMEP rises
    with the injected volume."""
    assert jacobian[1, 2] < 0.0
    assert jacobian[1, 0] < 0.0  # advancing = a smaller (more negative) SOI angle
    assert jacobian[2, 2] > 0.0
    assert jacobian[0, 1] > 0.0
