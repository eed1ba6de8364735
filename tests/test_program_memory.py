"""jturbo.program_memory: the mappings compiled programs hold are counted and released before the limit."""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jturbo import program_memory

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc/self/maps is Linux's")


def _compile_programs(n: int):
    """n distinct jitted gradient programs, compiled and run; returns (functions, their values)."""
    fns = [jax.jit(jax.grad(lambda x, k=k: jnp.sum(jnp.sin(k * x) * jnp.tanh(x @ x.T)))) for k in range(1, n + 1)]
    x = jnp.linspace(0.1, 1.0, 16).reshape(4, 4)
    return fns, [np.asarray(f(x)) for f in fns], x


@linux
def test_counts_and_limit_are_read():
    count, limit = program_memory.map_count(), program_memory.map_limit()
    assert isinstance(count, int) and count > 0
    assert isinstance(limit, int) and limit > count


@linux
def test_compiled_programs_hold_mappings_and_a_release_frees_them(monkeypatch):
    monkeypatch.setattr(program_memory, "_residual", None)  # no earlier release of this process counts
    before = program_memory.map_count()
    fns, values, x = _compile_programs(6)
    held = program_memory.map_count()
    assert held > before + 6  # several mappings per compiled program
    assert program_memory.release_if_near_limit(fraction=0.0)
    assert program_memory.map_count() < held - 6
    # the jitted functions still work, recompiled, with the same results
    for f, v in zip(fns, values):
        np.testing.assert_array_equal(np.asarray(f(x)), v)


def test_nothing_is_released_below_the_fraction(monkeypatch):
    monkeypatch.setattr(program_memory, "_residual", None)
    monkeypatch.setattr(program_memory, "map_count", lambda: 100)
    monkeypatch.setattr(program_memory, "map_limit", lambda: 1000)
    cleared = []
    monkeypatch.setattr(jax, "clear_caches", lambda: cleared.append(1))
    assert not program_memory.release_if_near_limit(0.5)
    assert not cleared
    monkeypatch.setattr(program_memory, "map_count", lambda: 600)
    assert program_memory.release_if_near_limit(0.5)
    assert cleared == [1]


def test_a_high_residual_is_not_released_again_before_the_headroom_is_used(monkeypatch):
    """A process whose release leaves more than ``fraction`` of the limit mapped (buffers, libraries) releases
    again only once HEADROOM of the limit more is mapped, and always beyond ALWAYS of the limit: it does
    not drop and recompile its programs at every call."""
    limit, counts, cleared = 1000, iter([700, 620, 650, 719, 721, 650, 851]), []
    state = {"now": 0}

    def count():
        return state["now"]

    monkeypatch.setattr(program_memory, "_residual", None)
    monkeypatch.setattr(program_memory, "map_count", count)
    monkeypatch.setattr(program_memory, "map_limit", lambda: limit)
    monkeypatch.setattr(jax, "clear_caches", lambda: (cleared.append(state["now"]), state.update(now=620)))
    got = []
    for c in counts:
        state["now"] = c
        got.append(program_memory.release_if_near_limit(0.5))
    # 700 > 500: released, leaving 620; 620, 650, 719 <= 620 + 100: kept; 721: released (residual 620 again);
    # 650: kept; 851 > ALWAYS x limit = 850 although 851 > 720 too: released
    assert got == [True, False, False, False, True, False, True]
    assert cleared == [700, 721, 851]
    assert program_memory.ALWAYS * limit == 850 and program_memory.HEADROOM * limit == 100


def test_unknown_counts_release_nothing(monkeypatch):
    """Off Linux (no /proc) nothing is known and nothing is released."""
    monkeypatch.setattr(program_memory, "MAPS_FILE", "/nonexistent/maps")
    monkeypatch.setattr(program_memory, "LIMIT_FILE", "/nonexistent/max_map_count")
    assert program_memory.map_count() is None and program_memory.map_limit() is None
    assert not program_memory.release_if_near_limit(0.0)


def test_the_fit_entry_points_check_the_limit(monkeypatch):
    """jturbo.fit, each family of a lab comparison and each pool shard call the check first."""
    import jturbo.api
    import jturbo.fitting.shards
    import jturbo.lab.comparison

    for module in (jturbo.api, jturbo.fitting.shards, jturbo.lab.comparison):
        assert module.release_if_near_limit is program_memory.release_if_near_limit
    calls = []
    monkeypatch.setattr(jturbo.api, "release_if_near_limit", lambda *a: calls.append(a))
    with pytest.raises(Exception):
        jturbo.api.fit("/nonexistent/map.csv")
    assert calls == [()]
