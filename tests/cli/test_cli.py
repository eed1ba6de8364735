"""The ``jturbo`` command line through ``main([...])`` and one real subprocess of the installed script."""

from __future__ import annotations

import argparse

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from testpaths import CANONICAL_MAPS, REPO

from jturbo.cli import _COMMANDS, build_parser, main
from jturbo.data import sample_path
from jturbo.io import read_map

PLOT_MODULE = REPO / "jturbo" / "plot.py"
needs_plot = pytest.mark.skipif(not PLOT_MODULE.exists(), reason="jturbo/plot.py not written yet")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BAD = "# kind: compressor\nspeed_corr_rpm,mass_flow_corr_kg_s,pressure_ratio\n1,0.1,1.2\n1,0.2,oops\n"


def _leaf_parsers(parser, path=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for name, sub in subs[0].choices.items():
        yield from _leaf_parsers(sub, path + (name,))


def test_every_listed_command_registers_a_handler():
    parser = build_parser()
    leaves = list(_leaf_parsers(parser))
    assert {path[0] for path, _ in leaves} == set(_COMMANDS)
    for path, sub in leaves:
        assert callable(sub.get_default("handler")), f"'jturbo {' '.join(path)}' sets no handler"


def test_info_default_sample_table(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert str(sample_path()) in out and "(canonical)" in out
    assert "compressor" in out and "speed lines     7" in out and "51 (per line: 7 7 7 7 7 8 8)" in out
    assert "T_ref           298 K" in out and "p_ref           100000 Pa" in out
    assert "warnings: none" in out


@pytest.mark.parametrize("path", [CANONICAL_MAPS[0], sample_path(),
                                  next(p for p in CANONICAL_MAPS if "turbine" in p.name)],
                         ids=lambda p: p.name)
def test_info_json_matches_the_map(path, capsys):
    assert main(["info", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    m = read_map(path)
    assert d["kind"] == m.kind and d["n_points"] == m.n_points and d["n_speed_lines"] == m.n_lines
    assert d["speed_range"] == [float(np.min(m.speed)), float(np.max(m.speed))]
    assert d["ratio_range"] == [float(np.min(m.ratio)), float(np.max(m.ratio))]
    assert d["T_ref_K"] == m.meta.T_ref_K and d["warnings"] == m.warnings
    assert sum(ln["n_points"] for ln in d["lines"]) == m.n_points


def test_info_on_a_bad_file_exits_2_with_the_location(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text(BAD)
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jturbo: error: ") and f"{bad}, line 4, data row 2, column 'pressure_ratio'" in err
    assert main(["info", str(tmp_path / "missing.csv")]) == 2
    assert "No such file" in capsys.readouterr().err
    assert main(["info", str(tmp_path)]) == 2  # a folder
    assert "jturbo: error:" in capsys.readouterr().err
    assert main(["info", "--bogus"]) == 2  # usage errors too


def test_convert_round_trip_and_force(tmp_path, capsys):
    sae = tmp_path / "gt35v.txt"
    assert main(["convert", "--to", "sae", "--out", str(sae)]) == 0
    assert "wrote" in capsys.readouterr().out
    m = read_map(sample_path())
    assert read_map(sae) == m
    back = tmp_path / "back.csv"
    assert main(["convert", str(sae), "--to", "canonical", "--out", str(back)]) == 0
    assert read_map(back) == m
    before = sae.read_bytes()
    assert main(["convert", str(CANONICAL_MAPS[0]), "--to", "sae", "--out", str(sae)]) == 2
    assert "already exists" in capsys.readouterr().err and sae.read_bytes() == before
    assert main(["convert", str(CANONICAL_MAPS[0]), "--to", "sae", "--out", str(sae), "--force"]) == 0
    assert read_map(sae) == read_map(CANONICAL_MAPS[0]).select(np.argsort(
        read_map(CANONICAL_MAPS[0]).speed, kind="stable"))  # Eckardt: regrouped by speed line
    assert main(["convert", "--out", str(tmp_path / "x.txt")]) == 2  # --to is required


@needs_plot
def test_plot_writes_png_refuses_overwrite_and_checks_extension(tmp_path, capsys):
    out = tmp_path / "sub" / "map.png"  # the folder is created
    assert main(["plot", "--out", str(out)]) == 0
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    assert main(["plot", "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err and out.read_bytes() == data
    assert main(["plot", "--out", str(out), "--force", "--dpi", "30"]) == 0
    assert out.read_bytes() != data
    assert main(["plot", "--out", str(tmp_path / "map.xyz")]) == 2
    assert "cannot write an image" in capsys.readouterr().err
    assert sorted(p.name for p in out.parent.iterdir()) == ["map.png"]  # no temporary files left


@needs_plot
def test_plot_turbine_and_sae_input(tmp_path, capsys):
    # every shared map is plotted by tests/plot/test_plot_maps.py; here the CLI's two paths: a turbine
    # (plot_map returns two axes) and an SAE input file
    turbine = next(p for p in CANONICAL_MAPS if p.name == "turbotools_fixed_turbine.csv")
    out = tmp_path / "turbine.png"
    assert main(["plot", str(turbine), "--out", str(out), "--dpi", "30"]) == 0
    assert out.read_bytes().startswith(PNG_MAGIC)
    assert "reference conditions" in capsys.readouterr().err  # warnings are reported, not raised
    sae = tmp_path / "gt35v.sae"
    assert main(["convert", "--to", "sae", "--out", str(sae)]) == 0
    assert main(["plot", str(sae), "--out", str(tmp_path / "gt35v.svg")]) == 0
    assert (tmp_path / "gt35v.svg").read_text().lstrip().startswith("<?xml")


def test_installed_script_on_a_bad_file_exits_2_without_traceback(tmp_path):
    script = Path(sys.executable).with_name("jturbo")
    assert script.exists(), f"the console script is not installed next to {sys.executable}"
    bad = tmp_path / "bad.csv"
    bad.write_text(BAD)
    r = subprocess.run([str(script), "info", str(bad)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "jturbo: error:" in r.stderr and "line 4" in r.stderr and "'oops' is not a number" in r.stderr
    assert "Traceback" not in r.stderr + r.stdout


def test_python_m_jturbo_flushes_its_output_and_returns_the_exit_code():
    """``python -m jturbo`` (like the installed script) exits without the interpreter's teardown
    (jturbo.cli.console_main): what it printed into a pipe must still arrive, with the right code."""
    r = subprocess.run([sys.executable, "-m", "jturbo", "info"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "speed lines     7" in r.stdout and r.stdout.rstrip().endswith("warnings: none")
    r = subprocess.run([sys.executable, "-m", "jturbo", "info", "no-such-file.csv"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "jturbo: error:" in r.stderr and "no-such-file.csv" in r.stderr
