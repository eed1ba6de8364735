"""Zero Slope Line Method (spec 02 §2.5): equations, synthetic truth, GT35V, every canonical map, and the
extrapolation checks of spec 02 §2.8 through :mod:`jturbo.lab.sanity`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import every_map
from testpaths import CANONICAL, COMPRESSOR_MAPS

from jturbo.compressor import CompressorFit, FamilyError, get_family
from jturbo.compressor import zslm as zs
from jturbo.compressor.reduced import reduced_speed, reference_flow
from jturbo.compressor.scales import scales_for
from jturbo.io import read_map
from jturbo.lab.sanity import checks_for_items, sanity_scores
from jturbo.maps import CompressorMap, MapMeta

META = MapMeta(kind="compressor", name="synthetic zslm", T_ref_K=298.0, p_ref_Pa=1e5, diameter_m=0.076)
SPEEDS = np.linspace(5e4, 1.3e5, 6)
SANITY_ITEMS = checks_for_items(1, 2, 4, 5, 6)  # spec 02 §2.8 items 1, 2, 4, 5, 6


def _scales():
    probe = CompressorMap(speed=SPEEDS, mass_flow=np.full(6, 0.1), pressure_ratio=np.full(6, 2.0), meta=META)
    return scales_for(probe)[0]


def truth_params(g1=0.4):
    flow = {"zsl_flow": jnp.array([0.03, 0.025]), "zsl_head": jnp.array([0.04, 0.18]),
            "choke_width": jnp.array([-2.6, 0.4]), "rate": jnp.array([0.9, g1])}
    eff = {"work": jnp.array([0.5, 0.3]), "through_flow": jnp.array([0.4, 1.5]),
           "parasitic": jnp.array([0.006, 0.004])}
    return {"flow": flow, "eff": eff}


_model_i = jax.jit(jax.vmap(zs.mass_flow_reduced, in_axes=(None, None, 0, 0)))
_model_ii = jax.jit(jax.vmap(zs.pressure_ratio_reduced, in_axes=(None, None, 0, 0)))
_shape = jax.jit(zs.line_shape)


def synthetic_map(p, noise=0.0, seed=0):
    """Points of the truth's speed lines at s = -0.04 .. 0.9 (one left of the ZSL), flow from Model I."""
    scales = _scales()
    k = float(scales.k)
    sp, pr = [], []
    for N in SPEEDS:
        n = float(reduced_speed(scales, N))
        _, h_top, _, _ = (float(v) for v in _shape(p["flow"], n))
        s = np.concatenate([[-0.04], np.linspace(0.0, 0.9, 8)])
        pr += list((1.0 + h_top * (1.0 - s)) ** (k / (k - 1.0)))
        sp += [N] * s.size
    sp, pr = np.array(sp), np.array(pr)
    n = np.asarray(reduced_speed(scales, sp))
    q = np.asarray(_model_i(p["flow"], scales, n, pr))
    fl = q * float(reference_flow(scales))
    assert np.all(fl > 0.005), "synthetic points must have positive flow"
    fam = zs.ZSLM()
    eta = np.asarray(jax.vmap(fam.efficiency, in_axes=(None, None, 0, 0))(p, scales, sp, fl))
    if noise:
        rng = np.random.default_rng(seed)
        fl = fl * (1.0 + noise * rng.standard_normal(fl.size))
        eta = eta + noise * rng.standard_normal(eta.size)
    return CompressorMap(speed=sp, mass_flow=fl, pressure_ratio=pr, efficiency=eta, meta=META)


@pytest.fixture(scope="module")
def gt35v():
    return read_map(CANONICAL / "gt35v_compressor.csv")


@pytest.fixture(scope="module")
def gt35v_fit_i(gt35v):
    return get_family("zslm").fit(gt35v, "I")


# ---- equations -------------------------------------------------------------------------------------
def test_model_ii_is_the_exact_inverse_and_c1():
    scales = _scales()
    fp = truth_params()["flow"]
    k = float(scales.k)
    for N in (2e4, 9e4, 1.3e5):
        n = float(reduced_speed(scales, N))
        q_top, h_top, width, alpha = (float(v) for v in _shape(fp, n))
        # right of the ZSL (Z2), by hand
        s = 0.4
        pi = (1 + h_top * (1 - s)) ** (k / (k - 1))
        q = float(_model_i(fp, scales, jnp.array([n]), jnp.array([pi]))[0])
        assert q == pytest.approx(q_top + width * (1 - np.exp(-alpha * s)), rel=1e-9)  # guard h_top + 1e-12
        # left of it (Z3): linear in s with the slope of (Z2) at s = 0
        pi_l = (1 + h_top * 1.1) ** (k / (k - 1))
        q_l = float(_model_i(fp, scales, jnp.array([n]), jnp.array([pi_l]))[0])
        assert q_l == pytest.approx(q_top - 0.1 * width * alpha, rel=1e-9)
        # Model II inverts Model I everywhere on the line
        pis = (1 + h_top * (1 - np.linspace(-0.3, 0.999, 15))) ** (k / (k - 1))
        qs = _model_i(fp, scales, jnp.full(15, n), jnp.asarray(pis))
        np.testing.assert_allclose(np.asarray(_model_ii(fp, scales, jnp.full(15, n), qs)), pis, rtol=1e-10)
    # C¹ at the ZSL (Model I in Pi) and at the Pi = 1 end of Model II (the bounded tail)
    n = float(reduced_speed(scales, 9e4))
    q_top, h_top, width, alpha = (float(v) for v in _shape(fp, n))
    pi_top = (1 + h_top) ** (k / (k - 1))
    d1 = jax.jit(jax.grad(lambda r: zs.mass_flow_reduced(fp, scales, n, r)))
    assert float(d1(pi_top * (1 - 1e-10))) == pytest.approx(float(d1(pi_top * (1 + 1e-10))), rel=1e-6)
    q_1 = float(zs.unit_flow(fp, n))
    d2 = jax.jit(jax.grad(lambda q: zs.pressure_ratio_reduced(fp, scales, n, q)))
    assert float(d2(q_1 * (1 - 1e-12))) == pytest.approx(float(d2(q_1 * (1 + 1e-12))), rel=1e-6)
    f2 = jax.jit(lambda q: zs.pressure_ratio_reduced(fp, scales, n, q))
    assert float(f2(q_1)) == pytest.approx(1.0, abs=1e-12)
    assert 0.0 < float(f2(3.0 * q_1)) < 1.0  # the tail stays bounded in (0, 1)
    # standstill: Pi = 1 at every flow
    assert float(jax.jit(lambda q: zs.pressure_ratio_reduced(fp, scales, 0.0, q))(0.0)) == 1.0


def test_options_are_validated():
    with pytest.raises(FamilyError, match="alpha"):
        zs.ZSLM(alpha="linear")
    with pytest.raises(FamilyError, match="eta_floor"):
        zs.ZSLM(eta_floor=0.0)
    assert zs.ZSLM().directions == ("I", "II") and zs.ZSLM().alpha == "speed"


# ---- synthetic truth -------------------------------------------------------------------------------
@pytest.mark.parametrize("alpha", ["speed", "constant"])
def test_synthetic_truth_recovered_noise_free(alpha):
    p = truth_params(g1=0.4 if alpha == "speed" else 0.0)
    m = synthetic_map(p)
    fit = get_family("zslm", alpha=alpha).fit(m, "I")
    assert fit.converged, [r.message for r in fit.results.values()]
    for g in ("flow", "eff"):
        for k, v in p[g].items():
            np.testing.assert_allclose(np.asarray(fit.params[g][k]), np.asarray(v), rtol=1e-6, atol=1e-10,
                                       err_msg=f"{g}.{k}")


def test_synthetic_truth_within_three_standard_errors_with_noise():
    p = truth_params()
    m = synthetic_map(p, noise=2e-3, seed=3)
    fit = get_family("zslm").fit(m, "I")
    assert fit.converged
    for g, stage in (("flow", "flow"), ("eff", "efficiency")):
        std = fit.results[stage].param_std
        for k, v in p[g].items():
            d = np.abs(np.asarray(fit.params[g][k]) - np.asarray(v))
            s = np.asarray(std[k])
            assert np.all(s > 0) and np.all(d <= 3.0 * s), f"{g}.{k}: |error| {d} vs 3 std {3 * s}"


# ---- GT35V ------------------------------------------------------------------------------------------
def test_gt35v_model_i_flow_error(gt35v, gt35v_fit_i):
    m, fit = gt35v, gt35v_fit_i
    assert fit.converged
    e = (fit.predict_mass_flow(m.speed, m.pressure_ratio) / m.mass_flow - 1.0) * 100.0
    ee = (fit.predict_efficiency(m.speed, m.mass_flow) - m.efficiency) * 100.0
    print(f"\nGT35V ZSLM Model I: flow error mean {e.mean():.3f} std {e.std():.3f} rms {np.sqrt(np.mean(e**2)):.3f} "
          f"max {np.abs(e).max():.3f} % (Moraal's ZSLM means: -4.74, -5.48, 0.115 %); "
          f"efficiency rms {np.sqrt(np.mean(ee**2)):.2f} points (head from the Model II inverse)")
    # regression guards at the measured level (mean -0.3 %, rms 5.7 %), not an accuracy claim
    assert abs(e.mean()) <= 1.0 and np.sqrt(np.mean(e**2)) <= 7.0


def test_gt35v_model_ii(gt35v):
    fit = get_family("zslm").fit(gt35v, "II")
    e = (fit.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow) / gt35v.pressure_ratio - 1.0) * 100.0
    ee = (fit.predict_efficiency(gt35v.speed, gt35v.mass_flow) - gt35v.efficiency) * 100.0
    print(f"\nGT35V ZSLM Model II: Pi error mean {e.mean():.3f} rms {np.sqrt(np.mean(e**2)):.3f} %; "
          f"efficiency rms {np.sqrt(np.mean(ee**2)):.2f} points")
    assert fit.converged and np.sqrt(np.mean(e**2)) <= 2.5 and np.sqrt(np.mean(ee**2)) <= 2.5
    rows = {r["check"]: r for r in sanity_scores(fit, gt35v, speed_min=20000.0)}
    assert all(rows[c]["passed"] for c in SANITY_ITEMS), rows


@pytest.mark.parametrize("speed_min", [
    # Judged in its own direction (issue 19: flow swept over pressure ratio), the Model I fit's line at
    # 1 % of the lowest speed (or at 2000 rpm) still carries 12-13 % of the largest mapped flow at Pi = 1
    # (item 1 fails);
    # the old test passed only because the lab judged Model I fits through their Model II prediction.
    pytest.param(sm, marks=pytest.mark.xfail(strict=True, reason="zslm Model I: flow at Pi = 1 does not "
                                             "vanish near standstill (known, issue 19)"))
    for sm in (None, 20000.0)])
def test_gt35v_extrapolation_is_physical(gt35v, gt35v_fit_i, speed_min):
    rows = {r["check"]: r for r in sanity_scores(gt35v_fit_i, gt35v, speed_min=speed_min)}
    for item in SANITY_ITEMS:
        assert rows[item]["passed"], rows[item]


# ---- every canonical compressor map ------------------------------------------------------------------
def test_every_canonical_compressor_map():
    """Every one of the 18 canonical maps (the list asserted by name): finite predictions, the convergence
    and the in-map errors of the Model I fit against tests/expected/every_map_compressor.json (ceiling
    1.2 x measured; the maps the fit does not converge on are named there, with the stage)."""
    fam = get_family("zslm")
    names = every_map.map_names()
    rows = {}
    lines = ["", "zslm (Model I: flow error) on the canonical compressor maps:",
             f"{'map':52s} {'conv':5s} {'m mean':>8s} {'std':>7s} {'rms':>7s} {'max':>8s} {'eta rms':>8s}  nominal"]
    for path in COMPRESSOR_MAPS:
        m = read_map(path)
        fit = fam.fit(m, "I")
        q = fit.predict_mass_flow(m.speed, m.pressure_ratio)
        pr = fit.predict_pressure_ratio(m.speed, m.mass_flow)
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(pr)), path.name
        e = (q / m.mass_flow - 1.0) * 100.0
        row = f"{path.name:52s} {str(fit.converged):5s} {e.mean():8.3f} {e.std():7.3f} {np.sqrt(np.mean(e**2)):7.3f} " \
              f"{np.abs(e).max():8.3f}"
        if m.efficiency is not None:
            eta = fit.predict_efficiency(m.speed, m.mass_flow)
            assert np.all(np.isfinite(eta)) and np.all((eta > 0) & (eta < 1)), path.name
            ok = m.efficiency > 0
            row += f" {np.sqrt(np.mean(((eta - m.efficiency)[ok] * 100.0) ** 2)):8.2f}"
        else:
            row += f" {'-':>8s}"
        if m.meta.diameter_m is None:
            assert "radius_m" in fit.nominal and any("nominal" in n for n in fit.notes)
        lines.append(row + "  " + ",".join(fit.nominal))
        rows[path.stem] = every_map.fit_row(fit, m, "mass_flow")
    print("\n".join(lines))
    assert list(rows) == names
    bad = every_map.mismatches("zslm", rows)
    assert not bad, "\n".join(bad)


def test_truth_fit_predictions_match_the_kernels():
    scales = _scales()
    p = truth_params()
    fit = CompressorFit(zs.ZSLM(), p, scales, "I")
    n = float(reduced_speed(scales, 9e4))
    _, hi = fit.flow_limits(9e4)
    assert hi[0] == pytest.approx(float(zs.unit_flow(p["flow"], n)) * float(reference_flow(scales)), rel=1e-13)
    line = fit.speed_line(9e4, n=20)
    assert line["pressure_ratio"][-1] == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.diff(line["pressure_ratio"]) < 0)
