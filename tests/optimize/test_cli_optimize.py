"""``jturbo optimize`` bad input (issue 22 acceptance 5): one line ``jturbo: error: ...``, exit 2, no
traceback, no result folder; all of it is found before anything is fitted or compiled."""

from __future__ import annotations

import copy

import pytest

from jturbo.cli import main
from jturbo.studies.spec import BSFC_MIN, dumps_toml
from testpaths import DATA


def _study(tmp_path, edit):
    s = copy.deepcopy(BSFC_MIN)
    s["maps"]["compressor"] = str(DATA / s["maps"]["compressor"])
    s["maps"]["turbine"] = str(DATA / s["maps"]["turbine"])
    edit(s)
    p = tmp_path / "study.toml"
    p.write_text(dumps_toml(s))
    return p


def _unknown_control(s):
    s["controls"]["ignition_deg"] = {"lower": 0.0, "upper": 40.0}


def _infeasible(s):
    s["controls"]["egr"] = {"lower": 0.3, "upper": 0.1}


def _no_output(s):
    s["constraints"].append({"output": "soot", "type": "<=", "limit": 1.05, "relative": True})


def _no_map(s):
    s["maps"]["turbine"] = "/nonexistent/turbine.csv"


def _bad_case(s):
    s["cases"][1]["torque_Nm"] = -5.0


def _bad_start(s):
    s["solver"]["starts"] = [[0.5, 0.5]]


@pytest.mark.parametrize("edit, words", [
    (_unknown_control, ["unknown control name 'ignition_deg'", "controls.ignition_deg"]),
    (_infeasible, ["infeasible bounds", "controls.egr"]),
    (_no_output, ["no output 'soot'", "constraints[2].output"]),
    (_no_map, ["no such map file", "maps.turbine"]),
    (_bad_case, ["cases[1].torque_Nm", "positive"]),
    (_bad_start, ["solver.starts[0]", "3 fractions"]),
])
def test_bad_study_file_is_one_line_exit_2(tmp_path, capsys, edit, words):
    p = _study(tmp_path, edit)
    out = tmp_path / "out"
    assert main(["optimize", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jturbo: error:") and "\n" not in err and "Traceback" not in err
    assert str(p) in err
    for w in words:
        assert w in err, err
    assert not out.exists()


@pytest.mark.parametrize("argv, words", [
    (["--study", "no_min"], ["unknown built-in study 'no_min'"]),
    ([], ["STUDY.toml file or --study"]),
    (["--study", "bsfc_min"], ["--out DIR is required"]),
])
def test_bad_arguments_are_one_line_exit_2(capsys, argv, words):
    assert main(["optimize", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jturbo: error:") and "\n" not in err
    for w in words:
        assert w in err


def test_malformed_toml_and_missing_file(tmp_path, capsys):
    p = tmp_path / "broken.toml"
    p.write_text("study = \n[objective\n")
    assert main(["optimize", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["optimize", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such study file" in capsys.readouterr().err
