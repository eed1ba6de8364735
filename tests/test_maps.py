"""The map data model: grouping, pytree behaviour, DataFrame round trip, validation and warnings."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from jturbo.errors import MapValidationError
from jturbo.maps import CompressorMap, MapMeta, TurbineMap, group_speed_lines, validate_map


def small_compressor(**meta):
    # two lines, ragged (3 and 2 points); the first line's speeds wander by 0.2 % like measured data
    return CompressorMap(
        speed=[50000.0, 50100.0, 49950.0, 80000.0, 80000.0],
        mass_flow=[0.05, 0.08, 0.11, 0.09, 0.14],
        pressure_ratio=[1.30, 1.28, 1.20, 1.90, 1.70],
        efficiency=[0.60, 0.70, 0.65, 0.70, 0.72],
        meta=MapMeta(**{"kind": "compressor", "name": "small", "T_ref_K": 298.0, "p_ref_Pa": 1e5, **meta}),
    )


def test_group_speed_lines_tolerance_and_order():
    speed = np.array([80000.0, 50000.0, 50100.0, 49950.0, 80000.0, 65000.0])
    assert group_speed_lines(speed).tolist() == [2, 0, 0, 0, 2, 1]
    # with a tolerance below the 0.3 % wander the first line splits in three
    assert group_speed_lines(speed, rel_tol=1e-4).max() == 4


def test_group_speed_lines_per_vane():
    speed = np.array([1.0, 1.0, 2.0, 2.0, 1.0, 1.0])
    vane = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
    assert group_speed_lines(speed, vane).tolist() == [0, 0, 1, 1, 2, 2]


def test_lines_are_ragged_and_sorted_by_flow():
    m = small_compressor()
    assert m.n_lines == 2 and m.n_points == 5
    assert m.line_sizes.tolist() == [3, 2]
    np.testing.assert_allclose(m.line_speeds, [50016.666666666664, 80000.0])
    assert m.line_points(0).tolist() == [0, 1, 2]
    assert [len(ix) for ix in m.lines()] == [3, 2]


def test_pytree_roundtrip_and_jit():
    m = small_compressor()
    leaves, treedef = jax.tree_util.tree_flatten(m)
    assert len(leaves) == 5  # speed, flow, ratio, efficiency, line (beta is None)
    m2 = jax.tree_util.tree_unflatten(treedef, leaves)
    assert m2 == m
    total = jax.jit(lambda mm: jnp.sum(mm.mass_flow * mm.pressure_ratio))(m)
    assert float(total) == pytest.approx(float(np.sum(m.mass_flow * m.pressure_ratio)))


def test_dataframe_roundtrip():
    m = small_compressor()
    df = m.to_dataframe()
    assert list(df.columns) == ["speed_corr_rpm", "mass_flow_corr_kg_s", "pressure_ratio", "efficiency", "line"]
    assert CompressorMap.from_dataframe(df) == m


def test_select_and_drop_lines_renumber():
    m = small_compressor()
    top = m.drop_lines([0])
    assert top.n_lines == 1 and top.line.tolist() == [0, 0]
    assert m.keep_lines([0]).n_points == 3
    assert m.replace(T_ref_K=300.0).meta.T_ref_K == 300.0


def test_turbine_map_vanes():
    t = TurbineMap(
        speed=[1.0, 1.0, 2.0, 2.0, 1.0, 1.0],
        mass_flow=[0.1, 0.12, 0.11, 0.13, 0.2, 0.22],
        expansion_ratio=[1.5, 2.0, 1.5, 2.0, 1.5, 2.0],
        vane_position=[0.0, 0.0, 0.0, 0.0, 1.0, 1.0],
        meta=MapMeta(kind="turbine", speed_column="speed_corr_pct", flow_column="mass_flow_as_given"),
    )
    assert t.n_lines == 3
    assert t.line_vanes.tolist() == [0.0, 0.0, 1.0]
    assert t.vane_positions.tolist() == [0.0, 1.0]
    assert t.meta.speed_unit == "pct"


@pytest.mark.parametrize(
    "field, index, value, match",
    [
        ("pressure_ratio", 1, 0.0, "pressure_ratio"),
        ("pressure_ratio", 1, np.nan, "not finite"),
        ("efficiency", 2, 1.2, "efficiency in \\(0, 1\\]"),
        ("efficiency", 2, 0.0, "efficiency in \\(0, 1\\]"),
        ("mass_flow", 0, -0.1, "a flow > 0"),
        ("speed", 3, -80000.0, "speed"),
    ],
)
def test_validate_value_errors_name_row_and_column(field, index, value, match):
    m = small_compressor()
    arr = np.array(getattr(m, field))
    arr[index] = value
    bad = m.replace(**{field: arr})
    with pytest.raises(MapValidationError, match=match) as exc:
        validate_map(bad, path="x.csv", file_lines=np.arange(10, 15))
    assert exc.value.row == index + 1
    assert exc.value.line == 10 + index
    assert "x.csv" in str(exc.value)


def test_zero_efficiency_allowed_only_as_no_work_padding():
    m = small_compressor()
    pr = m.pressure_ratio.copy()
    eff = m.efficiency.copy()
    pr[2], eff[2] = 1.0, 0.0
    warns = validate_map(m.replace(pressure_ratio=pr, efficiency=eff))
    assert any("padding" in w for w in warns)


def test_single_point_line_and_duplicates_rejected():
    m = small_compressor()
    with pytest.raises(MapValidationError, match="only 1 point"):
        validate_map(m.select([0, 1, 2, 3]))
    dup = m.select([0, 1, 2, 3, 4, 4])
    with pytest.raises(MapValidationError, match="duplicates data row 5") as exc:
        validate_map(dup)
    assert exc.value.row == 6


def test_warnings_reported_not_raised():
    m = small_compressor(T_ref_K=None)
    warns = m.warnings
    assert any("reference conditions" in w for w in warns)
    eff = m.efficiency.copy()
    eff[0] = 0.96
    assert any("0.95" in w for w in m.replace(efficiency=eff).warnings)
    pr = m.pressure_ratio.copy()
    pr[1] = 1.35  # rises from 1.30 at lower flow: positive-slope segment
    assert any("positive-slope" in w for w in m.replace(pressure_ratio=pr).warnings)


def test_shape_mismatch_is_a_clear_error():
    with pytest.raises(MapValidationError, match="one per point"):
        CompressorMap(speed=[1.0, 1.0], mass_flow=[0.1, 0.2], pressure_ratio=[1.1])


def test_summary_is_plain_data():
    s = small_compressor().summary()
    assert s["n_speed_lines"] == 2 and s["points_per_line"] == [3, 2]
    assert s["ratio_range"] == [1.2, 1.9]
    pd.Series(s)  # plain types only
