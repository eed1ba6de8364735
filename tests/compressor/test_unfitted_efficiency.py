"""Nothing unfitted is printed or drawn as fitted (issue 19): a family fitted to a map WITHOUT efficiency
data has no efficiency model — ``has_efficiency`` is False, ``predict_efficiency`` refuses, ``jturbo fit
--json`` gives ``null`` for every efficiency parameter and its std (it printed 0.0 +- 0.0 for zslm and
ellipse), the text report says "not fitted (the map has no efficiency)", and the lab's map figure draws
no "efficiency islands of the fitted model" (zslm and ellipse drew them from default parameters).

Every registered family is fitted once to the bundled map with its efficiency column removed
(tests/fit_cache.py); the data-driven ones are slower and marked ``slow``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import fit_cache as fc
from jturbo.api import in_map_metrics
from jturbo.cli.fit import format_report, result_object
from jturbo.compressor.base import FamilyError
from jturbo.lab.compare import FamilyRun, FoldFit

FAMILIES = fc.family_params()


def _leaves(tree):
    if isinstance(tree, dict):
        for v in tree.values():
            yield from _leaves(v)
    elif isinstance(tree, list):
        for v in tree:
            yield from _leaves(v)
    else:
        yield tree


@pytest.mark.parametrize("name", FAMILIES)
def test_no_efficiency_model_from_a_map_without_efficiency(name):
    fit = fc.family_fit(name, efficiency=False)
    m = fc.bundled_map(fc.kind_of_family(name), efficiency=False)
    assert fit.has_efficiency is False
    with pytest.raises(FamilyError, match="no efficiency"):
        fit.predict_efficiency(np.asarray(m.speed)[:2], np.asarray(m.mass_flow if m.kind == "compressor"
                                                                        else m.ratio)[:2])
    metrics = in_map_metrics(fit, m)
    assert [mt["output"] for mt in metrics] == ["pressure_ratio" if fit.direction == "II" else "mass_flow"]
    obj = result_object(fit, metrics)
    if "eff" in obj["params"]:
        values = list(_leaves(obj["params"]["eff"]))
        assert all(v is None for v in values), obj["params"]["eff"]
    if "eff" in obj["params"]["std"]:
        assert all(v is None for v in _leaves(obj["params"]["std"]["eff"]))
    assert any(v is not None for v in _leaves(obj["params"]["flow"]))  # the flow model is reported
    summary = fit.summary()  # the Python API's plain-data summary says the same
    assert summary["efficiency_fitted"] is False
    assert all(v is None for v in _leaves(summary["params"].get("eff", {})))
    text = format_report(fit, metrics, "map.csv")
    table = text.split("in-map errors")[0]
    assert "\neff." not in table.replace("eff.*", "")
    if "eff" in fit.params:
        assert "eff.*" in table and "not fitted (" in table
        why = ("the map has no efficiency" if fit.family.predicts_efficiency
               else "the family does not predict efficiency")
        assert why in table


@pytest.mark.parametrize("name", fc.family_params(fc.COMPRESSOR_FAMILIES))
def test_the_lab_map_figure_draws_no_fitted_islands_without_efficiency(name):
    """The lab's family figure (jturbo.lab.figures.draw_family_map) from the fit on the map without
    efficiency: no filled contours, no islands legend entry."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.contour import ContourSet
    from matplotlib.figure import Figure

    from jturbo.lab import figures as F

    fit = fc.family_fit(name, efficiency=False)
    m = fc.bundled_map("compressor", efficiency=False)
    run = FamilyRun(name=name, family=fit.family, direction=fit.direction,
                    folds={"in_map": [FoldFit(split=None, fit=fit)]})
    c = SimpleNamespace(map=m, runs={name: run}, curves={}, families=[name], failures=[])
    ax = Figure().add_subplot()
    handles = F.draw_family_map(ax, c, name)
    assert c.curves[name], "the fitted curves were computed"
    assert c.curves[name]["efficiency"] is None
    assert not [h for h in handles if "efficiency islands" in h.get_label()]
    assert not [a for a in ax.get_children() if isinstance(a, ContourSet)]
