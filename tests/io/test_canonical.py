"""Canonical map CSV: every shared map loads with the file's exact numbers and metadata, and
read(write(m)) == m (MapMeta included) for real maps and for awkward synthetic ones."""

from __future__ import annotations

import csv
import os
import re

import numpy as np
import pytest
from testpaths import CANONICAL_MAPS, kind_of

from jturbo.errors import MapValidationError
from jturbo.io import (
    OutputExistsError,
    atomic_output,
    format_canonical,
    parse_canonical,
    read_canonical,
    read_map,
    write_canonical,
    write_map,
)
from jturbo.maps import CompressorMap, MapMeta, TurbineMap


def header_items(path):
    """Independent reading of the '# key: value' lines."""
    out = []
    for line in path.read_text().splitlines():
        mm = re.match(r"#\s*([^:]+?)\s*:\s*(.*?)\s*$", line)
        if mm:
            out.append((mm.group(1), mm.group(2)))
    return out


@pytest.mark.parametrize("path", CANONICAL_MAPS, ids=lambda p: p.name)
def test_every_shared_map_loads_with_exact_values_and_meta(path):
    m = read_map(path)
    assert m.kind == kind_of(path)
    assert isinstance(m, CompressorMap if m.kind == "compressor" else TurbineMap)
    rows = list(csv.reader(ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")))
    header, data = rows[0], np.array([[float(x) for x in r] for r in rows[1:]])
    assert m.n_points == data.shape[0]
    assert list(m.column_names().values()) == header  # the writer's column order is the file's
    for field, col in m.column_names().items():
        np.testing.assert_array_equal(np.asarray(getattr(m, field)), data[:, header.index(col)])
    items = dict(header_items(path))
    assert m.meta.name == items["name"] and m.meta.source == items["source"]
    assert m.meta.T_ref_K == (float(items["T_ref_K"]) if "T_ref_K" in items else None)
    assert m.meta.p_ref_Pa == (float(items["p_ref_Pa"]) if "p_ref_Pa" in items else None)
    known = {"jturbo-map", "kind", "name", "source", "T_ref_K", "p_ref_Pa", m.meta.diameter_key}
    assert list(m.meta.notes) == [(k, v) for k, v in header_items(path) if k not in known]


@pytest.mark.parametrize("path", CANONICAL_MAPS, ids=lambda p: p.name)
def test_every_shared_map_round_trips_through_the_canonical_writer(path, tmp_path):
    m = read_map(path)
    out = write_map(m, tmp_path / path.name)
    m2 = read_map(out)
    assert m2 == m and m2.meta == m.meta
    np.testing.assert_array_equal(m2.line, m.line)
    # writing is idempotent: the file written from the re-read map is byte-identical
    assert format_canonical(m2) == out.read_text()


def test_gt35v_known_metadata(gt35v_path):
    m = read_map(gt35v_path)
    assert m.meta.T_ref_K == 298.0 and m.meta.p_ref_Pa == 100000.0 and m.meta.diameter_m == 0.076
    assert m.meta.notes[0] == ("pressure_ratio", "total-to-total")
    assert m.meta.note("impeller_tip_diameter_note").startswith("nominal")
    assert (m.n_lines, m.n_points) == (7, 51)
    assert (m.speed[0], m.mass_flow[0], m.pressure_ratio[0], m.efficiency[0]) == (
        50415.7143, 0.0435, 1.3167, 0.5839)
    assert m.warnings == []


def awkward_compressor(**meta):
    rng = np.random.default_rng(7)
    # awkward floats (no short decimal form) within the plausibility bounds of jturbo.maps.validate_map
    speed = 1e5 * np.repeat([0.1 + 0.2, 1.0 / 3.0, 2.0 / 3.0], 4)
    flow = rng.uniform(1e-3, 1e3, speed.size) * np.array([1, 1e-2, 1, 1e-1] * 3)
    pr = 1.0 + rng.uniform(0.0, 1.0, speed.size)
    eff = rng.uniform(0.3, 0.9, speed.size)
    beta = np.tile([0.0, 5e-324, 0.5, 1.0], 3)  # a subnormal too
    notes = (("flow_unit", "kg/s, corrected"), ("comment", "free text: with a colon"), ("x", ""),
             ("comment", "second comment"), ("rotor_inlet_diameter_m", "a turbine key is a note here"))
    base = dict(kind="compressor", name="synthetic: awkward floats", source="test", T_ref_K=298.15,
                p_ref_Pa=101325.0, diameter_m=0.0413, notes=notes, speed_rel_tol=0.002)
    base.update(meta)
    return CompressorMap(speed=speed, mass_flow=flow, pressure_ratio=pr, efficiency=eff, beta=beta,
                         meta=MapMeta(**base))


def test_exact_round_trip_of_awkward_floats_and_all_meta_fields(tmp_path):
    m = awkward_compressor()
    text = format_canonical(m)
    assert text.splitlines()[0] == "# jturbo-map: 1"
    assert "# speed_rel_tol: 0.002" in text and "# impeller_tip_diameter_m: 0.0413" in text
    m2 = parse_canonical(text)
    assert m2 == m and m2.meta == m.meta
    assert m2.beta[1] == 5e-324
    # and through a file
    p = write_canonical(m, tmp_path / "awkward.csv")
    assert read_canonical(p) == m


def test_round_trip_turbine_with_vanes_and_optional_meta_absent():
    m = TurbineMap(speed=[100.0, 100.0, 80.0, 80.0, 100.0, 100.0],
                   mass_flow=[1.0, 1.1, 0.8, 0.9, 1.3, 1.4], expansion_ratio=[1.5, 2.0, 1.4, 1.8, 1.5, 2.0],
                   efficiency=None, vane_position=[0.0, 0.0, 0.0, 0.0, 1.0, 1.0],
                   meta=MapMeta(kind="turbine", speed_column="speed_corr_pct",
                                flow_column="flow_parameter_as_given", diameter_m=0.05))
    text = format_canonical(m)
    assert "rotor_inlet_diameter_m: 0.05" in text and "# name" not in text
    assert text.splitlines()[3] == "speed_corr_pct,expansion_ratio,flow_parameter_as_given,vane_position"
    assert parse_canonical(text) == m


def test_kind_argument_for_a_file_without_kind_line(tmp_path):
    p = tmp_path / "nokind.csv"
    p.write_text("speed_corr_rpm,mass_flow_corr_kg_s,pressure_ratio\n1000,0.1,1.2\n1000,0.2,1.1\n")
    m = read_map(p, kind="compressor")
    assert m.kind == "compressor" and m.n_points == 2 and m.efficiency is None
    with pytest.raises(MapValidationError, match="kind is not stated"):
        read_map(p)


def test_never_overwrites_without_permission_and_leaves_no_temp_files(tmp_path, gt35v_path):
    m = read_map(gt35v_path)
    target = tmp_path / "out.csv"
    target.write_text("precious")
    with pytest.raises(OutputExistsError, match="already exists"):
        write_map(m, target)
    assert target.read_text() == "precious"
    write_map(m, target, overwrite=True)
    assert read_map(target) == m
    assert sorted(os.listdir(tmp_path)) == ["out.csv"]


def test_failed_write_creates_nothing(tmp_path):
    bad = awkward_compressor(notes=(("kind", "turbine"),))  # a note that would read back as the kind
    with pytest.raises(MapValidationError, match="reserved"):
        write_map(bad, tmp_path / "bad.csv")
    multiline = awkward_compressor(name="two\nlines")
    with pytest.raises(MapValidationError, match="line break"):
        write_map(multiline, tmp_path / "bad.csv")
    assert os.listdir(tmp_path) == []


def test_format_detection_content_beats_extension_and_override(tmp_path, gt35v_path):
    m = read_map(gt35v_path)
    txt = tmp_path / "looks_sae.txt"
    txt.write_text(format_canonical(m))  # canonical content under an SAE extension
    assert read_map(txt) == m
    assert read_map(txt, format="canonical") == m
    with pytest.raises(MapValidationError, match="format='canonical'"):
        read_map(txt, format="sae")
    with pytest.raises(Exception, match="unknown map format"):
        read_map(txt, format="xls")
    with pytest.raises(Exception, match="cannot tell the map format"):
        write_map(m, tmp_path / "out.xyz")
    assert read_map(write_map(m, tmp_path / "out.xyz", format="canonical")) == m


def test_atomic_output_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "keep.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_output(target, overwrite=True) as tmp:
            tmp.write_text("half-writ")
            raise RuntimeError("boom")
    assert target.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["keep.csv"]
    with pytest.raises(FileNotFoundError, match="output folder does not exist"):
        write_map(read_map(CANONICAL_MAPS[0]), tmp_path / "no" / "such.csv")
