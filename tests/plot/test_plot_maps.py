"""Map plots (issue 2, deliverable 6): every canonical map plots; islands stay inside the measured map;
building blocks for fitted/extrapolated curves; atomic figure saving."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before pyplot: files only, never a window

import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.contour import ContourSet  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402

from jturbo.errors import JturboError  # noqa: E402
from jturbo.io import read_map  # noqa: E402
from jturbo.maps import CompressorMap, MapMeta, TurbineMap  # noqa: E402
from jturbo.plot import (  # noqa: E402
    axis_label,
    efficiency_grid,
    label_speed_lines,
    measured_envelope,
    plot_compressor_map,
    plot_map,
    plot_speed_lines,
    plot_turbine_map,
    save_figure,
    shade_extrapolated_region,
    speed_label,
)

from testpaths import CANONICAL, CANONICAL_MAPS  # noqa: E402

MIN_PNG_BYTES = 20_000
MIN_CHROMATIC_COLOURS = 40
DPI = 80  # small images keep the test fast; still well above MIN_PNG_BYTES


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _expected_labels(m) -> list[str]:
    """The default label of every speed line (what a reader of the figure sees)."""
    unit = m.meta.speed_unit
    labels = [speed_label(s, unit) for s in m.line_speeds]
    if m.kind == "turbine" and m.vane_position is not None and len(m.vane_positions) > 1:
        labels = [f"{t}, vane {v:.2f}" for t, v in zip(labels, m.line_vanes)]
    assert len(set(labels)) == len(labels), "test maps have distinct default speed labels"
    return labels


def _labelled_lines(ax) -> list[str]:
    return [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def _chromatic_colours(png) -> int:
    img = (mpimg.imread(png)[..., :3] * 255).round().astype(np.int32)
    rgb = img.reshape(-1, 3)
    chroma = rgb.max(axis=1) - rgb.min(axis=1)
    coloured = rgb[chroma > 24]
    return int(np.unique(coloured[:, 0] << 16 | coloured[:, 1] << 8 | coloured[:, 2]).size)


def _outside_distance(m, verts: np.ndarray) -> float:
    """Largest distance (in map-normalised units) of ``verts`` outside the measured envelope."""
    env = measured_envelope(m)
    scale = np.array([np.ptp(m.flow), np.ptp(m.ratio)])
    env_n, v_n = env / scale, verts / scale
    outside = ~MplPath(env_n).contains_points(v_n)
    if not outside.any():
        return 0.0
    a, b = env_n[:-1], env_n[1:]
    keep = np.any(a != b, axis=1)  # drop zero-length segments (a line end shared by two boundary parts)
    a, b = a[keep], b[keep]
    worst = 0.0
    for p in v_n[outside]:
        t = np.clip(np.einsum("ij,ij->i", p - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
        worst = max(worst, float(np.min(np.linalg.norm(a + t[:, None] * (b - a) - p, axis=1))))
    return worst


# ------------------------------------------------------------------------------------------------
# every canonical map
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", CANONICAL_MAPS, ids=lambda p: p.stem)
def test_every_canonical_map_plots(path, tmp_path):
    m = read_map(path)
    if m.kind == "compressor":
        fig, ax = plt.subplots(figsize=(8, 6), layout="constrained")
        assert plot_map(m, ax) is ax
        axes = (ax,)
        ax_lines = ax
    else:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.8), layout="constrained")
        got = plot_map(m, (a1, a2))
        assert got[0] is a1 and got[1] is a2
        axes = (a1, a2)
        ax_lines = a1
    png = save_figure(fig, tmp_path / f"{path.stem}.png", dpi=DPI)
    assert png.stat().st_size > MIN_PNG_BYTES
    assert _chromatic_colours(png) > MIN_CHROMATIC_COLOURS

    # one labelled line per speed line, each with its speed
    expected = _expected_labels(m)
    labelled = _labelled_lines(ax_lines)
    for text in expected:
        assert labelled.count(text) == 1, (text, labelled)
    speed_lines = [ln for ln in ax_lines.get_lines() if hasattr(ln, "speed")]
    assert len(speed_lines) == m.n_lines
    np.testing.assert_allclose(sorted(ln.speed for ln in speed_lines), sorted(m.line_speeds))

    # axis labels carry units; "as given" units say so
    xlabel = axes[0].get_xlabel() if m.kind == "compressor" else axes[0].get_ylabel()
    assert "[" in xlabel and "]" in xlabel
    if "as_given" in m.meta.flow_column or "as given" in (m.meta.note("flow_unit") or ""):
        assert "as given" in xlabel
    assert axes[0].get_title() or fig.get_suptitle()

    if m.kind == "compressor":
        contours = [c for c in ax.collections if isinstance(c, ContourSet)]
        if m.has_efficiency:
            assert len(contours) == 2  # filled islands + labelled lines
            assert all(len(c.levels) >= 3 for c in contours)
            assert ax.texts, "contour levels are labelled"
            for c in contours:  # the islands never leak outside the measured map
                verts = np.vstack([p.vertices for p in c.get_paths() if len(p.vertices)])
                assert _outside_distance(m, verts) < 1e-7
        else:
            assert contours == []


def test_default_axes_are_created_and_titled():
    m = read_map(CANONICAL / "gt35v_compressor.csv")
    ax = plot_map(m)
    assert ax.figure is not None and ax.get_title().startswith("automotive VGT-turbo compressor")
    assert ax.get_xlabel() == "corrected mass flow [kg/s]"
    assert ax.get_ylabel() == "pressure ratio p02/p01, total-to-total [-]"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("surge line") for t in legend) and any(t.startswith("choke") for t in legend)
    # speed written at the choke end of every line
    texts = {t.get_text() for t in ax.texts}
    assert {"50.4 krpm", "133.1 krpm"} <= texts

    t = read_map(CANONICAL / "turbotools_fixed_turbine.csv")
    ax_f, ax_e = plot_map(t)
    assert ax_f.figure is ax_e.figure
    assert ax_f.get_ylabel() == "mass flow [units as given]"
    assert ax_e.get_ylabel() == "efficiency [-]"
    assert ax_f.get_xlabel() == "expansion ratio p_in/p_out [-]"


def test_surge_and_choke_ends(tmp_path):
    m = read_map(CANONICAL / "gt35v_compressor.csv")
    ax = plot_compressor_map(m, plt.subplots()[1], efficiency_contours=False)
    by_label = {ln.get_label(): ln for ln in ax.get_lines()}
    surge = next(v for k, v in by_label.items() if k.startswith("surge"))
    choke = next(v for k, v in by_label.items() if k.startswith("choke"))
    assert surge.get_linestyle() == "--"
    flow, ratio = np.asarray(m.flow), np.asarray(m.ratio)
    for i in range(m.n_lines):  # ordinary lines: lowest- and highest-flow points
        idx = np.flatnonzero(m.line == i)
        lo, hi = idx[np.argmin(flow[idx])], idx[np.argmax(flow[idx])]
        assert (surge.get_xdata()[i], surge.get_ydata()[i]) == (flow[lo], ratio[lo])
        assert (choke.get_xdata()[i], choke.get_ydata()[i]) == (flow[hi], ratio[hi])


def test_vertical_choke_segment_is_walked_downwards():
    # a measured line whose flow wobbles where it drops vertically at choke: plain flow order zig-zags
    q = np.array([1.0, 1.5, 1.9, 2.0, 2.01, 1.995, 2.005, 1.99])
    r = np.array([3.0, 2.95, 2.6, 2.3, 2.0, 1.7, 1.4, 1.1])
    sp = np.r_[np.full(8, 1e5), np.full(8, 1.2e5)]
    m = CompressorMap(speed=sp, mass_flow=np.r_[q, 1.2 * q], pressure_ratio=np.r_[r, 1.3 * r],
                      meta=MapMeta(kind="compressor", name="wobbly choke"))
    ax = plot_compressor_map(m, plt.subplots()[1])
    line = next(ln for ln in ax.get_lines() if ln.get_label() == "100.0 krpm")
    np.testing.assert_array_equal(line.get_ydata(), r)  # in order along the curve, no zig-zag
    choke = next(ln for ln in ax.get_lines() if ln.get_label().startswith("choke"))
    assert (choke.get_xdata()[0], choke.get_ydata()[0]) == (1.99, 1.1)  # the end of the line


# ------------------------------------------------------------------------------------------------
# efficiency islands: independent truth on a synthetic map
# ------------------------------------------------------------------------------------------------
def _linear_map():
    """Straight speed lines whose ends move linearly with speed, efficiency linear in (flow, ratio):
    the grid interpolation (linear along lines, PCHIP across) must reproduce it exactly."""
    speeds = np.array([50e3, 70e3, 100e3, 120e3])
    s = np.array([0.0, 0.1, 0.35, 0.6, 0.8, 1.0])
    rows = []
    for n in speeds:
        x = n / 1e5
        qs, qc, rs, rc = 0.4 * x, 1.0 * x, 1 + 2 * x, 1 + x
        q, r = qs + s * (qc - qs), rs + s * (rc - rs)
        rows += [(n, qi, ri, 0.5 + 0.2 * qi - 0.05 * ri) for qi, ri in zip(q, r)]
    a = np.array(rows)
    return CompressorMap(speed=a[:, 0], mass_flow=a[:, 1], pressure_ratio=a[:, 2], efficiency=a[:, 3],
                         meta=MapMeta(kind="compressor", name="linear synthetic map"))


def test_efficiency_grid_reproduces_a_linear_field():
    m = _linear_map()
    Q, R, E = efficiency_grid(m, n_s=41, n_between=10)
    assert Q.shape == R.shape == E.shape and Q.shape[0] == 31 and not np.ma.is_masked(E)
    np.testing.assert_allclose(E, 0.5 + 0.2 * Q - 0.05 * R, atol=1e-12)
    # grid rows between lines are at the linearly interpolated speed: check the ends of the lines
    speeds = np.array([50e3, 70e3, 100e3, 120e3])
    j = np.arange(Q.shape[0])
    k = np.minimum(j // 10, 2)
    x = (speeds[k] + (j - 10 * k) / 10 * (speeds[k + 1] - speeds[k])) / 1e5
    np.testing.assert_allclose(Q[:, 0], 0.4 * x, atol=1e-12)
    np.testing.assert_allclose(R[:, -1], 1 + x, atol=1e-12)


def test_efficiency_grid_masks_padding_and_refuses_without_efficiency():
    m = _linear_map()
    eff = np.asarray(m.efficiency).copy()
    first = np.flatnonzero(m.line == 0)
    # NPSS-style padding: efficiency 0 at the choke end of the lowest line, where ratio <= 1
    ratio = np.asarray(m.ratio).copy()
    ratio[first[-1]] = 0.98
    eff[first[-1]] = 0.0
    padded = m.replace(efficiency=eff, pressure_ratio=ratio)
    Q, R, E = efficiency_grid(padded)
    assert np.ma.is_masked(E) and E[0].mask[-1] and not E[0].mask[0]
    assert float(E.min()) > 0.3  # the padding zero never enters the islands
    with pytest.raises(JturboError, match="no efficiency"):
        efficiency_grid(m.replace(efficiency=None))
    with pytest.raises(TypeError, match="CompressorMap"):
        efficiency_grid(read_map(CANONICAL / "npss_hbtf_hpt_turbine.csv"))


# ------------------------------------------------------------------------------------------------
# building blocks
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed, unit, text", [
    (50415.7143, "rpm", "50.4 krpm"), (133135.5, "rpm", "133.1 krpm"), (850.0, "rpm", "850 rpm"),
    (0.75, "rel", "N=0.75"), (1.0, "rel", "N=1.00"), (0.752265811, "rel", "N=0.752"),
    (0.925, "rel", "N=0.925"), (60.0, "pct", "60 %"), (92.5, "pct", "92.5 %"), (3.14159, "as_given", "N=3.142"),
])
def test_speed_label(speed, unit, text):
    assert speed_label(speed, unit) == text


def test_speed_label_rejects_bad_input():
    with pytest.raises(ValueError, match="unknown speed unit"):
        speed_label(1.0, "rad/s")
    with pytest.raises(ValueError, match="not finite"):
        speed_label(float("nan"), "rpm")


def test_axis_labels_from_column_names():
    assert axis_label("mass_flow_corr_kg_s") == "corrected mass flow [kg/s]"
    assert axis_label("flow_parameter_as_given") == "flow parameter [units as given]"
    assert axis_label("speed_corr_pct") == "corrected speed [% of design]"
    gspy = read_map(CANONICAL / "gspy_radcomp10_compressor.csv")  # kg/s column, but "as given" note
    assert axis_label(gspy.meta.flow_column, gspy) == "corrected mass flow [map units, as given]"


def test_plot_speed_lines_measured_fitted_extrapolated():
    fig, ax = plt.subplots()
    q = np.linspace(0.0, 0.1, 20)
    lines = [(10e3, q, 1 + 0.1 * (1 - q)), (30e3, q, 1 + 0.3 * (1 - q))]
    fit = plot_speed_lines(ax, lines, label="fit")
    ext = plot_speed_lines(ax, lines, extrapolated=True)
    assert [ln.get_label() for ln in fit] == ["10.0 krpm, fit", "30.0 krpm, fit"]
    assert [ln.get_label() for ln in ext] == ["10.0 krpm (extrapolated)", "30.0 krpm (extrapolated)"]
    assert all(ln.get_linestyle() == "-" for ln in fit)
    assert all(ln.get_linestyle() == "--" and ln.get_alpha() < 1 for ln in ext)
    assert ext[0].get_linewidth() < fit[0].get_linewidth()
    np.testing.assert_array_equal(ext[1].get_xdata(), q)
    notes = label_speed_lines(ax, lines)
    assert [t.get_text() for t in notes] == ["10.0 krpm", "30.0 krpm"]
    with pytest.raises(ValueError, match="1-D arrays"):
        plot_speed_lines(ax, [(1e4, q, q[:-1])])


def test_speed_labels_do_not_overlap():
    # five lines ending at nearly the same point: their labels must be pushed apart
    q = np.linspace(0, 1, 5)
    lines = [(1e4 * (k + 1), q, 2 - q + 1e-3 * k) for k in range(5)]
    fig, ax = plt.subplots()
    plot_speed_lines(ax, lines)
    notes = label_speed_lines(ax, lines, fontsize=8)
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in notes]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j])


def test_shade_extrapolated_region():
    m = read_map(CANONICAL / "gt35v_compressor.csv")
    fig, ax = plt.subplots()
    plot_compressor_map(m, ax)
    lim = (ax.get_xlim(), ax.get_ylim())
    patch = shade_extrapolated_region(ax, m)
    assert (ax.get_xlim(), ax.get_ylim()) == lim  # limits untouched
    assert patch.get_label().startswith("outside measured map")

    # what is shaded, read back from pixels of the shade alone (the path has a hole: Path.contains_point
    # would not see it)
    fig2, ax2 = plt.subplots(figsize=(4, 3), dpi=100)
    ax2.set_xlim(*lim[0])
    ax2.set_ylim(*lim[1])
    shade_extrapolated_region(ax2, m, hatch=None, color="0.5")
    fig2.canvas.draw()
    rgba = np.asarray(fig2.canvas.buffer_rgba())
    h = rgba.shape[0]

    def pixel(q, r):
        x, y = ax2.transData.transform((q, r))
        return tuple(rgba[int(round(h - y)), int(round(x)), :3])

    k = int(np.argmax(m.efficiency))
    assert pixel(m.flow[k], m.ratio[k]) == (255, 255, 255)  # inside the measured map: clear
    grey = np.array([128, 128, 128])
    assert np.abs(np.subtract(pixel(0.05, 1.2), grey)).max() <= 1  # below the lowest line: shaded
    assert np.abs(np.subtract(pixel(0.08, 3.5), grey)).max() <= 1  # left of the surge line: shaded
    with pytest.raises(TypeError, match="CompressorMap"):
        shade_extrapolated_region(ax, read_map(CANONICAL / "npss_hbtf_hpt_turbine.csv"))


def test_vgt_turbine_lines_per_vane_position():
    rows = []
    for v in (0.0, 0.5, 1.0):
        for n in (100e3, 130e3, 160e3):
            for er in np.linspace(1.3, 3.0, 6):
                rows.append((n, er, (0.03 + 0.05 * v) * np.sqrt(1 - er ** -1.6), 0.7 - 0.1 * (er / 3 - 0.5) ** 2, v))
    a = np.array(rows)
    m = TurbineMap(speed=a[:, 0], expansion_ratio=a[:, 1], mass_flow=a[:, 2], efficiency=a[:, 3],
                   vane_position=a[:, 4], meta=MapMeta(kind="turbine", name="synthetic VGT"))
    ax_f, ax_e = plot_turbine_map(m)
    labelled = _labelled_lines(ax_f)
    assert sorted(labelled) == sorted(_expected_labels(m)) and len(labelled) == 9
    styles = {ln.get_label().split("vane ")[1]: ln.get_linestyle() for ln in ax_f.get_lines()}
    assert len(set(styles.values())) == 3  # one line style per vane position
    vane_legend = [t.get_text() for t in ax_f.get_legend().get_texts()]
    speed_legend = [t.get_text() for t in ax_e.get_legend().get_texts()]
    assert vane_legend == ["0.00", "0.50", "1.00"]
    assert speed_legend == ["100.0 krpm", "130.0 krpm", "160.0 krpm"]


def test_plot_map_rejects_wrong_input():
    t = read_map(CANONICAL / "npss_hbtf_hpt_turbine.csv")
    with pytest.raises(ValueError, match="2 axes"):
        plot_map(t, plt.subplots()[1])
    with pytest.raises(TypeError, match="CompressorMap or TurbineMap"):
        plot_map(object())
    with pytest.raises(TypeError, match="CompressorMap"):
        plot_compressor_map(t)


# ------------------------------------------------------------------------------------------------
# saving
# ------------------------------------------------------------------------------------------------
def test_save_figure_is_atomic_and_refuses_to_overwrite(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    out = tmp_path / "map.png"
    assert save_figure(fig, out, dpi=40) == out
    first = out.read_bytes()
    assert first[:8] == b"\x89PNG\r\n\x1a\n"
    ax.plot([0, 1], [1, 0], color="red")
    with pytest.raises(FileExistsError, match="already exists.*overwrite=True"):
        save_figure(fig, out, dpi=40)
    assert out.read_bytes() == first  # untouched
    save_figure(ax, out, dpi=40, overwrite=True)  # an Axes is accepted too
    assert out.read_bytes() != first
    save_figure(fig, tmp_path / "map.svg")
    assert (tmp_path / "map.svg").read_text().lstrip().startswith("<?xml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png", "map.svg"]  # no temporary files
    with pytest.raises(FileNotFoundError):
        save_figure(fig, tmp_path / "missing" / "map.png")
    with pytest.raises(ValueError, match="unknown image format"):
        save_figure(fig, tmp_path / "map.xyz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png", "map.svg"]
