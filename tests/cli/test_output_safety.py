"""Issue 18 items 1-4, 10, 11, 12 (--workers), 14 (--force wording, unwritable JAX cache): the shared
result-folder writer (:mod:`jturbo.io.output_folder`) and the commands that use it.

Everything here runs in this process and stops before (or without) any fit, except one ``fit --out``
pair (jensen_kristensen on GT35V, as tests/cli/test_cli_fit.py) and the actuator CLI with its fit
replaced by a stand-in (the test is about the files and the JSON, not the identification). The real
two-process race and the signals are in tests/cli/test_signals.py.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from types import SimpleNamespace

import pytest
from testpaths import CANONICAL, ENGINE

from jturbo.cli import main
from jturbo.io import output_folder as of

GT35V = CANONICAL / "gt35v_compressor.csv"
SMALL = ENGINE / "small_diesel_3396rpm_wiebepy"


def cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def jturbo_folder(path: Path, files: dict) -> Path:
    """A folder written by the writer itself (so it carries the marker)."""
    with of.output_folder(path, command="test") as tmp:
        for name, text in files.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_text(text)
    return path


# -- the writer ----------------------------------------------------------------------------------------

def test_writer_builds_a_hidden_sibling_then_moves_it_in_with_a_marker(tmp_path):
    out = tmp_path / "new" / "res"
    with of.output_folder(out, command="jturbo test") as tmp:
        assert tmp.parent == out.parent and tmp.name.startswith(".res.tmp.") and not out.exists()
        (tmp / "a.csv").write_text("1\n")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.png").write_bytes(b"x")
    marker = json.loads((out / of.MARKER).read_text())
    assert marker["files"] == ["a.csv", "sub/b.png"] and marker["command"] == "jturbo test"
    assert set(marker) >= {"version", "time"}
    assert sorted(p.name for p in out.parent.iterdir()) == ["res"]


def test_force_never_deletes_outside_the_folder_through_an_edited_marker(tmp_path):
    """A marker edited by hand to list ``../../victim.csv`` (or an absolute path): --force removes only
    files inside the replaced folder."""
    out = jturbo_folder(tmp_path / "res", {"a.csv": "1\n"})
    victim = tmp_path / "victim.csv"
    victim.write_text("keep\n")
    marker = json.loads((out / of.MARKER).read_text())
    marker["files"] += ["../../victim.csv", str(victim)]
    (out / of.MARKER).write_text(json.dumps(marker))
    with of.output_folder(out, force=True, command="test") as tmp:
        (tmp / "b.csv").write_text("2\n")
    assert victim.read_text() == "keep\n"
    assert sorted(snapshot(out)) == [of.MARKER, "b.csv"]


def test_an_exception_mid_write_leaves_no_folder_and_no_temporary(tmp_path):
    out = tmp_path / "made" / "for" / "res"
    with pytest.raises(RuntimeError):
        with of.output_folder(out) as tmp:
            (tmp / "half.csv").write_text("1\n")
            raise RuntimeError("killed mid-write")
    assert list(tmp_path.iterdir()) == []  # no DIR, no temporary, and the parents made for it are gone


def test_a_folder_that_appears_during_the_run_is_never_replaced(tmp_path, monkeypatch):
    """Item 2 (simulated): DIR is created between the check and the move; it is left as it was, the
    results are kept as a visible sibling and the error says where."""
    out = tmp_path / "res"
    real = of.rename_noreplace

    def other_run_first(src, dst):
        if Path(dst) == out and not out.exists():
            out.mkdir()
            (out / "theirs.csv").write_text("other run\n")
        return real(src, dst)

    monkeypatch.setattr(of, "rename_noreplace", other_run_first)
    with pytest.raises(of.OutputFolderRaceError) as e:
        with of.output_folder(out) as tmp:
            (tmp / "mine.csv").write_text("mine\n")
    assert snapshot(out) == {"theirs.csv": b"other run\n"}
    kept = e.value.kept
    assert kept == tmp_path / "res.jturbo-1" and str(kept) in str(e.value)
    assert (kept / "mine.csv").read_text() == "mine\n" and of.read_marker(kept)["files"] == ["mine.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res", "res.jturbo-1"]


@pytest.mark.parametrize("renameat2", [True, False], ids=["renameat2", "mkdir+rename"])
def test_rename_noreplace_refuses_an_existing_target(tmp_path, monkeypatch, renameat2):
    if not renameat2:
        monkeypatch.setattr(of, "_libc_renameat2", lambda: None)
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    (src / "f").write_text("new")
    dst.mkdir()  # even an empty folder is not replaced
    with pytest.raises(FileExistsError):
        of.rename_noreplace(src, dst)
    assert (src / "f").exists() and list(dst.iterdir()) == []
    dst.rmdir()
    of.rename_noreplace(src, dst)
    assert (dst / "f").read_text() == "new" and not src.exists()


def test_files_put_into_an_empty_dir_during_the_run_are_kept(tmp_path):
    out = tmp_path / "res"
    out.mkdir()  # empty: allowed, replaced by rename only while it stays empty
    with pytest.raises(of.OutputFolderRaceError):
        with of.output_folder(out) as tmp:
            (tmp / "mine.csv").write_text("mine\n")
            (out / "user.txt").write_text("added meanwhile")
    assert snapshot(out) == {"user.txt": b"added meanwhile"}
    assert (tmp_path / "res.jturbo-1" / "mine.csv").exists()


def test_force_replaces_a_jturbo_folder_but_not_one_a_user_wrote_into_meanwhile(tmp_path):
    out = jturbo_folder(tmp_path / "res", {"old.csv": "old", "figs/old.png": "o"})
    with of.output_folder(out, force=True) as tmp:
        (tmp / "new.csv").write_text("new")
    assert snapshot(out) == {of.MARKER: (out / of.MARKER).read_bytes(), "new.csv": b"new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]  # the old one is gone, no leftovers
    # a user file appearing in the jturbo folder while the run works: checked again at the move
    with pytest.raises(of.OutputFolderRaceError):
        with of.output_folder(out, force=True) as tmp:
            (tmp / "newer.csv").write_text("newer")
            (out / "notes.txt").write_text("mine")
    assert (out / "notes.txt").read_text() == "mine" and (out / "new.csv").read_text() == "new"
    assert (tmp_path / "res.jturbo-1" / "newer.csv").exists()


# -- the commands: checks before the work ----------------------------------------------------------------

def test_force_on_a_folder_jturbo_did_not_write_is_refused_and_nothing_is_touched(tmp_path, capsys):
    """Item 1: the old compare deleted the whole folder."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    (out / "data").mkdir()
    (out / "data" / "run.csv").write_text("1,2\n")
    before = snapshot(out)
    for argv in (["compare", GT35V, "--families", "canova", "--protocols", "in_map", "--no-figures"],
                 ["fit", GT35V, "--family", "jensen_kristensen"],
                 ["wiebe", SMALL / "pressure_trace.csv", "--engine", SMALL / "engine.csv"]):
        code, stdout, err = cli(capsys, *argv, "--out", out, "--force")
        assert code == 2 and "replaces only a folder that jturbo wrote" in err and "Traceback" not in err, err
    assert snapshot(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_force_never_deletes_an_input_inside_dir(tmp_path, capsys):
    """Item 1: even in a folder jturbo wrote (here the map is one of its files), an input inside DIR
    makes --force refuse."""
    out = jturbo_folder(tmp_path / "res", {"map.csv": GT35V.read_text()})
    before = snapshot(out)
    code, _, err = cli(capsys, "compare", out / "map.csv", "--out", out, "--force", "--families", "canova",
                       "--protocols", "in_map", "--no-figures")
    assert code == 2 and "lies inside it" in err
    assert snapshot(out) == before


@pytest.mark.parametrize("where", [".", "..", "cwd-absolute"])
def test_out_dot_and_its_parents_are_refused_before_the_work(tmp_path, capsys, monkeypatch, where):
    """Item 11: ``--out .`` ran the whole comparison, then failed with "Device or resource busy"."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    dest = str(work) if where == "cwd-absolute" else where
    code, stdout, err = cli(capsys, "compare", GT35V, "--out", dest, "--families", "canova",
                            "--protocols", "in_map", "--no-figures")
    assert code == 2 and "is the current folder or one of its parents" in err and stdout == ""
    assert list(work.iterdir()) == []


@pytest.mark.skipif(not os.path.ismount("/proc"), reason="needs /proc as a mount point")
def test_a_mount_point_is_refused(capsys):
    code, _, err = cli(capsys, "compare", GT35V, "--out", "/proc", "--force")
    assert code == 2 and "mount point" in err


def test_an_unwritable_parent_is_refused_before_the_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = cli(capsys, "compare", GT35V, "--out", blocker / "res", "--families", "canova")
    assert code == 2 and str(blocker) in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_wiebe_failure_leaves_no_folder(tmp_path, capsys):
    """Item 3: the old wiebe created DIR before the work and left it empty when the run failed (here
    the fit window is too short)."""
    out = tmp_path / "res"
    code, _, err = cli(capsys, "wiebe", SMALL / "pressure_trace.csv", "--engine", SMALL / "engine.csv",
                       "--window", "0", "5", "--out", out)
    assert code == 2 and "too short" in err
    assert list(tmp_path.iterdir()) == []


def test_fit_out_force_replaces_its_own_folder_only(tmp_path, capsys):
    out = tmp_path / "jk"
    code, _, err = cli(capsys, "fit", GT35V, "--family", "jensen_kristensen", "--out", out)
    assert code == 0, err
    files = sorted(p.name for p in out.iterdir())
    assert files == [of.MARKER, "fit.png", "metrics.csv", "params.json"]
    first = json.loads((out / of.MARKER).read_text())
    code, _, err = cli(capsys, "fit", GT35V, "--family", "jensen_kristensen", "--out", out)
    assert code == 2 and "--force" in err
    code, _, err = cli(capsys, "fit", GT35V, "--family", "jensen_kristensen", "--out", out, "--force")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == files
    assert json.loads((out / of.MARKER).read_text())["files"] == first["files"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["jk"]


# -- actuator identify ----------------------------------------------------------------------------------

STEPS_CSV = "time_s,pwm_pct,supply_voltage_V,p_tank_Pa\n" + "".join(
    f"{0.001 * i:.3f},{10 + 40 * (i >= 50)},13.9,{30000 + 10 * i}\n" for i in range(200))


@pytest.fixture
def stand_in_fit(monkeypatch):
    """The identification replaced by a stand-in result with a standard error that could not be
    computed (NaN) and an infinite one; figures drawn from the series' file name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jturbo.actuator import identify as ident
    from jturbo.actuator import plot as aplot

    nan, inf = float("nan"), float("inf")
    result = SimpleNamespace(
        converged=True, termination="ok", dahl=False, p_tank0_kPa=None,
        params={"k_spring": 2.0, "c_damp": 0.5}, param_std={"k_spring": nan, "c_damp": inf},
        rmse={"p_tank_Pa": 12.0})
    result.to_dict = lambda: {"param_std": dict(result.param_std), "cost": nan}
    result.drawn = []

    def fake_identify(series, **kw):
        result.p_tank0_kPa = [30.0] * len(series)
        return result

    def labelled(s, sim=None, **kw):
        fig = plt.figure()
        fig.text(0.1, 0.5, Path(s.meta["path"]).parent.name, fontsize=40)
        result.drawn.append(s.meta["path"])
        return fig

    monkeypatch.setattr(ident, "identify", fake_identify)
    monkeypatch.setattr(ident, "predict_series", lambda *a, **k: None)
    monkeypatch.setattr(aplot, "plot_validation", labelled)
    monkeypatch.setattr(aplot, "plot_static_maps", lambda *a, **k: plt.figure())
    return result


def test_actuator_json_is_strict_when_a_standard_error_is_nan(tmp_path, capsys, stand_in_fit):
    """Item 10: NaN standard errors were written as ``NaN`` (not JSON)."""
    data = tmp_path / "steps.csv"
    data.write_text(STEPS_CSV)
    out = tmp_path / "res"
    code, stdout, err = cli(capsys, "actuator", "identify", data, "--out", out, "--json", "--no-figures",
                            "--no-hysteresis-test")
    assert code == 0, err

    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")

    summary = json.loads(stdout, parse_constant=refuse)
    assert summary["param_std"] == {"k_spring": None, "c_damp": None} and summary["params"]["k_spring"] == 2.0
    report = json.loads((out / "actuator_identification.json").read_text(), parse_constant=refuse)
    assert report["fit"]["cost"] is None and report["param_std"]["k_spring"] is None
    assert math.isnan(stand_in_fit.param_std["k_spring"])  # the stand-in really was NaN


def test_actuator_inputs_of_the_same_name_get_distinct_figures(tmp_path, capsys, stand_in_fit):
    """Item 4: ``run1/steps.csv run2/steps.csv`` failed after the fit on ``validation_steps.png``
    already existing (and with --force one figure overwrote the other)."""
    paths = []
    for run in ("run1", "run2"):
        (tmp_path / run).mkdir()
        paths.append(tmp_path / run / "steps.csv")
        paths[-1].write_text(STEPS_CSV)
    out = tmp_path / "res"
    code, _, err = cli(capsys, "actuator", "identify", *paths, "--out", out, "--no-hysteresis-test")
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == [of.MARKER, "actuator_identification.json", "static_maps.png", "validation_run1_steps.png",
                     "validation_run2_steps.png"]
    assert stand_in_fit.drawn == [str(p) for p in paths]
    assert (out / "validation_run1_steps.png").read_bytes() != (out / "validation_run2_steps.png").read_bytes()


def test_figure_stems_are_unique():
    from jturbo.cli.actuator import figure_stems

    assert figure_stems(["a/x.csv", "b/y.csv"]) == ["x", "y"]
    assert figure_stems(["r1/s.csv", "r2/s.csv", "t.csv"]) == ["r1_s", "r2_s", "t"]
    assert figure_stems(["r1/s.csv", "r1/s.csv"]) == ["r1_s_1", "r1_s_2"]


# -- --workers, wording, cache --------------------------------------------------------------------------

def test_workers_are_capped_by_cores_and_memory(tmp_path, capsys):
    from jturbo.lab.parallel import WORKER_MEMORY_BYTES, cap_workers, usable_cores

    assert cap_workers(3, cores=8, memory_bytes=64 * 1024**3) == (3, None)
    n, why = cap_workers(1000, cores=16, memory_bytes=int(3.5 * WORKER_MEMORY_BYTES))
    assert n == 3 and "16 usable CPU cores" in why and "GB available memory" in why
    assert cap_workers(1000, cores=4, memory_bytes=None) == (4, "4 usable CPU cores")
    assert cap_workers(5, cores=1, memory_bytes=0)[0] == 1
    # the command says so on stderr, before any work (a bad protocol name then stops it)
    code, _, err = cli(capsys, "compare", GT35V, "--out", tmp_path / "r", "--workers", "1000", "--protocols", "x")
    cores = usable_cores()
    assert code == 2 and f"--workers 1000 capped to " in err and f"{cores} usable CPU core" in err
    assert "unknown protocol" in err


def test_an_existing_output_file_asks_the_cli_user_for_force(tmp_path, capsys):
    out = tmp_path / "m.csv"
    out.write_text("taken")
    code, _, err = cli(capsys, "convert", GT35V, "--to", "canonical", "--out", out)
    assert code == 2 and "pass --force" in err and "overwrite=True" not in err
    assert out.read_text() == "taken"


def test_an_unwritable_jax_cache_gives_one_warning_and_is_off(monkeypatch, capsys):
    """Item 14: an existing folder that cannot be written was reported as the cache in use (and JAX
    warned five times); here /proc/self/fdinfo, which nobody (not even root) can create files in."""
    import jax

    from jturbo.cli.compare import enable_compilation_cache

    if not os.path.isdir("/proc/self/fdinfo"):
        pytest.skip("needs /proc")
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("JTURBO_JAX_CACHE", "/proc/self/fdinfo")
    try:
        assert enable_compilation_cache() is None
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compilation cache off" in err and "/proc/self/fdinfo" in err
