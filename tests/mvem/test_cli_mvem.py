"""``jturbo mvem steady`` (issue 23): the JSON of the issue, a grid from lists, bad input -> exit 2 with one
line. In-process (jturbo.cli.main), so the compiled single-point steady solver is the one test_vep4.py uses."""

import json

import numpy as np
import pytest

from jturbo.cli import main
from jturbo.mvem import vep4
from jturbo.mvem.steady import compiled_steady_point

KEYS = ["throttle_deg", "speed_rpm", "wastegate", "converged", "p_im_Pa", "p_ic_Pa", "p_em_Pa", "omega_tc_rad_s",
        "W_air_kg_s", "torque_Nm"]


def test_steady_grid_json_matches_the_library(capsys):
    argv = ["mvem", "steady", "vep4_bounded", "--throttle-deg", "30", "90", "--speed-rpm", "3000",
            "--wastegate", "0.3", "0.6", "--json"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    pts = d["points"]
    assert list(d) == ["points"] and [list(p) for p in pts] == [KEYS] * 4
    # throttle outermost, then speed, then wastegate
    assert [(p["throttle_deg"], p["speed_rpm"], p["wastegate"]) for p in pts] == [
        (30.0, 3000.0, 0.3), (30.0, 3000.0, 0.6), (90.0, 3000.0, 0.3), (90.0, 3000.0, 0.6)]
    model, params, lim = vep4.config("vep4_bounded")
    solve = compiled_steady_point(model)
    for p in pts:
        assert p["converged"] is True
        o = solve(params, vep4.inputs(p["throttle_deg"], p["wastegate"], p["speed_rpm"]), lim["y_init"])
        for k in KEYS[4:]:
            np.testing.assert_allclose(p[k], float(o[k]), rtol=1e-12, err_msg=k)
    # physical sense: opening the wastegate lowers boost and turbo speed; opening the throttle raises air flow
    assert pts[1]["p_ic_Pa"] < pts[0]["p_ic_Pa"] and pts[3]["omega_tc_rad_s"] < pts[2]["omega_tc_rad_s"]
    assert pts[2]["W_air_kg_s"] > pts[0]["W_air_kg_s"]
    # the text table: a header and one row per point
    assert main(argv[:-1]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split() == KEYS and len(lines) == 5 and lines[1].split()[3] == "yes"


@pytest.mark.parametrize("extra, message", [
    (["vep5", "--throttle-deg", "30", "--speed-rpm", "3000"], "unknown MVEM configuration 'vep5'"),
    (["vep4", "--throttle-deg", "120", "--speed-rpm", "3000"], "--throttle-deg 120.0: throttle plate angle"),
    (["vep4", "--throttle-deg", "30", "--speed-rpm", "nan"], "--speed-rpm nan: engine speed"),
    (["vep4", "--throttle-deg", "30", "--speed-rpm", "3000", "--wastegate", "1.5"], "--wastegate 1.5: wastegate"),
    (["vep4", "--throttle-deg", "30", "--speed-rpm", "3000", "--lambda", "0"], "--lambda 0.0: lambda"),
])
def test_bad_input_exits_2_with_one_line(extra, message, capsys):
    assert main(["mvem", "steady"] + extra + ["--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jturbo: error: ") and message in err[0]


def test_a_parameter_folder_missing_a_quantity_exits_2(tmp_path, capsys):
    for f in vep4.DATA_DIR.glob("*.csv"):
        text = f.read_text()
        if f.name == vep4.SCALAR_FILE:
            text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("Turbo.inertia_tc,")) + "\n"
        (tmp_path / f.name).write_text(text)
    assert main(["mvem", "steady", str(tmp_path), "--throttle-deg", "30", "--speed-rpm", "3000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "parameter 'Turbo.inertia_tc' is missing" in err[0]
