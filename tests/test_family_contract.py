"""The family contract (jturbo.family), run on every registered family alike: a new family gets these checks
by registering.

Per family (compressor families on GT35V, turbine families on the TurboTools map, the cheap shared fits of
:mod:`fit_cache`; plus the docs' example family ``quadratic_baseline``, registered here with its one line):
the declared hooks are consistent, the fit is a fit of the family, predictions have the broadcast input
shape, nothing is NaN/inf on the lab's physics grid, the summary survives a JSON round trip unchanged and
holds exactly the fitted parameters. Contract-wide: the penalty value, the registry helper, the batched
refit (equal to one fit after the other) and the errors of a wrong penalty or direction.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pickle

import jax
import numpy as np
import pytest

import fit_cache
import jturbo
from jturbo.compressor import registry as compressor_registry
from jturbo.compressor.quadratic_baseline import REGISTRY_LINE, QuadraticBaseline
from jturbo.family import NO_PENALTY, AbstractFamily, FamilyError, FamilyFit, PhysicsPenalty, Registry
from jturbo.lab import judge
from jturbo.lab.protocols import plan
from jturbo.turbine import registry as turbine_registry

#: the user registry plus the example family's one line (docs/example_family.md)
COMPRESSORS = compressor_registry.REGISTRY.with_families(REGISTRY_LINE)
EXAMPLE = "quadratic_baseline"
FAMILIES = fit_cache.family_params(COMPRESSORS.family_names() + turbine_registry.family_names())


def registry_of(name: str) -> Registry:
    return COMPRESSORS if name in COMPRESSORS.family_names() else turbine_registry.REGISTRY


@functools.lru_cache(maxsize=None)
def fit_of(name: str):
    if name == EXAMPLE:
        return COMPRESSORS.get_family(name).fit(fit_cache.bundled_map("compressor"))
    return fit_cache.family_fit(name)


def _map_of(name: str):
    return fit_cache.bundled_map(registry_of(name).kind)


@pytest.mark.parametrize("name", FAMILIES)
def test_declared_hooks_are_consistent(name):
    reg = registry_of(name)
    fam = reg.get_family(name)
    assert isinstance(fam, AbstractFamily) and isinstance(fam, reg.base)
    assert fam.name == name and fam.kind == reg.kind
    assert fam.directions and set(fam.directions) <= {"I", "II"} and fam.default_direction in fam.directions
    assert fam.relative_cost > 0 and isinstance(fam.description, str) and fam.description
    fields = {f.name for f in dataclasses.fields(fam)}
    assert set(fam.lab_options) <= fields  # options the lab builds it with are its own options
    assert all(isinstance(f, AbstractFamily) for f in fam.member_families())
    named, _ = fam.fit_options()
    assert "penalty" not in named and "physics_weight" not in named  # the penalty is the contract's
    # a static recipe: hashable, equal to a fresh one, picklable (worker processes build it by name)
    assert hash(fam) == hash(reg.get_family(name)) and fam == reg.get_family(name)
    assert pickle.loads(pickle.dumps(fam)) == fam
    assert fam.resolve_penalty() == fam.default_penalty()


@pytest.mark.parametrize("name", FAMILIES)
def test_fit_and_prediction_shapes(name):
    fit = fit_of(name)
    fam = fit.family
    assert isinstance(fit, FamilyFit) and fam.name == name and fit.direction in fam.directions
    m = _map_of(name)
    speed = np.full((2, 3), float(np.median(m.speed)))
    if fam.kind == "compressor":
        flow = np.linspace(0.5, 0.9, 3) * float(np.median(m.mass_flow))
        if "II" in fam.directions:
            assert fit.predict_pressure_ratio(speed, flow).shape == (2, 3)
        if "I" in fam.directions:
            ratio = np.linspace(1.1, 1.3, 3)
            assert fit.predict_mass_flow(speed[0], ratio).shape == (3,)
        lo, hi = fit.flow_limits(speed[0])
        assert lo.shape == hi.shape == (3,)
        if fit.has_efficiency:
            assert fit.predict_efficiency(speed, flow).shape == (2, 3)
    else:
        ratio = np.linspace(1.2, 2.0, 3)
        assert fit.predict_mass_flow(speed, ratio).shape == (2, 3)
        if fit.has_efficiency:
            assert fit.predict_efficiency(speed, ratio).shape == (2, 3)
    if not fit.has_efficiency:
        with pytest.raises(FamilyError, match="no efficiency model"):
            fit.predict_efficiency(speed, speed)


@pytest.mark.parametrize("name", FAMILIES)
def test_no_nan_on_the_physics_grid(name):
    fit = fit_of(name)
    m = _map_of(name)
    grid = plan(m, "physics").grid
    values = judge.compressor_grid(fit, grid) if m.kind == "compressor" else judge.turbine_grid(fit, grid)
    bad, total = judge.grid_nonfinite(values)
    assert total > 100 and bad == 0


@pytest.mark.parametrize("name", FAMILIES)
def test_summary_json_round_trip(name):
    fit = fit_of(name)
    s = fit.summary()
    text = json.dumps(s, sort_keys=True)
    assert json.dumps(json.loads(text), sort_keys=True) == text
    assert s["family"] == name and s["direction"] == fit.direction and s["converged"] == fit.converged
    # the summary holds exactly the fitted parameters (efficiency ones as None when not fitted)
    got = jax.tree_util.tree_leaves(s["params"]["flow"])
    want = [float(v) for a in jax.tree_util.tree_leaves(fit.params["flow"]) for v in np.ravel(a)]
    assert np.array_equal(np.asarray(got, float), np.asarray(want, float), equal_nan=True)
    if not fit.has_efficiency:
        assert all(v is None for v in jax.tree_util.tree_leaves(s["params"]["eff"], is_leaf=lambda x: x is None))


def test_example_family_is_one_module_and_one_registry_line():
    assert EXAMPLE not in compressor_registry.family_names()  # not in the user registry
    assert COMPRESSORS.family_names() == compressor_registry.family_names() + [EXAMPLE]
    assert COMPRESSORS.family_class(EXAMPLE) is QuadraticBaseline
    # and it fits GT35V like a baseline should: a few % in map, far worse than the grey boxes' ~2 %
    fit = fit_of(EXAMPLE)
    assert fit.converged
    m = fit_cache.bundled_map("compressor")
    rms = np.sqrt(np.mean((fit.predict_pressure_ratio(m.speed, m.mass_flow) / m.pressure_ratio - 1.0) ** 2))
    assert 0.005 < rms < 0.15


def test_batched_refit_equals_one_fit_after_the_other():
    fam = QuadraticBaseline()
    m = fit_cache.bundled_map("compressor")
    lines = np.asarray(m.line)
    masks = [lines != k for k in np.unique(lines)[:2]] + [np.ones(m.n_points, bool)]
    batch = fam.fit_masked_batch([(m, mask) for mask in masks], "II")
    for mask, b in zip(masks, batch):
        one = fam.fit(m.select(mask))
        for x, y in zip(jax.tree_util.tree_leaves(b.params), jax.tree_util.tree_leaves(one.params)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-7, atol=1e-10)


def test_a_family_without_batched_refit_refuses_it():
    fam = compressor_registry.get_family("canova")
    assert not fam.batched_refit
    with pytest.raises(FamilyError, match="no batched refit"):
        fam.fit_masked_batch([], "II")


def test_penalty_value():
    assert PhysicsPenalty.of(None) is None and PhysicsPenalty.of(3) == PhysicsPenalty(weight=3.0)
    assert PhysicsPenalty(2.0).active and not NO_PENALTY.active
    for bad in (-1.0, float("nan"), float("inf"), "x"):
        with pytest.raises(FamilyError, match="physics_weight must be"):
            PhysicsPenalty(bad)
    fam = compressor_registry.get_family("canova")
    assert fam.resolve_penalty(physics_weight=2.0) == fam.resolve_penalty(PhysicsPenalty(2.0)) == PhysicsPenalty(2.0)
    with pytest.raises(FamilyError, match="not both"):
        fam.resolve_penalty(PhysicsPenalty(1.0), physics_weight=1.0)
    mls = compressor_registry.get_family("mls", physics_weight=2.5)
    assert mls.resolve_penalty() == PhysicsPenalty(2.5) and mls.resolve_penalty(0.0) == NO_PENALTY


def test_penalty_errors_come_before_the_work():
    """A turbine family and a Model-I-only family refuse an active penalty at once (no fit is made)."""
    calls = []

    @dataclasses.dataclass(frozen=True)
    class Counting(QuadraticBaseline):
        directions = ("I",)
        default_direction = "I"

        def fit_procedure(self, m, direction="I", **options):
            calls.append(direction)
            raise AssertionError("must not be reached")

    with pytest.raises(FamilyError, match="no Model II"):
        Counting().fit(fit_cache.bundled_map("compressor"), penalty=PhysicsPenalty(1.0))
    with pytest.raises(FamilyError, match="no physics penalties"):
        turbine_registry.get_family("canova_turbine").fit(fit_cache.bundled_map("turbine"), physics_weight=1.0)
    assert calls == []


def test_registry_helper_errors_and_instances():
    with pytest.raises(FamilyError, match="unknown compressor family 'nope'; known: canova"):
        compressor_registry.get_family("nope")
    with pytest.raises(FamilyError, match="unknown turbine family"):
        turbine_registry.get_family("canova")
    fam = QuadraticBaseline()
    assert compressor_registry.get_family(fam) is fam  # an instance of the kind is used as it is


def test_api_fit_maps_physics_weight_onto_the_penalty():
    m = fit_cache.bundled_map("compressor")
    a = jturbo.fit(m, family=QuadraticBaseline(), physics_weight=2.0, max_steps=20)
    b = QuadraticBaseline().fit(m, penalty=PhysicsPenalty(weight=2.0), max_steps=20)
    assert any("physics_weight = 2" in n for n in a.notes)
    for x, y in zip(jax.tree_util.tree_leaves(a.params), jax.tree_util.tree_leaves(b.params)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


LAYERED_PACKAGES = ("jturbo.compressor", "jturbo.turbine", "jturbo.lab", "jturbo.fitting")


def _cycles_inside(graph, package: str) -> list[list[str]]:
    """Strongly connected components (size > 1) of the imports between the modules of ``package``, every
    import counted (function-local ones too: none may dodge a cycle)."""
    mods = sorted(m for m in graph.modules if m == package or m.startswith(package + "."))
    inside = set(mods)
    adj = {m: sorted(set(graph.find_modules_directly_imported_by(m)) & inside) for m in mods}
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in adj[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for m in mods:
        if m not in index:
            visit(m)
    return out


def test_no_import_cycles_inside_the_model_fitting_and_lab_layers():
    """Issue 28: compressor.base <-> physics, canova <-> canova_staged, mlp <-> mlp_polish / mlp_search,
    turbine canova <-> canova_staged and lab.compare <-> lab.parallel were cycles hidden by function-local
    imports; none is left (the import-linter contract ``acyclic_siblings`` checks the same in make test)."""
    grimp = pytest.importorskip("grimp")
    graph = grimp.build_graph("jturbo")
    assert {p: _cycles_inside(graph, p) for p in LAYERED_PACKAGES} == {p: [] for p in LAYERED_PACKAGES}
    # the families no longer reach up into the lab, the API or the CLI, nor the turbines into the compressors
    for package, above in (("jturbo.compressor", ("jturbo.lab", "jturbo.api", "jturbo.cli", "jturbo.turbine")),
                           ("jturbo.turbine", ("jturbo.api", "jturbo.cli", "jturbo.compressor"))):
        chains = [(a, b) for a in graph.modules if a.startswith(package + ".")
                  for b in graph.find_modules_directly_imported_by(a) if b.startswith(above)]
        assert chains == []


# ---- the solver options object reaches every family's fit (issue 28 item 3) -------------------------------
@pytest.mark.parametrize("name", FAMILIES)
def test_every_family_takes_the_solver_options_object(name):
    """``fit(m, solver=SolverOptions(...))``: a family that forwards solver options gets the set fields as
    its keyword options; one that does not refuses them by name, before any work."""
    from jturbo.fitting import SolverOptions

    fam = registry_of(name).get_family(name)
    named, var_kw = fam.fit_options()
    opts = SolverOptions(rtol=1e-9, max_steps=7)
    if var_kw or {"rtol", "max_steps"} <= set(named):
        assert fam.merge_solver_options(opts, {"x": 1}) == {"x": 1, "rtol": 1e-9, "max_steps": 7}
        with pytest.raises(FamilyError, match="max_steps given both"):
            fam.merge_solver_options(opts, {"max_steps": 3})
    else:
        with pytest.raises(FamilyError, match=f"{name}: its fit takes no solver options"):
            fam.fit(_map_of(name), solver=opts)
    with pytest.raises(FamilyError, match="must be a jturbo.fitting.SolverOptions"):
        fam.fit(_map_of(name), solver={"rtol": 1e-9})


def test_solver_options_object_equals_the_keywords_in_a_real_fit():
    from jturbo.fitting import SolverOptions

    m = fit_cache.bundled_map("compressor")
    a = QuadraticBaseline().fit(m, solver=SolverOptions(max_steps=20, rtol=1e-12))
    b = QuadraticBaseline().fit(m, max_steps=20, rtol=1e-12)
    c = jturbo.fit(m, family=QuadraticBaseline(), solver=SolverOptions(max_steps=20, rtol=1e-12))
    for x, y, z in zip(*(jax.tree_util.tree_leaves(f.params) for f in (a, b, c))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        np.testing.assert_array_equal(np.asarray(x), np.asarray(z))
    assert a.results["flow"].n_steps <= 20
