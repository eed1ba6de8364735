"""Regression guard of issue 28: every registered family keeps its fitted parameters and in-map metrics.

The expected numbers were recorded on the code before the family-contract refactor (c4e8ede) by
``python tests/regression/record_family_numbers.py`` (and ``... --compare`` for the ``jturbo compare`` run;
see :mod:`family_numbers` for what is fitted).
Deterministic fits must agree to 1e-9 relative; the MLP families' multistart (fixed seed) must give the same
winner, which the same tolerance on their parameters checks.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import family_numbers
import fit_cache

EXPECTED = json.loads((Path(__file__).resolve().parent / "expected_family_numbers.json").read_text())
RTOL = 1e-9
#: absolute floor for parameters that are (close to) zero: far below any fitted parameter's meaning
ATOL = 1e-13


def _close(a, b, where: str, bad: list):
    if isinstance(a, dict):
        if set(a) != set(b):
            bad.append(f"{where}: keys {sorted(a)} != {sorted(b)}")
            return
        for k in a:
            _close(a[k], b[k], f"{where}.{k}", bad)
    elif isinstance(a, list):
        if not isinstance(b, list) or len(a) != len(b):
            bad.append(f"{where}: length {len(a)} != {len(b) if isinstance(b, list) else b!r}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]", bad)
    elif a is None or isinstance(a, (bool, str)):
        if a != b:
            bad.append(f"{where}: {a!r} != {b!r}")
    elif not math.isclose(float(a), float(b), rel_tol=RTOL, abs_tol=ATOL):
        bad.append(f"{where}: expected {a!r}, got {b!r}")


def test_recorded_cases_are_the_registered_families():
    """A family registered later must be recorded too (re-run the record script for its name)."""
    assert sorted(EXPECTED) == sorted(family_numbers.case_names())


def _params(names):
    return [pytest.param(n, marks=pytest.mark.slow) if n.split("+")[0] in fit_cache.DATA_DRIVEN else n
            for n in names]


@pytest.mark.parametrize("case", _params(family_numbers.case_names()))
def test_family_numbers_unchanged(case):
    got = json.loads(json.dumps(family_numbers.numbers(case)))
    bad: list[str] = []
    _close(EXPECTED[case], got, case, bad)
    assert not bad, f"{len(bad)} numbers changed:\n" + "\n".join(bad[:20])


def test_the_comparison_detects_a_change():
    """The check itself: a parameter off by 1e-8 relative is reported, one off by 1e-11 is not."""
    ref = {"params": {"flow": [1.0, -2.5e-3], "eff": None}}
    bad: list[str] = []
    _close(ref, {"params": {"flow": [1.0 + 1e-8, -2.5e-3], "eff": None}}, "x", bad)
    assert bad == ["x.params.flow[0]: expected 1.0, got 1.00000001"]
    bad = []
    _close(ref, {"params": {"flow": [1.0 + 1e-11, -2.5e-3 * (1 + 1e-11)], "eff": None}}, "x", bad)
    assert bad == []


@pytest.mark.slow
def test_compare_numbers_unchanged():
    """The ``jturbo compare`` metrics, sanity rows and ranking of the grey boxes on GT35V (issue 28:
    recorded on the old code by ``record_family_numbers.py --compare``)."""
    expected = json.loads((Path(__file__).resolve().parent / "expected_compare_numbers.json").read_text())
    got = json.loads(json.dumps(family_numbers.compare_numbers()))
    bad: list[str] = []
    _close(expected, got, "compare", bad)
    assert not bad, f"{len(bad)} numbers changed:\n" + "\n".join(bad[:20])
