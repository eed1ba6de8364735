"""SAE text maps: canonical -> SAE -> canonical keeps every number and all metadata for every shared
map; hand-written SAE files (no jturbo header, positional columns, surge-line block) read as written."""

from __future__ import annotations

import numpy as np
import pytest
from testpaths import CANONICAL_MAPS

from jturbo.errors import MapValidationError
from jturbo.io import (
    format_canonical,
    format_sae,
    parse_canonical,
    parse_sae,
    read_map,
    sae_point_order,
    surge_line,
    with_surge_line,
    write_map,
)
from jturbo.maps import CompressorMap, MapMeta


def is_grouped(m):
    line = np.asarray(m.line)
    return all(np.all(np.diff(np.flatnonzero(line == i)) == 1) for i in range(m.n_lines))


@pytest.mark.parametrize("path", CANONICAL_MAPS, ids=lambda p: p.name)
def test_every_shared_map_round_trips_through_the_sae_writer(path, tmp_path):
    m = read_map(path)
    out = write_map(m, tmp_path / (path.stem + ".txt"))
    text = out.read_text()
    assert text.startswith("# jturbo-sae: 1\n")
    back = read_map(out)
    # the SAE writer groups points by speed line; maps already grouped keep their order exactly
    order = sae_point_order(m)
    assert back == m.select(order) and back.meta == m.meta
    if is_grouped(m):
        np.testing.assert_array_equal(order, np.arange(m.n_points))
        assert back == m
    # SAE -> canonical -> SAE is the identity on the text
    again = parse_canonical(format_canonical(back))
    assert format_sae(again) == text
    # one block per speed line, each holding exactly that line's points
    blocks = [b for b in text.split("\n\n")[1:] if b.startswith("# speed line")]
    assert len(blocks) == m.n_lines
    assert sorted(len(b.strip().splitlines()) - 1 for b in blocks) == sorted(m.line_sizes.tolist())


def test_eckardt_interleaved_points_are_regrouped_by_speed():
    path = next(p for p in CANONICAL_MAPS if p.name == "eckardt_impeller_A_pressure_ratio.csv")
    m = read_map(path)
    assert not is_grouped(m)
    back = parse_sae(format_sae(m))
    assert is_grouped(back)
    np.testing.assert_array_equal(back.speed[:5], [10000.0] * 5)
    np.testing.assert_array_equal(back.mass_flow[:5], m.mass_flow[m.speed == 10000.0])


FOREIGN = """\
# Compressor map, exported from a 1-D engine code
# Units: rpm, kg/s, -, -
# speed   flow    PR     eta
80000   0.050   1.80   0.62
80000   0.080   1.75   0.70
80000   0.110   1.55   0.66

120000  0.090   2.90   0.64
120000  0.140   2.70   0.72
120000  0.170   2.20   0.68
# surge line
0.050   1.80
0.090   2.90
"""


def test_foreign_sae_file_with_positional_columns_and_surge_block(tmp_path):
    p = tmp_path / "foreign.map"
    p.write_text(FOREIGN)
    m = read_map(p, kind="compressor")
    assert isinstance(m, CompressorMap) and (m.n_lines, m.n_points) == (2, 6)
    np.testing.assert_array_equal(m.speed, [80000.0] * 3 + [120000.0] * 3)
    np.testing.assert_array_equal(m.mass_flow, [0.05, 0.08, 0.11, 0.09, 0.14, 0.17])
    np.testing.assert_array_equal(m.pressure_ratio, [1.8, 1.75, 1.55, 2.9, 2.7, 2.2])
    np.testing.assert_array_equal(m.efficiency, [0.62, 0.70, 0.66, 0.64, 0.72, 0.68])
    np.testing.assert_array_equal(surge_line(m), [[0.05, 1.8], [0.09, 2.9]])
    assert m.meta.notes[:3] == (("comment", "Compressor map, exported from a 1-D engine code"),
                                ("Units", "rpm, kg/s, -, -"), ("comment", "speed   flow    PR     eta"))
    assert m.meta.notes[-1][0] == "surge_line"
    assert not m.meta.has_reference and any("reference" in w for w in m.warnings)
    # written back: the surge line is a trailing block again, and everything reads back equal
    text = format_sae(m)
    assert text.rstrip().splitlines()[-3:] == ["# surge line: mass_flow_corr_kg_s pressure_ratio",
                                               "0.05  1.8", "0.09  2.9"]
    assert parse_sae(text) == m
    # through the canonical format the surge line travels as the note and comes back as the block
    canon = format_canonical(m)
    assert "# surge_line: 0.05 1.8; 0.09 2.9" in canon
    assert format_sae(parse_canonical(canon)) == text


def test_turbine_positional_order_is_speed_flow_ratio_efficiency():
    text = ("# kind: turbine\n100000 0.20 1.5 0.70\n100000 0.25 2.0 0.72\n120000 0.22 1.6 0.71\n"
            "120000 0.28 2.2 0.73\n")
    m = parse_sae(text)
    np.testing.assert_array_equal(m.mass_flow, [0.20, 0.25, 0.22, 0.28])
    np.testing.assert_array_equal(m.expansion_ratio, [1.5, 2.0, 1.6, 2.2])
    assert m.meta.speed_column == "speed_corr_rpm" and m.meta.flow_column == "mass_flow_corr_kg_s"
    # the writer keeps that order and names it
    assert "# columns: speed_corr_rpm mass_flow_corr_kg_s expansion_ratio efficiency" in format_sae(m)


def test_word_header_row_three_columns_and_inline_surge_note():
    text = ("# kind: compressor\n# surge_line: 0.1 1.5; 0.2 2.5\n"
            "speed_corr_rel  mass_flow_corr_kg_s  pressure_ratio\n"
            "0.5 0.1 1.5\n0.5 0.2 1.4\n1.0 0.2 2.5\n1.0 0.3 2.2\n")
    m = parse_sae(text)
    assert m.efficiency is None and m.meta.speed_column == "speed_corr_rel"
    np.testing.assert_array_equal(surge_line(m), [[0.1, 1.5], [0.2, 2.5]])
    assert parse_sae(format_sae(m)) == m
    with pytest.raises(MapValidationError, match="second surge line"):
        parse_sae(format_sae(m).replace("# kind: compressor", "# kind: compressor\n# surge_line: 0.1 1.5; 0.2 2.5"))


def test_with_surge_line_and_exact_floats():
    m = CompressorMap(speed=[1e4, 1e4, 2e4, 2e4], mass_flow=[0.1, 0.2, 0.2, 0.3],
                      pressure_ratio=[1.3, 1.2, 1.9, 1.7], meta=MapMeta(kind="compressor", name="s"))
    q, pr = np.array([0.1 + 0.2, 1 / 3]), np.array([1.3, np.pi])
    ms = with_surge_line(m, q, pr)
    np.testing.assert_array_equal(surge_line(ms), np.column_stack([q, pr]))
    assert parse_sae(format_sae(ms)) == ms
    assert surge_line(m) is None
    with pytest.raises(MapValidationError, match="at least 2 points"):
        with_surge_line(m, [0.1], [1.2])


def test_sae_writer_refuses_notes_that_would_read_back_as_structure():
    m = CompressorMap(speed=[1e4, 1e4, 2e4, 2e4], mass_flow=[0.1, 0.2, 0.2, 0.3],
                      pressure_ratio=[1.3, 1.2, 1.9, 1.7], meta=MapMeta(kind="compressor"))
    for notes, says in [((("columns", "a b c"),), "reserved"),
                        ((("comment", "speed line 3"),), "SAE structure comment"),
                        ((("Surge line", "x"),), "SAE structure comment")]:
        bad = m.replace(notes=notes)
        with pytest.raises(MapValidationError, match=says):
            format_sae(bad)
        assert parse_canonical(format_canonical(bad)) == bad  # the canonical format can hold them
