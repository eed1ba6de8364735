"""What the figures say must be right (issue 19):

- a speed line predicted at a speed between two measured lines is labelled "interpolated", not
  "extrapolated" (the lab's 60 %-of-top-speed line on a map whose lowest line is below it);
- the fitted efficiency islands are faded outside the measured map (full strength only inside it);
- the ``jturbo fit`` figure's legend has one entry per kind of artist, not one black entry per measured
  speed line;
- the all-families grid's axis labels do not overlap, however long they are.

Cheap: the lab's analytic ``Quadratic`` family on its synthetic map (speeds 60-140 krpm), and one cached
canova_staged fit of the bundled map (tests/fit_cache.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.contour import ContourSet  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import fit_cache as fc  # noqa: E402
from jturbo import plot as jplot  # noqa: E402
from jturbo.lab import figures as F  # noqa: E402
from jturbo.lab.compare import compare  # noqa: E402
from lab.lab_families import Quadratic, synthetic_map  # noqa: E402  (tests/ is on the path: conftest)

SPEEDS = (60000.0, 80000.0, 100000.0, 120000.0, 140000.0)


def _variant(i):
    """A Quadratic family under another name (the grid needs several families)."""
    body = {"name": f"quadratic_variant_{i}", "__annotations__": {"name": ClassVar[str]}}
    return dataclass(frozen=True)(type(f"QuadraticVariant{i}", (Quadratic,), body))()


@pytest.fixture(scope="module")
def comparison():
    m = synthetic_map(speeds=SPEEDS).replace(notes=(
        ("pressure_ratio", "stage total-to-total, measured at the volute exit flange after the diffuser"),
        ("flow_unit", "as given")))
    return compare(m, families=[_variant(i) for i in range(7)], protocols="in_map,drop_lowest", sanity=None)


def test_speed_lines_inside_the_measured_speed_range_are_interpolated(comparison):
    ax = Figure().add_subplot()
    handles = F.draw_family_map(ax, comparison, "quadratic_variant_0")
    labels = [h.get_label() for h in handles if "of top speed" in h.get_label()]
    # 10 % and 30 % of 140 krpm (14, 42 krpm) lie below the lowest measured line (60 krpm), 60 % (84) inside
    assert labels == ["extrapolated: 10% of top speed (14.0 krpm)", "extrapolated: 30% of top speed (42.0 krpm)",
                      "interpolated: 60% of top speed (84.0 krpm)"]


def test_speed_fraction_label_at_the_range_ends():
    m = synthetic_map(speeds=SPEEDS)
    assert F.speed_fraction_label(0.5, 60000.0, m).startswith("interpolated")  # the lowest line itself
    assert F.speed_fraction_label(1.0, 140000.0, m).startswith("interpolated")
    assert F.speed_fraction_label(0.4, 56000.0, m).startswith("extrapolated")


def test_fitted_islands_are_faded_outside_the_measured_map(comparison):
    ax = Figure().add_subplot()
    handles = F.draw_family_map(ax, comparison, "quadratic_variant_0")
    filled = [a for a in ax.get_children() if isinstance(a, ContourSet) and a.filled]
    strong = [a for a in filled if a.get_alpha() == pytest.approx(jplot.EFFICIENCY_ALPHA)]
    faded = [a for a in filled if a.get_alpha() < 0.5 * jplot.EFFICIENCY_ALPHA]
    assert len(strong) == 1 and len(faded) == 1
    clip = strong[0].get_clip_path()
    assert clip is not None and faded[0].get_clip_path() is None
    # the full-strength islands are clipped to the measured envelope
    path = clip.get_fully_transformed_path() if hasattr(clip, "get_fully_transformed_path") else clip
    env = jplot.measured_envelope(comparison.map)
    verts = ax.transData.inverted().transform(path.vertices)
    np.testing.assert_allclose(verts[: len(env) - 1], env[:-1], rtol=1e-9, atol=1e-12)
    assert any("faded outside the measured map" in h.get_label() for h in handles)


def _text_boxes(fig):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    texts = []
    for ax in fig.axes:
        if ax.get_visible():
            texts += [t for t in (ax.xaxis.label, ax.yaxis.label, ax.title) if t.get_text() and t.get_visible()]
    texts += [t for t in (getattr(fig, "_supxlabel", None), getattr(fig, "_supylabel", None), fig._suptitle)
              if t is not None and t.get_text()]
    return [(t.get_text(), t.get_window_extent(r)) for t in texts]


def test_all_families_grid_axis_labels_do_not_overlap(comparison):
    fig = F.families_grid_figure(comparison)
    boxes = _text_boxes(fig)
    labels = [t for t, _ in boxes]
    assert any("volute exit flange" in t.replace("\n", " ") for t in labels)  # the y label is shown
    assert any("mass flow" in t for t in labels)  # and the x label
    overlaps = [(a[0][:25], b[0][:25]) for i, a in enumerate(boxes) for b in boxes[i + 1:] if a[1].overlaps(b[1])]
    assert not overlaps
    w, h = fig.get_size_inches() * fig.dpi
    for text, bb in boxes:  # and every label lies inside the figure
        assert bb.x0 >= -1 and bb.y0 >= -1 and bb.x1 <= w + 1 and bb.y1 <= h + 1, text


def test_fit_figure_legend_has_one_entry_per_kind():
    from jturbo.cli.fit import fit_figure

    fit = fc.family_fit("canova_staged")
    m = fc.bundled_map("compressor")
    fig = fit_figure(fit, m)
    try:
        labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    measured = set(jplot._unique_speed_labels(list(m.line_speeds), m.meta.speed_unit))
    assert not measured & set(labels), labels  # no entry per measured speed line
    assert len(labels) == len(set(labels))
    assert "measured points" in labels and "canova_staged fit at the mapped speeds" in labels
    assert sum("(extrapolated)" in t for t in labels) == 2
