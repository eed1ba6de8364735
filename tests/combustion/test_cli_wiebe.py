"""``jturbo wiebe``: JSON keys, written files, errors (in-process through ``jturbo.cli.main``)."""

from __future__ import annotations

import json

import pytest
from testpaths import ENGINE

from jturbo.cli import _COMMANDS, main
from jturbo.cli.wiebe import JSON_KEYS

SMALL = ENGINE / "small_diesel_3396rpm_wiebepy"
HD = ENGINE / "hd_diesel_6cyl_1500rpm"


def test_wiebe_is_registered():
    assert "wiebe" in _COMMANDS


def test_pressure_target_json_and_files(tmp_path, capsys):
    out = tmp_path / "small"
    rc = main(["wiebe", str(SMALL / "pressure_trace.csv"), "--engine", str(SMALL / "engine.csv"),
               "--model", "double", "--target", "pressure", "--window", "-114.59", "114.59", "--out", str(out),
               "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    obj = json.loads(captured.out)
    assert tuple(obj) == JSON_KEYS
    assert obj["model"] == "double" and obj["target"] == "pressure"
    # measured 8.25 kPa, R2 0.99997 (docs/identification.md); bounds: 1.2 x the RMSE, 1 - R2 <= 1.7 x measured
    assert obj["rmse_kPa"] <= 9.9 and obj["r2"] >= 0.99995
    assert obj["imep_net_bar"] is None  # a high-pressure-loop trace has no net IMEP
    assert 14.0 < obj["compression_ratio_eff"] < 18.0 and abs(obj["pegging_offset_bar"]) < 0.3
    assert {"theta_s", "delay", "duration_p", "extra", "n_p", "n_d", "beta", "a", "theta_s_d", "duration_d"} == set(obj["params"])
    for name in ("result.json", "fit.csv", "pressure.png", "logpv.png", "heat_release.png", "fit.png"):
        assert (out / name).stat().st_size > 0
    full = json.loads((out / "result.json").read_text())
    assert full["fit"]["converged"] and full["energy_balance"]["fuel_energy_J"] == pytest.approx(369.48, abs=0.01)
    assert (out / "fit.csv").read_text().splitlines()[0] == "crank_angle_deg,p_meas_bar,p_fit_bar"
    assert (out / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_burned_target_on_the_full_cycle_trace_reports_pegging_and_net_imep(tmp_path, capsys):
    rc = main(["wiebe", str(HD / "pressure_trace.csv"), "--engine", str(HD / "engine.csv"), "--model", "single",
               "--target", "burned", "--window", "-40", "100", "--out", str(tmp_path / "hd"), "--json"])
    obj = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert obj["imep_net_bar"] == pytest.approx(16.4, abs=0.1)
    assert 0.5 < obj["pegging_offset_bar"] < 1.0  # detected and corrected (intake BDC)
    assert obj["rmse_kPa"] is None and obj["r2"] > 0.99 and obj["compression_ratio_eff"] == 16.0


@pytest.mark.parametrize("argv, match", [
    (["wiebe", "--out", "x"], "PATH"),
    (["wiebe", str(SMALL / "pressure_trace.csv"), "--out", "x"], "--engine"),
    (["wiebe", str(SMALL / "pressure_trace.csv"), "--engine", str(SMALL / "nope.csv"), "--out", "x"], "nope.csv"),
    (["wiebe", str(SMALL / "engine.csv"), "--engine", str(SMALL / "engine.csv"), "--out", "x"], "no crank-angle column"),
])
def test_errors_exit_2_with_a_message(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert match in capsys.readouterr().err


def test_refuses_a_non_empty_out_folder(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("x")
    rc = main(["wiebe", str(SMALL / "pressure_trace.csv"), "--engine", str(SMALL / "engine.csv"),
               "--out", str(tmp_path)])
    assert rc == 2 and "not empty" in capsys.readouterr().err
