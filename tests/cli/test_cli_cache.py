"""``jturbo cache info|clear`` (issue 26) and the cache set-up every command shares (jturbo.cli._run)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import pytest
from runtime_state import pristine_cache

from jturbo import runtime
from jturbo.cli import main
from jturbo.data import sample_path

HEX = "89abcdef01234567" * 4


@pytest.fixture
def env(monkeypatch):
    with pristine_cache(monkeypatch):
        yield monkeypatch


def _fill(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"jit_solve-{HEX}-cache").write_bytes(b"e" * 3000)
    (folder / f"jit_solve-{HEX}-atime").write_bytes(b"t" * 8)
    (folder / f"jit_step-{HEX[::-1]}-cache").write_bytes(b"s" * 72)
    (folder / "README").write_text("a file of the user's")
    (folder / "keep").mkdir()


def test_info_json_counts_entries_files_and_bytes(env, tmp_path, capsys):
    folder = tmp_path / "c"
    _fill(folder)
    env.setenv("JTURBO_CACHE_DIR", str(folder))
    assert main(["cache", "info", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    bound, why = runtime.cache_bound()
    assert d == {"path": str(folder), "source": "$JTURBO_CACHE_DIR", "enabled": True, "exists": True,
                 "entries": 2, "files": 3, "bytes": 3080, "other_files": 2, "lock_file": False,
                 "max_bytes": bound, "bound": why}


def test_info_table_names_the_folder_and_size(env, tmp_path, capsys):
    folder = tmp_path / "c"
    _fill(folder)
    env.setenv("JTURBO_CACHE_DIR", str(folder))
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert f"compilation cache: {folder} ($JTURBO_CACHE_DIR)" in out
    assert "2 compiled programs, 3 files, 3.0 KiB; 2 other files" in out


def test_info_neither_creates_the_folder_nor_switches_the_cache_on(env, tmp_path, capsys):
    env.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert main(["cache", "info", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["path"] == str(tmp_path / "jturbo" / "jax") and d["source"] == "default"
    assert d["exists"] is False and d["entries"] == 0
    assert not (tmp_path / "jturbo").exists()
    assert jax.config.jax_compilation_cache_dir is None


def test_clear_removes_only_the_cache_files(env, tmp_path, capsys):
    folder = tmp_path / "c"
    _fill(folder)
    env.setenv("JTURBO_CACHE_DIR", str(folder))
    assert main(["cache", "clear", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d == {"path": str(folder), "source": "$JTURBO_CACHE_DIR", "enabled": True, "removed": 3,
                 "bytes": 3080}
    assert sorted(p.name for p in folder.iterdir()) == ["README", "keep"]
    assert (folder / "README").read_text() == "a file of the user's"
    assert main(["cache", "clear"]) == 0
    assert f"removed 0 cache files (0 B) from {folder}" in capsys.readouterr().out


@pytest.mark.parametrize("action", ["info", "clear"])
def test_disabled_cache_says_so(env, action, capsys):
    env.setenv("JTURBO_NO_CACHE", "1")
    assert main(["cache", action]) == 0
    assert "compilation cache: off ($JTURBO_NO_CACHE)" in capsys.readouterr().out
    assert main(["cache", action, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["enabled"] is False and d["path"] is None


def test_every_other_command_switches_the_cache_on(env, tmp_path, capsys):
    """jturbo.cli._run enables the cache once for every command (here `jturbo info`, which compiles
    nothing), in the folder the environment names."""
    env.setenv("JTURBO_CACHE_DIR", str(tmp_path / "c"))
    assert main(["info", str(sample_path())]) == 0
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "c")
    assert (tmp_path / "c").is_dir()


def test_no_cache_leaves_commands_without_it(env, tmp_path, capsys):
    env.setenv("JTURBO_NO_CACHE", "1")
    env.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert main(["info", str(sample_path())]) == 0
    assert jax.config.jax_compilation_cache_dir is None and not (tmp_path / "jturbo").exists()
