"""Turbine families on the real maps: turbotools (fixed geometry) acceptance and the four NPSS turbine maps."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from testpaths import REPO
from turbine_data import NPSS_TURBINES, TURBOTOOLS

import jturbo
from jturbo.api import in_map_metrics
from jturbo.io import read_map
from jturbo.turbine import FamilyError, TurbineFit, family_names, get_family

sys.path.insert(0, str(REPO / "tests" / "compressor"))
import every_map  # noqa: E402  (the every-map rows, rule and results file)


@pytest.fixture(scope="module")
def jk_turbotools(turbotools):
    return get_family("jk_effective_area").fit(turbotools)


def test_registry_lists_the_five_families():
    assert family_names() == ["canova_turbine", "canova_turbine_staged", "jk_effective_area", "vgt_nozzle",
                              "mlp_turbine"]
    with pytest.raises(FamilyError, match="unknown turbine family"):
        get_family("no_such_family")


def test_turbotools_acceptance(turbotools, canova_turbotools, jk_turbotools):
    """Flow RMS <= 2 % for the orifice families, efficiency RMS <= 1.5 points for the U/C model (the VGT
    nozzle with its centrifugal option: tests/turbine/test_turbine_nozzles.py)."""
    for fit in (canova_turbotools, jk_turbotools):
        assert isinstance(fit, TurbineFit) and fit.converged, fit.notes
        err = fit.errors(turbotools)
        assert err["flow"]["rms_pct"] <= 2.0, (fit.family.name, err)
        assert err["efficiency"]["rms_pct"] <= 1.5, (fit.family.name, err)
    # the map states neither diameter nor reference: the fits say their scales are nominal
    assert set(canova_turbotools.nominal) == {"T_ref_K", "p_ref_Pa", "radius_m"}
    assert any("nominal scales" in n for n in canova_turbotools.notes)


def test_turbotools_through_the_api_and_the_rejected_vgt_use(turbotools, canova_turbotools):
    fit = jturbo.fit(TURBOTOOLS)  # default family for turbine maps, Model I
    assert fit.family.name == "canova_turbine" and fit.direction == "I"
    metrics = {mt["output"]: mt for mt in in_map_metrics(fit, turbotools)}
    assert metrics["mass_flow"]["rms_pct"] == pytest.approx(canova_turbotools.errors(turbotools)["flow"]["rms_pct"])
    with pytest.raises(FamilyError, match="Model I only"):
        get_family("canova_turbine").fit(turbotools, "II")


@pytest.mark.parametrize("path", NPSS_TURBINES, ids=lambda p: p.stem)
def test_npss_turbine_maps(path):
    """The NPSS axial turbines: finite predictions, nominal scales named, and the acceptance ceilings (choked
    axial turbines: the flow varies by < 10 % over the map; efficiency fits to ~0.5 points). The per-map
    ceilings of the results file: the next test."""
    for name in ("canova_turbine", "jk_effective_area"):
        fit, m = every_map.turbine_fits()[name][path.stem]
        assert fit.converged, fit.notes
        q = fit.predict_mass_flow(m.speed, m.expansion_ratio)
        e = fit.predict_efficiency(m.speed, m.expansion_ratio)
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(e))
        err = fit.errors(m)
        assert err["flow"]["rms_pct"] < 3.0 and err["efficiency"]["rms_pct"] < 1.0, (name, err)
        assert {"speed_rpm", "radius_m"} <= set(fit.nominal)


def test_every_canonical_turbine_map_with_every_fixed_geometry_family():
    """The 5 canonical turbine maps (the list asserted by name) with canova_turbine, canova_turbine_staged,
    jk_effective_area and mlp_turbine: convergence and in-map flow / efficiency RMS against
    tests/expected/every_map_compressor.json (ceiling 1.2 x measured, floor 0.05)."""
    names = every_map.turbine_map_names()
    bad = []
    for fam, rows in every_map.turbine_rows().items():
        assert list(rows) == names, fam
        bad += every_map.mismatches(fam, rows)
    assert not bad, "\n".join(bad)
