"""jturbo.compressor.memo: which calls reuse a fit, and that a reused fit is the one a fresh fit gives.

A counting family (no JAX) makes every fit visible; the hybrid's reuse of real Canova and MLS fits is
tested in test_hybrid.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pytest

from jturbo.compressor import memo
from jturbo.family import NO_PENALTY, AbstractFamily, PhysicsPenalty
from jturbo.maps import CompressorMap, MapMeta

CALLS: list = []


@dataclass
class FakeFit:
    value: float
    notes: list = field(default_factory=list)


@dataclass(frozen=True)
class Counting(AbstractFamily):
    """fit = mean pressure ratio x scale (x (1 + penalty weight)); records every call."""

    name: ClassVar[str] = "counting_test"
    directions: ClassVar[tuple[str, ...]] = ("I", "II")
    scale: float = 1.0

    def fit_map(self, m, direction, penalty, **options):
        CALLS.append((self, direction, penalty, options))
        return FakeFit(float(np.mean(m.pressure_ratio)) * self.scale * (1.0 + penalty.weight), ["fitted"])

    def fit_procedure(self, m, direction="II", **options):
        return self.fit_map(m, direction, NO_PENALTY, **options)


@dataclass(frozen=True)
class NativeCounting(Counting):
    """A family with its own ``physics_weight`` option: its default penalty."""

    physics_weight: float = 0.5

    def default_penalty(self):
        return PhysicsPenalty(self.physics_weight)


def a_map(pr_last=2.0):
    speed = np.repeat([50000.0, 80000.0], 3)
    flow = np.tile([0.05, 0.08, 0.11], 2)
    pr = np.array([1.3, 1.25, 1.15, 1.9, 1.8, pr_last])
    return CompressorMap(speed, flow, pr, meta=MapMeta(kind="compressor", name="memo test map"))


@pytest.fixture(autouse=True)
def fresh():
    CALLS.clear()


def test_outside_a_scope_every_call_fits():
    memo.fit_once(Counting(), a_map())
    memo.fit_once(Counting(), a_map())
    assert len(CALLS) == 2


def test_equal_family_and_equal_map_content_fit_once():
    with memo.reuse_fits():
        f1 = memo.fit_once(Counting(), a_map())
        f2 = memo.fit_once(Counting(), a_map())  # other objects, same content
        assert len(CALLS) == 1
        assert f1.value == f2.value == pytest.approx(np.mean(a_map().pressure_ratio))
        f1.notes.append("added by a caller")
        assert memo.fit_once(Counting(), a_map()).notes == ["fitted"]  # each caller gets its own notes


def test_any_difference_fits_again():
    with memo.reuse_fits():
        memo.fit_once(Counting(), a_map())
        memo.fit_once(Counting(), a_map(pr_last=2.0000001))  # one value of the map
        memo.fit_once(Counting(scale=2.0), a_map())  # the family's options
        memo.fit_once(Counting(), a_map(), "I")  # the direction
        memo.fit_once(Counting(), a_map(), physics_weight=1.0)  # the penalties
        memo.fit_once(Counting(), a_map(), max_steps=5)  # any other option
        assert len(CALLS) == 6


def test_physics_weight_is_resolved_like_the_family_resolves_it():
    with memo.reuse_fits():
        memo.fit_once(Counting(), a_map())
        memo.fit_once(Counting(), a_map(), physics_weight=0.0)  # absent = 0 for a wrapped family
        memo.fit_once(Counting(), a_map(), physics_weight=None)
        assert len(CALLS) == 1
        memo.fit_once(NativeCounting(), a_map())
        memo.fit_once(NativeCounting(), a_map(), physics_weight=0.5)  # absent = its own weight
        assert len(CALLS) == 2
        memo.fit_once(NativeCounting(), a_map(), physics_weight=0.0)
        assert len(CALLS) == 3
        memo.fit_once(NativeCounting(), a_map(), penalty=PhysicsPenalty(0.5))  # the value form: same fit
        memo.fit_once(NativeCounting(), a_map(), penalty=0.0)
        assert len(CALLS) == 3


def test_scopes_nest_and_the_cache_goes_with_the_outermost():
    with memo.reuse_fits():
        memo.fit_once(Counting(), a_map())
        with memo.reuse_fits():
            memo.fit_once(Counting(), a_map())
        assert len(CALLS) == 1
    with memo.reuse_fits():
        memo.fit_once(Counting(), a_map())
    assert len(CALLS) == 2


def test_an_unhashable_option_fits_afresh_instead_of_failing():
    with memo.reuse_fits():
        memo.fit_once(Counting(), a_map(), weights=np.ones(6))
        memo.fit_once(Counting(), a_map(), weights=np.ones(6))
    assert len(CALLS) == 2
