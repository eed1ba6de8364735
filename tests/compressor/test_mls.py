"""Moving least squares (spec 02 §2.1, (2.30)–(2.36)): kernel, rank deficiency, analytic surface, GT35V."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import greybox_truth as gt
import jturbo  # noqa: F401  (float64)
from jturbo.compressor import mls as M
from jturbo.compressor import mls_kernel as K
from jturbo.compressor.base import FamilyError
from jturbo.compressor.mls import MLS, diagnostics, extrapolating
from jturbo.io import read_map
from jturbo.lab.sanity import checks_for_items, sanity_scores
from jturbo.maps import CompressorMap
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"
#: spec 02 §2.8 items 1, 2, 4, 5, 6 as scored by jturbo.lab.sanity
REQUIRED = checks_for_items(1, 2, 4, 5, 6)  # spec 02 §2.8 items 1, 2, 4, 5, 6


def rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


# ---- kernel ------------------------------------------------------------------------------------------------
def _grid_nodes(n=9):
    g = np.linspace(0.0, 1.0, n)
    U, V = np.meshgrid(g, g)
    return jnp.asarray(U.ravel()), jnp.asarray(V.ravel())


@functools.lru_cache(maxsize=None)
def _values(weight, basis):
    def one(nu, nv, y, mask, u, v, radii):
        return K.local_value(weight, basis, nu, nv, y, mask, u, v, radii)

    return jax.jit(jax.vmap(one, in_axes=(None, None, None, None, 0, 0, None)))


def linear_f(u, v):
    return 1.3 - 0.7 * u + 2.1 * v


def quadratic_f(u, v):
    return 0.4 + u - 0.5 * v + 1.5 * u * u - 0.8 * u * v + 0.9 * v * v


@pytest.mark.parametrize("weight", K.WEIGHTS)
@pytest.mark.parametrize("basis,f", [("linear", linear_f), ("quadratic", quadratic_f)])
def test_basis_reproduces_its_polynomials(weight, basis, f):
    """MLS with a complete basis of degree p reproduces every polynomial of degree p (consistency of (2.34))."""
    nu, nv = _grid_nodes()
    rng = np.random.default_rng(1)
    qu, qv = rng.uniform(0.05, 0.95, 25), rng.uniform(0.05, 0.95, 25)
    got, S = _values(weight, basis)(nu, nv, f(nu, nv), jnp.ones(nu.size), jnp.asarray(qu), jnp.asarray(qv),
                                    jnp.array([0.3, 0.4]))
    assert np.all(np.asarray(S) > K.SUPPORT_TAPER)
    # exact up to the documented ridge (relative order 1e-5 of the coefficients)
    np.testing.assert_allclose(np.asarray(got), f(qu, qv), rtol=0, atol=1e-5)


def test_linear_basis_does_not_reproduce_a_quadratic():
    """The reproduction above is a property of the basis, not of the node set (the test can fail)."""
    nu, nv = _grid_nodes()
    got, _ = _values("wendland", "linear")(nu, nv, quadratic_f(nu, nv), jnp.ones(nu.size), jnp.array([0.5]),
                                           jnp.array([0.5]), jnp.array([0.3, 0.4]))
    assert abs(float(got[0]) - quadratic_f(0.5, 0.5)) > 1e-3


def test_weights_are_compact_and_smooth_at_the_edge():
    for kind in K.WEIGHTS:
        assert float(K.weight(kind, 0.0)) == pytest.approx(1.0)
        assert float(K.weight(kind, 1.0)) == 0.0 and float(K.weight(kind, 4.0)) == 0.0
        g = jax.grad(lambda d2: K.weight(kind, d2))
        # derivative in d² tends to 0 at the support edge (C¹ across it) and is finite at the centre
        assert abs(float(g(1.0 - 1e-6))) < 1e-3
        assert np.isfinite(float(g(0.0)))
    # Wendland C2 by hand: (1 - d)^4 (4 d + 1) at d = 0.5
    assert float(K.weight("wendland", 0.25)) == pytest.approx(0.5**4 * 3.0, rel=1e-14)


def test_conformal_coordinates_by_hand():
    """(2.35)–(2.36): alpha = arctan(V_rel/N_rel), normalised by the data's extreme angles."""
    ref = jnp.array([100000.0, 0.4, 0.2, 0.9])
    u, v = K.coordinates(ref, 50000.0, 0.1)
    assert float(u) == 0.5
    assert float(v) == pytest.approx((np.arctan(0.25 / 0.5) - 0.2) / 0.7, rel=1e-8)
    # zero speed: finite, alpha -> pi/2 for positive flow, 0 at zero flow; finite gradients
    assert float(K.coordinates(ref, 0.0, 0.1)[1]) == pytest.approx((np.pi / 2 - 0.2) / 0.7, rel=1e-6)
    gr = jax.grad(lambda s, q: K.coordinates(ref, s, q)[1], argnums=(0, 1))(0.0, 0.0)
    assert all(np.isfinite(float(x)) for x in gr)


@pytest.mark.parametrize("basis", ["linear", "quadratic"])
def test_raw_moment_evaluation_equals_the_direct_system(basis):
    """local_value (raw moments + binomial shift) equals the directly formed P^T W P system on scattered
    nodes with masked ones, including queries at the support edge and outside the nodes' hull."""
    rng = np.random.default_rng(7)
    nu, nv = jnp.asarray(rng.uniform(0.3, 1.0, 40)), jnp.asarray(rng.uniform(0.0, 1.0, 40))
    y = jnp.asarray(rng.normal(size=40))
    mask = jnp.asarray((rng.uniform(size=40) > 0.2).astype(float))
    qu, qv = jnp.asarray(rng.uniform(0.2, 1.1, 200)), jnp.asarray(rng.uniform(-0.1, 1.1, 200))
    radii = jnp.array([0.12, 0.15])
    fast = jax.vmap(lambda a, b: K.local_value("wendland", basis, nu, nv, y, mask, a, b, radii))(qu, qv)
    ref = jax.vmap(lambda a, b: K.local_value_direct("wendland", basis, nu, nv, y, mask, a, b, radii))(qu, qv)
    np.testing.assert_allclose(np.asarray(fast[1]), np.asarray(ref[1]), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.asarray(fast[0]), np.asarray(ref[0]), rtol=0, atol=1e-7)
    assert np.max(np.abs(np.asarray(ref[0]))) > 0.5  # values of order 1: the tolerance is relative 1e-7


# ---- rank deficiency ------------------------------------------------------------------------------------
@pytest.mark.parametrize("basis", ["linear", "quadratic"])
def test_single_speed_line_in_support_is_flagged_and_falls_back_to_the_line(basis):
    """Nodes on one speed line (u = const): A(x) of (2.33) is singular; the rule gives the lower-order fit
    along the line, constant across speed, and the diagnostics flag the point."""
    v = jnp.linspace(0.0, 1.0, 10)
    u = jnp.full(10, 0.5)
    y = 2.0 + 3.0 * v - 1.5 * v * v if basis == "quadratic" else 2.0 + 3.0 * v
    radii = jnp.array([0.3, 0.4])
    w = K.weight("wendland", ((u - 0.6) / 0.3) ** 2 + ((v - 0.37) / 0.4) ** 2)
    P = K.basis(basis, (u - 0.6) / 0.3, (v - 0.37) / 0.4)
    A = np.asarray((P * w[:, None]).T @ P)
    assert np.linalg.matrix_rank(A, tol=1e-10 * np.abs(A).max()) < A.shape[0]  # plain (2.32) is singular
    val, S = K.local_value("wendland", basis, u, v, y, jnp.ones(10), 0.6, 0.37, radii)
    want = 2.0 + 3.0 * 0.37 - (1.5 * 0.37**2 if basis == "quadratic" else 0.0)
    assert float(val) == pytest.approx(want, rel=1e-4)
    n, e, bad = K.diagnostics("wendland", basis, u, v, jnp.ones(10), 0.6, 0.37, radii)
    assert bool(bad) and int(n) >= 3 and float(e) < K.RANK_TOL


def test_too_few_and_no_nodes_in_support_stay_finite():
    nu, nv = jnp.array([0.5, 0.55]), jnp.array([0.5, 0.52])
    y = jnp.array([1.0, 1.2])
    radii = jnp.array([0.2, 0.2])
    for basis in ("linear", "quadratic"):
        val, S = K.local_value("gauss", basis, nu, nv, y, jnp.ones(2), 0.52, 0.5, radii)
        n, _, bad = K.diagnostics("gauss", basis, nu, nv, jnp.ones(2), 0.52, 0.5, radii)
        assert int(n) == 2 and bool(bad)
        assert 1.0 <= float(val) <= 1.2  # two nodes: a value between them, no wild extrapolation
        # empty support: exactly 0 (the caller's trend alone), and finite gradients
        val0, S0 = K.local_value("gauss", basis, nu, nv, y, jnp.ones(2), 0.95, 0.1, radii)
        assert float(val0) == 0.0 and float(S0) == 0.0
        g = jax.grad(lambda a, b: K.local_value("gauss", basis, nu, nv, y, jnp.ones(2), a, b, radii)[0],
                     argnums=(0, 1))(0.62, 0.5)
        assert all(np.isfinite(float(x)) for x in g)


# ---- analytic surface -------------------------------------------------------------------------------------
N_TOP = 150000.0


def analytic_pr(speed, flow):
    n = speed / N_TOP
    x = flow / (0.4 * n)
    return 1.0 + 2.5 * n**2 * (1.1 - 0.3 * x - 0.8 * x**2)


def analytic_eff(speed, flow):
    n = speed / N_TOP
    x = flow / (0.4 * n)
    return 0.78 - 0.6 * (x - 0.6) ** 2 - 0.1 * (n - 0.7) ** 2


def _analytic_map(n_lines=7, n_per_line=9):
    speeds = np.linspace(0.4, 1.0, n_lines) * N_TOP
    s, q = [], []
    for sp in speeds:
        qq = np.linspace(0.25, 0.9, n_per_line) * 0.4 * sp / N_TOP
        s.append(np.full_like(qq, sp))
        q.append(qq)
    s, q = np.concatenate(s), np.concatenate(q)
    return CompressorMap(s, q, analytic_pr(s, q), analytic_eff(s, q), meta=gt.META)


@pytest.fixture(scope="module")
def analytic():
    m = _analytic_map()
    return m, MLS(trend="none").fit(m)


def test_analytic_surface_reproduced_inside_the_data(analytic):
    """Plain MLS (trend 'none') of a smooth analytic map: <= 0.5 % at points between the lines and flows."""
    m, fit = analytic
    speeds = np.unique(m.speed)
    s_mid = 0.5 * (speeds[:-1] + speeds[1:])
    s, q = [], []
    for sp in s_mid:
        qq = np.linspace(0.3, 0.85, 12) * 0.4 * sp / N_TOP
        s.append(np.full_like(qq, sp))
        q.append(qq)
    s, q = np.concatenate(s), np.concatenate(q)
    err = fit.predict_pressure_ratio(s, q) / analytic_pr(s, q) - 1.0
    assert np.max(np.abs(err)) <= 0.005
    assert not np.any(extrapolating(fit, s, q))
    eta_err = fit.predict_efficiency(s, q) - analytic_eff(s, q)
    assert np.max(np.abs(eta_err)) <= 0.01
    assert fit.converged


# ---- GT35V -------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gt35v():
    return read_map(GT35V)


@pytest.fixture(scope="module")
def fit_plain(gt35v):
    return MLS().fit(gt35v)


@pytest.fixture(scope="module")
def fit_physics(gt35v):
    return MLS().fit(gt35v, physics_weight=1.0)


def test_gt35v_in_map_accuracy(gt35v, fit_plain):
    """Thesis §2.4.1: about ±1 % inside the map (pressure ratio); efficiency within 1.5 points RMS."""
    err = fit_plain.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow) / gt35v.pressure_ratio - 1.0
    # measured 0.555 % and 0.705 points (tests/expected/compare_gt35v.json, in_map); bounds 1.2 x measured
    assert rms(err) <= 0.0067
    eta = fit_plain.predict_efficiency(gt35v.speed, gt35v.mass_flow)
    assert rms(eta - gt35v.efficiency) <= 0.0085
    assert fit_plain.converged
    assert not np.any(extrapolating(fit_plain, gt35v.speed, gt35v.mass_flow))


def test_gt35v_leave_one_speed_line_out(gt35v):
    """Every speed line predicted by a fit (trends and radii) that never saw it.

    Interior lines (interpolation in speed): the thesis' ±1 % ("able to predict flow curves between two
    measured turbo compressor speeds. The error is found to be around ±1%", seed 000 §2.4.1; 0.92 %
    measured). The end lines are extrapolations: the
    lowest within 1.5 % (the Canova trend below the map, half the correction carried), the top line by
    the similarity trend above the map (5.7 % measured: its steep choke lies at a lower flow than the
    lines below predict); all lines together 2.4 % measured (5.0 % with the frozen Canova trend)."""
    fam = MLS()
    errs, interior = [], []
    order = np.argsort(gt35v.line_speeds)
    for i in range(gt35v.n_lines):
        fit = fam.fit(gt35v.select(gt35v.line != i))
        ix = gt35v.line == i
        e = fit.predict_pressure_ratio(gt35v.speed[ix], gt35v.mass_flow[ix]) / gt35v.pressure_ratio[ix] - 1.0
        assert np.all(np.isfinite(e))
        errs.append(e)
        if i not in (order[0], order[-1]):
            interior.append(e)
        elif i == order[0]:
            assert rms(e) <= 0.015, rms(e)
        else:
            assert rms(e) <= 0.07, rms(e)
    all_rms, int_rms = rms(np.concatenate(errs)), rms(np.concatenate(interior))
    assert int_rms <= 0.01, int_rms
    assert all_rms <= 0.03, all_rms


def test_two_speed_lines_extrapolate_upward_without_wild_values():
    """A map of two speed lines fixes no quadratic speed dependence of the similarity trend: its speed
    degree is limited to 1 (:func:`jturbo.compressor.mls_trend.similarity_free`). NASA HECC vaneless
    baseline fitted on its two lowest lines: the two lines above (one and two spacings) within 1 % and
    2 % (0.85 % and 1.70 % measured; a free quadratic gave 622 % and 17000 %, pressure ratios up to
    2470 where 4.8 was measured)."""
    m = read_map(CANONICAL / "nasa_hecc_vaneless_baseline_metal_inlet_12mil.csv")
    order = np.argsort(m.line_speeds)
    fit = MLS().fit(m.select(np.isin(m.line, order[:2])))
    sim = np.asarray(fit.params["flow"]["trend"]["similarity"])
    assert np.all(sim[:, 2] == 0.0) and np.all(sim[:, 1] != 0.0)
    for j, tol in zip(order[2:], (0.01, 0.02)):
        ix = m.line == j
        e = fit.predict_pressure_ratio(m.speed[ix], m.mass_flow[ix]) / m.pressure_ratio[ix] - 1.0
        assert rms(e) <= tol, (j, rms(e))
    # the physics refit of a similarity trend keeps the rule (the default trend holds its similarity part)
    phys = MLS(trend="similarity").fit(m.select(np.isin(m.line, order[:2])), physics_weight=2.0)
    assert "physics" in phys.results
    assert np.all(np.asarray(phys.params["flow"]["trend"])[:, 2] == 0.0)


def test_similarity_speed_degree_follows_the_number_of_lines():
    from jturbo.compressor import mls_trend as T
    from jturbo.compressor.canova import Canova

    # the Canova trend is the Canova family's fit: the same step cap, margin and extrapolation range
    assert MLS.max_steps == Canova.max_steps

    assert T.similarity_free(1).tolist() == [[True, False, False]] * 3
    assert T.similarity_free(2).tolist() == [[True, True, False]] * 3
    assert np.all(T.similarity_free(3)) and np.all(T.similarity_free(12))


def test_default_trend_is_canova_on_the_map_and_similarity_above(gt35v, fit_plain):
    """Pi_T of the default trend: Canova (frozen) up to the top line, similarity from one line spacing above,
    C¹ in speed through the blend (automatic derivative = central difference, both band edges)."""
    fp, sc = fit_plain.params["flow"], fit_plain.scales
    top, a = float(fp["ref"][0]), float(fp["mband"][0])

    def trend(kind, s, q):
        c = fp["trend"] if kind == "canova_similarity" else fp["trend"][kind]
        return float(M.T.pressure_ratio(kind, c, sc, s, q, top, jnp.asarray(fp["mband"]), jnp.asarray(fp["end"])))

    canova_band = jnp.array([0.0, M.T.MACH_FREEZE])
    for s, q in [(20000.0, 0.03), (0.7 * top, 0.12), (top, 0.2)]:
        want = float(M.T.pressure_ratio("canova", fp["trend"]["canova"], sc, s, q, top, canova_band))
        assert trend("canova_similarity", s, q) == pytest.approx(want, rel=1e-12)
    for s, q in [((1.0 + a) * top, 0.2), (1.3 * top, 0.25)]:
        assert trend("canova_similarity", s, q) == pytest.approx(trend("similarity", s, q), rel=1e-12)
    g = jax.grad(lambda s: M.T.pressure_ratio("canova_similarity", fp["trend"], sc, s, 0.2, top,
                                              jnp.asarray(fp["mband"]), jnp.asarray(fp["end"])))
    h = 1.0
    for s0 in (top, (1.0 + 0.5 * a) * top, (1.0 + a) * top):
        fd = (trend("canova_similarity", s0 + h, 0.2) - trend("canova_similarity", s0 - h, 0.2)) / (2 * h)
        assert float(g(s0)) == pytest.approx(fd, rel=1e-4)
    # similarity trend: Pi_T = 1 at standstill, finite with finite gradients at zero speed and flow
    assert trend("similarity", 0.0, 0.0) == pytest.approx(1.0, abs=1e-15)
    gs = jax.grad(lambda s, q: M.T.pressure_ratio("similarity", fp["trend"]["similarity"], sc, s, q, top,
                                                  jnp.asarray(fp["mband"]), jnp.asarray(fp["end"])),
                  argnums=(0, 1))(0.0, 0.0)
    assert all(np.isfinite(float(x)) for x in gs)


def test_gt35v_physics_penalties(gt35v, fit_plain, fit_physics):
    """Spec 02 §2.8 items 1, 2, 4, 5, 6 on the 20 krpm-zero flow grid; in-map RMS grows <= 0.3 points."""
    rows = {r["check"]: r for r in sanity_scores(fit_physics, gt35v, speed_min=20000.0)}
    failed = [c for c in REQUIRED if not rows[c]["passed"]]
    assert not failed, [rows[c]["message"] for c in failed]
    e0 = fit_plain.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow) / gt35v.pressure_ratio - 1.0
    e1 = fit_physics.predict_pressure_ratio(gt35v.speed, gt35v.mass_flow) / gt35v.pressure_ratio - 1.0
    assert rms(e1) - rms(e0) <= 0.003
    assert "physics" in fit_physics.results
    # the refit converges (its similarity part has no weight on the penalty grid and is held)
    assert fit_physics.results["physics"].converged and fit_physics.converged


def test_physics_weight_zero_is_the_plain_fit(gt35v, fit_plain):
    again = MLS().fit(gt35v, physics_weight=0.0)
    for a, b in zip(jax.tree_util.tree_leaves(again.params), jax.tree_util.tree_leaves(fit_plain.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_finite_bounded_everywhere_and_trend_outside(gt35v, fit_physics):
    """A wide grid (zero speed and flow included): finite, efficiency in (0, 1), finite gradients; far
    outside the data the model is the trend exactly, and it says it is extrapolating."""
    fit = fit_physics
    top, qmax = float(np.max(gt35v.speed)), float(np.max(gt35v.mass_flow))
    S, Q = np.meshgrid(np.linspace(0.0, 1.5 * top, 41), np.linspace(0.0, 2.0 * qmax, 41))
    pr = fit.predict_pressure_ratio(S, Q)
    eta = fit.predict_efficiency(S, Q)
    assert np.all(np.isfinite(pr)) and np.all(np.isfinite(eta))
    assert np.all((eta > 0) & (eta < 1)) and np.all(pr > 0)
    # bounded on the §2.8 domain (speeds up to the top line); above it the head follows similarity (~U²)
    assert np.max(pr[S <= top]) <= 1.5 * float(np.max(gt35v.pressure_ratio))
    grad = jax.grad(lambda s, q: fit.family.pressure_ratio(fit.params, fit.scales, s, q), argnums=(0, 1))
    for s, q in [(0.0, 0.0), (20000.0, 0.0), (1.0e5, 0.2), (1.2 * top, 1.5 * qmax)]:
        assert all(np.isfinite(float(g)) for g in grad(s, q))
    s_low, q_low = np.full(5, 20000.0), np.linspace(0.0, 0.1, 5)
    fp = fit.params["flow"]
    trend = np.array([float(M.trend_pr(fit.family.trend, fp["trend"], fp, fit.scales, a, b))
                      for a, b in zip(s_low, q_low)])
    np.testing.assert_allclose(fit.predict_pressure_ratio(s_low, q_low), trend, rtol=1e-13)
    assert np.all(extrapolating(fit, s_low, q_low))
    # diagnostics: support size by hand (Wendland support: scaled distance < 1 in the clamped coordinates)
    fp = fit.params["flow"]
    s_q, q_q = np.array([0.0, 20000.0, gt35v.speed[10]]), np.array([0.0, 0.05, gt35v.mass_flow[10]])
    d = diagnostics(fit, s_q, q_q)
    r = np.exp(fp["log_r"])
    n = gt35v.n_points
    for k in range(3):
        u, v = (float(x) for x in K.coordinates(jnp.asarray(fp["ref"]), s_q[k], q_q[k]))
        v = float(K.clamp_flow(jnp.asarray(fp["vbounds"]), u, v))
        inside = ((fp["u"][:n] - u) / r[0]) ** 2 + ((fp["v"][:n] - v) / r[1]) ** 2 < 1.0
        assert int(d["n_support"][k]) == int(np.sum(inside))
    assert not bool(d["rank_deficient"][2]) and bool(d["extrapolating"][0]) and not bool(d["extrapolating"][2])


def test_bad_options_raise():
    with pytest.raises(FamilyError, match="weight"):
        MLS(weight="cubic")
    with pytest.raises(FamilyError, match="basis"):
        MLS(basis="cubic")
    with pytest.raises(FamilyError, match="trend"):
        MLS(trend="spline")
    with pytest.raises(FamilyError, match="physics_weight"):
        MLS(physics_weight=-1.0)
