"""jturbo.fit (jturbo.api): maps or paths, family options vs fit options, errors."""

from __future__ import annotations

import pytest

import jturbo
from jturbo.api import family_for, in_map_metrics, load_map
from jturbo.compressor import FamilyError
from jturbo.errors import JturboError
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"


def test_fit_accepts_a_path_and_is_exported():
    assert jturbo.fit is jturbo.api.fit
    fit = jturbo.fit(str(GT35V), family="jensen_kristensen")
    assert fit.family.name == "jensen_kristensen" and fit.direction == "II" and fit.converged
    assert fit.map_name == load_map(GT35V).meta.name
    outs = [mt["output"] for mt in in_map_metrics(fit, GT35V)]
    assert outs == ["pressure_ratio", "efficiency"]


def test_family_options_and_fit_options_are_split():
    fam, rest = family_for("compressor", "canova_staged", {"smooth": "none", "max_steps": 50, "rtol": 1e-9})
    assert fam.smooth == "none" and fam.max_steps == 50 and rest == {"rtol": 1e-9}
    fam, rest = family_for("compressor", "canova", {})
    assert fam.name == "canova" and rest == {}


def test_bad_inputs_are_clear_errors():
    with pytest.raises(JturboError, match="expected a CompressorMap/TurbineMap or a path"):
        jturbo.fit(42)
    with pytest.raises(FamilyError, match="unknown compressor family 'nope'"):
        jturbo.fit(GT35V, family="nope")
    with pytest.raises(JturboError, match="no model families for widget maps"):
        from jturbo.api import registry_for

        registry_for("widget")
