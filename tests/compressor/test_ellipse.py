"""Surge/choke-capable ellipse family (spec 02 §2.7): equations, synthetic truth, GT35V, every canonical map,
and the extrapolation checks of spec 02 §2.8 through :mod:`jturbo.lab.sanity`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import every_map
from testpaths import CANONICAL, COMPRESSOR_MAPS

from jturbo.compressor import CompressorFit, FamilyError, get_family
from jturbo.compressor import ellipse as el
from jturbo.compressor.reduced import reduced_speed, reference_flow
from jturbo.compressor.scales import scales_for
from jturbo.io import read_map
from jturbo.lab.sanity import checks_for_items, sanity_scores
from jturbo.maps import CompressorMap, MapMeta

META = MapMeta(kind="compressor", name="synthetic ellipse", T_ref_K=298.0, p_ref_Pa=1e5, diameter_m=0.076)
SPEEDS = np.linspace(5e4, 1.3e5, 7)
SANITY_ITEMS = checks_for_items(1, 2, 4, 5, 6)  # spec 02 §2.8 items 1, 2, 4, 5, 6


def _scales():
    probe = CompressorMap(speed=SPEEDS, mass_flow=np.full(7, 0.1), pressure_ratio=np.full(7, 2.0), meta=META)
    return scales_for(probe)[0]


def truth_params(scales):
    n = np.asarray(reduced_speed(scales, SPEEDS))
    flow = {"choke": jnp.array([0.12, 0.06]), "choke_curvature": jnp.asarray(0.0),
            "zsl_flow": jnp.array([-1.0, 0.4, -0.2]), "zsl_head": jnp.array([0.15, -0.08, 0.03, -0.01]),
            "curvature": jnp.array([0.3, 0.6, 0.2, -0.1]), "zero_flow_head": jnp.asarray(0.7),
            "speed_scale": jnp.array([0.5 * (n.min() + n.max()), 0.5 * (n.max() - n.min())])}
    eff = {"work": jnp.array([0.5, 0.3]), "through_flow": jnp.array([0.4, 1.5]),
           "parasitic": jnp.array([0.006, 0.004])}
    return {"flow": flow, "eff": eff}


def synthetic_map(noise=0.0, seed=0):
    """Points on the truth's speed lines: 3 on the surge branch, 7 on the stable branch of each line."""
    scales = _scales()
    p = truth_params(scales)
    fam = el.Ellipse()
    w_ref = float(reference_flow(scales))
    sp, fl = [], []
    for N in SPEEDS:
        q_ch, q_zs, *_ = (float(v) for v in el.line_shape(p["flow"], scales, reduced_speed(scales, N)))
        qs = list(q_zs * np.array([0.35, 0.65, 0.9])) + list(q_zs + (q_ch - q_zs) * np.linspace(0.05, 0.85, 7))
        sp += [N] * len(qs)
        fl += [q * w_ref for q in qs]
    sp, fl = np.array(sp), np.array(fl)
    pr = np.asarray(jax.vmap(fam.pressure_ratio, in_axes=(None, None, 0, 0))(p, scales, sp, fl))
    eta = np.asarray(jax.vmap(fam.efficiency, in_axes=(None, None, 0, 0))(p, scales, sp, fl))
    if noise:
        rng = np.random.default_rng(seed)
        fl = fl + noise * fl.max() * rng.standard_normal(fl.size)
        pr = pr + noise * (pr.max() - 1.0) * rng.standard_normal(pr.size)
        eta = eta + noise * rng.standard_normal(eta.size)
    return CompressorMap(speed=sp, mass_flow=fl, pressure_ratio=pr, efficiency=eta, meta=META), p


@pytest.fixture(scope="module")
def gt35v():
    return read_map(CANONICAL / "gt35v_compressor.csv")


@pytest.fixture(scope="module")
def gt35v_fit(gt35v):
    return get_family("ellipse").fit(gt35v, "II")


# ---- equations -------------------------------------------------------------------------------------
def _line(scales, p, N):
    return [float(v) for v in _shape(p["flow"], scales, N)]


_shape = jax.jit(lambda fp, scales, N: el.line_shape(fp, scales, reduced_speed(scales, N)))


def _pr_fns(fam):
    """Jitted Pi(p, scales, N, m) and dPi/dm for one family (one compilation each)."""
    f = jax.jit(fam.pressure_ratio)
    g = jax.jit(jax.grad(fam.pressure_ratio, argnums=3))
    return lambda p, sc, N, q: float(f(p, sc, N, q)), lambda p, sc, N, q: float(g(p, sc, N, q))


def test_speed_line_shape_by_hand():
    scales = _scales()
    p = truth_params(scales)
    fam = el.Ellipse()
    N = 9e4
    q_ch, q_zs, h_zs, cur, h0 = _line(scales, p, N)
    w = float(reference_flow(scales))
    k = float(scales.k)
    pi_zs, pi_0 = (1 + h_zs) ** (k / (k - 1)), (1 + h0) ** (k / (k - 1))
    f, g = _pr_fns(fam)
    pr = lambda q: f(p, scales, N, q * w)  # noqa: E731
    dpr = lambda q: g(p, scales, N, q * w)  # noqa: E731
    # zero-flow build-up, zero slope at zero flow and at the zero-slope line (C¹ there)
    assert pr(0.0) == pytest.approx(pi_0, rel=1e-14)
    assert dpr(0.0) == pytest.approx(0.0, abs=1e-12)
    assert pr(q_zs) == pytest.approx(pi_zs, rel=1e-14)
    assert abs(dpr(q_zs * (1 - 1e-9))) < 1e-6 and abs(dpr(q_zs * (1 + 1e-9))) < 1e-4
    # (E1) at a quarter of the way to choke, (E2) at half of the surge branch
    x = 0.25
    assert pr(q_zs + x * (q_ch - q_zs)) == pytest.approx(pi_zs * (1 - x**cur) ** (1 / cur), rel=1e-13)
    assert pr(0.5 * q_zs) == pytest.approx(pi_0 + (pi_zs - pi_0) * 0.5, rel=1e-13)
    # Pi < 1 before choke (restriction), 0 at and beyond choke
    assert pr(q_ch * 0.999) < 1.0
    assert pr(q_ch) == 0.0 and pr(1.2 * q_ch) == 0.0
    lo, hi = (float(v) for v in jax.jit(fam.flow_limits)(p, scales, N))
    assert (lo, hi) == (0.0, pytest.approx(q_ch * w, rel=1e-14))
    # speed lines start at Pi = 1 at standstill; the choke flow does not vanish there
    q_ch0, q_zs0, h_zs0, *_ = _line(scales, p, 0.0)
    assert h_zs0 == 0.0 and q_ch0 == pytest.approx(0.12) and f(p, scales, 0.0, 0.0) == 1.0


def test_negative_flow_branches_are_c1_at_zero_flow():
    scales = _scales()
    p = truth_params(scales)
    N = 9e4
    q_ch, q_zs, h_zs, cur, h0 = _line(scales, p, N)
    w = float(reference_flow(scales))
    k = float(scales.k)
    pi_zs, pi_0 = (1 + h_zs) ** (k / (k - 1)), (1 + h0) ** (k / (k - 1))
    t = -0.3
    (fc, gc), (fo, go) = _pr_fns(el.Ellipse(negative_flow="cubic")), _pr_fns(el.Ellipse(negative_flow="orifice"))
    assert fc(p, scales, N, t * q_zs * w) == pytest.approx(pi_0 + (pi_zs - pi_0) * (3 * t**2 - 2 * t**3), rel=1e-13)
    assert fo(p, scales, N, t * q_zs * w) == pytest.approx(pi_0 + 3 * (pi_zs - pi_0) * t**2, rel=1e-13)
    for f, g in ((fc, gc), (fo, go)):
        assert g(p, scales, N, -1e-12) == pytest.approx(0.0, abs=1e-8)
        assert f(p, scales, N, -0.2 * q_zs * w) > pi_0  # reverse flow needs a higher pressure ratio


def test_model_i_inverts_the_stable_branch():
    scales = _scales()
    p = truth_params(scales)
    fit = CompressorFit(el.Ellipse(), p, scales, "II")
    w = float(reference_flow(scales))
    for N in (3e4, 9e4, 1.3e5):
        q_ch, q_zs, *_ = _line(scales, p, N)
        q = (q_zs + (q_ch - q_zs) * np.linspace(0.02, 0.95, 9)) * w
        pr = fit.predict_pressure_ratio(N, q)
        np.testing.assert_allclose(fit.predict_mass_flow(N, pr), q, rtol=1e-9)
        # above the zero-slope line the inverse saturates at the zero-slope flow
        assert float(fit.predict_mass_flow(N, 10.0)) == pytest.approx(q_zs * w, rel=1e-14)


def test_options_are_validated():
    for bad in ({"negative_flow": "turbine"}, {"objective": "rms"}, {"choke": "cubic"}, {"eta_floor": 1.2},
                {"n_zsl_head": 0}):
        with pytest.raises(FamilyError):
            el.Ellipse(**bad)
    assert el.Ellipse().directions == ("II", "I")


# ---- synthetic truth -------------------------------------------------------------------------------
def test_synthetic_truth_recovered_noise_free():
    m, truth = synthetic_map()
    fit = get_family("ellipse").fit(m)
    assert fit.converged, fit.results["flow"].message
    for g in ("flow", "eff"):
        for k, v in truth[g].items():
            np.testing.assert_allclose(np.asarray(fit.params[g][k]), np.asarray(v), rtol=1e-6, atol=1e-9,
                                       err_msg=f"{g}.{k}")
    assert not fit.nominal


def test_synthetic_truth_within_three_standard_errors_with_noise():
    m, truth = synthetic_map(noise=1e-3, seed=1)
    fit = get_family("ellipse").fit(m)
    assert fit.converged
    for g, stage in (("flow", "flow"), ("eff", "efficiency")):
        std = fit.results[stage].param_std
        for k, v in truth[g].items():
            if k in ("speed_scale", "choke_curvature"):  # held (not fitted)
                continue
            d = np.abs(np.asarray(fit.params[g][k]) - np.asarray(v))
            s = np.asarray(std[k])
            assert np.all(s > 0) and np.all(d <= 3.0 * s), f"{g}.{k}: |error| {d} vs 3 std {3 * s}"


# ---- GT35V ------------------------------------------------------------------------------------------
def test_gt35v_accuracy(gt35v, gt35v_fit):
    m, fit = gt35v, gt35v_fit
    assert fit.converged, [r.message for r in fit.results.values()]
    e = (fit.predict_pressure_ratio(m.speed, m.mass_flow) / m.pressure_ratio - 1.0) * 100.0
    ee = (fit.predict_efficiency(m.speed, m.mass_flow) - m.efficiency) * 100.0
    rms, rms_e = float(np.sqrt(np.mean(e**2))), float(np.sqrt(np.mean(ee**2)))
    print(f"\nGT35V ellipse Model II: Pi error mean {e.mean():.3f} std {e.std():.3f} rms {rms:.3f} "
          f"max {np.abs(e).max():.3f} %; efficiency rms {rms_e:.2f} max {np.abs(ee).max():.2f} points")
    # measured 0.505 % and 1.18 points (tests/expected/every_map_compressor.json); bounds 1.2 x measured
    assert rms <= 0.61
    assert rms_e <= 1.42
    # Model I on the stable branch (every GT35V point lies right of the fitted zero-slope line)
    q = fit.predict_mass_flow(m.speed, m.pressure_ratio)
    assert np.all(np.isfinite(q))


@pytest.mark.parametrize("speed_min", [None, 20000.0])
def test_gt35v_extrapolation_is_physical(gt35v, gt35v_fit, speed_min):
    rows = {r["check"]: r for r in sanity_scores(gt35v_fit, gt35v, speed_min=speed_min)}
    for item in SANITY_ITEMS:
        assert rows[item]["passed"], rows[item]
    # the choke line is affine in speed with a nonzero standstill flow (item 3)
    assert rows["choke_flow_monotone"]["passed"]
    _, hi = gt35v_fit.flow_limits(0.0)
    assert hi[0] > 0


# ---- every canonical compressor map ------------------------------------------------------------------
def test_every_canonical_compressor_map():
    """Every one of the 18 canonical maps (the list asserted by name): finite predictions, the convergence
    and the in-map errors against tests/expected/every_map_compressor.json (ceiling 1.2 x measured; the
    maps the fit does not converge on are named there, with the stage)."""
    fam = get_family("ellipse")
    names = every_map.map_names()
    lines = ["", "ellipse (Model II, orthogonal-distance fit) on the canonical compressor maps:",
             f"{'map':52s} {'conv':5s} {'Pi mean':>8s} {'std':>7s} {'rms':>7s} {'max':>8s} {'eta rms':>8s} "
             f"{'eta max':>8s}  nominal"]
    rows = {}
    for path in COMPRESSOR_MAPS:
        m = read_map(path)
        fit = fam.fit(m)
        pr = fit.predict_pressure_ratio(m.speed, m.mass_flow)
        assert np.all(np.isfinite(pr)), path.name
        e = (pr / m.pressure_ratio - 1.0) * 100.0
        row = f"{path.name:52s} {str(fit.converged):5s} {e.mean():8.3f} {e.std():7.3f} {np.sqrt(np.mean(e**2)):7.3f} " \
              f"{np.abs(e).max():8.3f}"
        if m.efficiency is not None:
            eta = fit.predict_efficiency(m.speed, m.mass_flow)
            assert np.all(np.isfinite(eta)) and np.all((eta > 0) & (eta < 1)), path.name
            ok = m.efficiency > 0
            ee = (eta - m.efficiency)[ok] * 100.0
            row += f" {np.sqrt(np.mean(ee**2)):8.2f} {np.abs(ee).max():8.2f}"
        else:
            row += f" {'-':>8s} {'-':>8s}"
        q = fit.predict_mass_flow(m.speed, m.pressure_ratio)
        assert np.all(np.isfinite(q)), path.name
        if m.meta.diameter_m is None:
            assert "radius_m" in fit.nominal and any("nominal" in n for n in fit.notes)
        lines.append(row + "  " + ",".join(fit.nominal))
        rows[path.stem] = every_map.fit_row(fit, m, "pressure_ratio")
    print("\n".join(lines))
    assert list(rows) == names
    bad = every_map.mismatches("ellipse", rows)
    assert not bad, "\n".join(bad)
