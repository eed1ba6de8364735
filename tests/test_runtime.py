"""jturbo.runtime (issue 26, issue 28 item 3): one set-up of JAX's persistent compilation cache, public
JAX API only; where the folder comes from; listing and clearing only the cache's own files; jturbo.fit
switches it on; a second process loads what the first compiled."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

import jturbo
from jturbo import runtime
from runtime_state import pristine_cache

REPO = Path(__file__).resolve().parents[1]
HEX = "0123456789abcdef" * 4  # 64 hex digits, as in JAX's cache keys


@pytest.fixture
def clean(monkeypatch):
    with pristine_cache(monkeypatch):
        yield monkeypatch


def test_the_module_uses_no_private_jax():
    text = (REPO / "jturbo" / "runtime.py").read_text()
    assert "jax._src" not in text


def test_default_folder_is_under_xdg_cache_home(clean, tmp_path):
    clean.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert runtime.cache_location() == (tmp_path / "jturbo" / "jax", "default")
    clean.delenv("XDG_CACHE_HOME")
    assert runtime.default_cache_dir() == Path(os.path.expanduser("~")) / ".cache" / "jturbo" / "jax"


def test_precedence_of_the_folder_settings(clean, tmp_path):
    clean.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "users"))
    assert runtime.cache_location() == (tmp_path / "users", "jax_compilation_cache_dir")
    clean.setenv("JTURBO_JAX_CACHE_DIR", str(tmp_path / "legacy2"))
    assert runtime.cache_location() == (tmp_path / "legacy2", "$JTURBO_JAX_CACHE_DIR")
    clean.setenv("JTURBO_JAX_CACHE", str(tmp_path / "legacy1"))
    assert runtime.cache_location() == (tmp_path / "legacy1", "$JTURBO_JAX_CACHE")
    clean.setenv("JTURBO_CACHE_DIR", str(tmp_path / "new"))
    assert runtime.cache_location() == (tmp_path / "new", "$JTURBO_CACHE_DIR")
    clean.setenv("JTURBO_NO_CACHE", "1")
    assert runtime.cache_location() == (None, "$JTURBO_NO_CACHE")
    assert runtime.enable_cache() is None
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "users")  # untouched
    # an explicit path wins over everything
    assert runtime.enable_cache(tmp_path / "explicit") == tmp_path / "explicit"
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "explicit")


@pytest.mark.parametrize("value", ["off", "0", "none", ""])
def test_cache_dir_off_disables(clean, tmp_path, value):
    clean.setenv("JTURBO_CACHE_DIR", value)
    clean.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert runtime.enable_cache() is None
    assert jax.config.jax_compilation_cache_dir is None
    assert not (tmp_path / "jturbo").exists()


def test_enable_sets_the_public_options_and_is_idempotent(clean, tmp_path):
    clean.setenv("JTURBO_CACHE_DIR", str(tmp_path / "c"))
    assert runtime.enable_cache() == tmp_path / "c"
    assert (tmp_path / "c").is_dir() and list((tmp_path / "c").iterdir()) == []  # the write probe is gone
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "c")
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.0
    assert jax.config.jax_persistent_cache_min_entry_size_bytes == -1
    assert runtime.enable_cache() == tmp_path / "c"
    # the env variable gone: the folder jturbo configured stays in use (not replaced by the default)
    clean.delenv("JTURBO_CACHE_DIR")
    clean.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert runtime.cache_location() == (tmp_path / "c", "jturbo")
    assert runtime.enable_cache() == tmp_path / "c" and not (tmp_path / "xdg").exists()


def test_a_users_own_jax_cache_is_kept_with_its_thresholds(clean, tmp_path):
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "mine"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.5)
    assert runtime.enable_cache() == tmp_path / "mine"
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 2.5
    assert not (tmp_path / "mine").exists()  # jturbo wrote nothing there


def test_an_unwritable_folder_warns_once_and_leaves_jax_alone(clean, capsys):
    if not os.path.isdir("/proc/self/fdinfo"):
        pytest.skip("needs /proc")
    clean.setenv("JTURBO_CACHE_DIR", "/proc/self/fdinfo")
    assert runtime.enable_cache() is None
    assert jax.config.jax_compilation_cache_dir is None
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compilation cache off" in err and "$JTURBO_CACHE_DIR" in err


def test_fit_switches_the_cache_on_before_its_work(clean, tmp_path):
    """The Python API: the first jturbo.fit call enables the cache (here it fails on the map right after,
    which needs no compilation)."""
    clean.setenv("XDG_CACHE_HOME", str(tmp_path))
    with pytest.raises(FileNotFoundError):
        jturbo.fit(tmp_path / "no_such_map.csv")
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "jturbo" / "jax")


def _fake_cache(folder: Path) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"jit_f-{HEX}-cache").write_bytes(b"x" * 100)
    (folder / f"jit_f-{HEX}-atime").write_bytes(b"t" * 8)
    (folder / f"jit_g-{HEX[::-1]}-cache").write_bytes(b"y" * 50)
    (folder / "notes.txt").write_text("mine")
    (folder / f"jit_h-{HEX[:63]}-cache").write_text("63 hex digits: not a JAX key")
    (folder / "sub").mkdir()
    (folder / "sub" / f"jit_f-{HEX}-cache").write_text("in a sub-folder")
    outside = folder.parent / f"outside-{HEX}-cache"
    outside.write_text("target of a link")
    (folder / f"jit_link-{HEX}-cache").symlink_to(outside)
    return {"entries": 2, "files": 3, "bytes": 158, "other_files": 4}


def test_summary_and_clear_touch_only_the_cache_files(tmp_path):
    folder = tmp_path / "cache"
    expected = _fake_cache(folder)
    s = runtime.cache_summary(folder)
    assert {k: s[k] for k in expected} == expected and s["exists"] and s["path"] == str(folder)
    assert runtime.clear_cache(folder) == {"path": str(folder), "removed": 3, "bytes": 158}
    left = sorted(p.name for p in folder.iterdir())
    assert left == sorted(["notes.txt", f"jit_h-{HEX[:63]}-cache", "sub", f"jit_link-{HEX}-cache"])
    assert (folder / "sub" / f"jit_f-{HEX}-cache").exists()
    assert (tmp_path / f"outside-{HEX}-cache").read_text() == "target of a link"
    assert runtime.cache_summary(tmp_path / "missing") == {
        "path": str(tmp_path / "missing"), "exists": False, "entries": 0, "files": 0, "bytes": 0,
        "other_files": 0, "lock_file": False}
    assert runtime.clear_cache(tmp_path / "missing")["removed"] == 0


_CHILD = """
import json, sys
import jax, jax.numpy as jnp
import jturbo
from jturbo import runtime
events = []
jax.monitoring.register_event_listener(lambda e, **kw: events.append(e))
folder = runtime.enable_cache()
f = jax.jit(lambda x: jnp.sin(x) * 3.0 + jnp.cumsum(x))
y = float(f(jnp.arange(7.0)).sum())
print(json.dumps({"folder": str(folder), "y": y,
                  "hits": events.count("/jax/compilation_cache/cache_hits"),
                  "misses": events.count("/jax/compilation_cache/cache_misses")}))
"""


def test_a_second_process_loads_what_the_first_compiled(tmp_path):
    """Cold process: misses, entries written; warm process: the same program is a cache hit."""
    env = dict(os.environ, PYTHONPATH=str(REPO), JTURBO_CACHE_DIR=str(tmp_path / "c"))
    env.pop("JTURBO_NO_CACHE", None)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    runs = []
    for _ in range(2):
        p = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
    cold, warm = runs
    assert cold["folder"] == warm["folder"] == str(tmp_path / "c")
    assert cold["hits"] == 0 and cold["misses"] >= 1
    assert warm["hits"] >= 1 and warm["misses"] == 0
    assert cold["y"] == warm["y"]
    assert runtime.cache_summary(tmp_path / "c")["entries"] == cold["misses"]


# ---- the size bound of the cache (issue 28 item 4) ---------------------------------------------------------
@pytest.mark.parametrize("value, expected", [
    (None, 2 * 1024**3), ("1000", 1000), ("512M", 512 * 1024**2), ("2G", 2 * 1024**3), ("1.5k", 1536),
    ("64MiB", 64 * 1024**2), ("-1", -1), ("unlimited", -1)])
def test_max_bytes_from_the_environment(clean, value, expected):
    if value is not None:
        clean.setenv("JTURBO_CACHE_MAX_BYTES", value)
    assert runtime.max_cache_bytes() == expected


@pytest.mark.parametrize("value", ["lots", "0", "12 parsecs", "-5", "1T"])
def test_a_bad_max_bytes_is_a_clear_error_before_anything_changes(clean, tmp_path, value):
    clean.setenv("JTURBO_CACHE_MAX_BYTES", value)
    with pytest.raises(runtime.CacheSettingError, match="JTURBO_CACHE_MAX_BYTES"):
        runtime.enable_cache(tmp_path / "c")
    assert jax.config.jax_compilation_cache_dir is None and not (tmp_path / "c").exists()


def test_enable_sets_the_bound_where_jax_can_enforce_it(clean, tmp_path):
    clean.setenv("JTURBO_CACHE_MAX_BYTES", "300M")
    clean.setattr(runtime, "filelock_available", lambda: True)
    assert runtime.cache_bound() == (300 * 1024**2, "$JTURBO_CACHE_MAX_BYTES")
    assert runtime.enable_cache(tmp_path / "c") == tmp_path / "c"
    assert jax.config.jax_compilation_cache_max_size == 300 * 1024**2
    clean.setenv("JTURBO_CACHE_MAX_BYTES", "400M")  # a changed bound is applied by the next call
    assert runtime.enable_cache(tmp_path / "c") == tmp_path / "c"
    assert jax.config.jax_compilation_cache_max_size == 400 * 1024**2
    # without filelock JAX cannot bound the cache (it would refuse to compile): no bound, and the reason
    clean.setattr(runtime, "filelock_available", lambda: False)
    bound, why = runtime.cache_bound()
    assert bound == -1 and "filelock" in why
    assert runtime.enable_cache(tmp_path / "c") == tmp_path / "c"
    assert jax.config.jax_compilation_cache_max_size == -1


def test_the_lock_file_is_no_entry_and_survives_clear(tmp_path):
    folder = tmp_path / "cache"
    expected = _fake_cache(folder)
    (folder / ".lockfile").write_text("")
    s = runtime.cache_summary(folder)
    assert {k: s[k] for k in expected} == expected and s["lock_file"] is True
    assert runtime.clear_cache(folder)["removed"] == 3
    assert (folder / ".lockfile").exists()


_BOUNDED_CHILD = """
import json
import jax, jax.numpy as jnp
from jturbo import runtime
folder = runtime.enable_cache()
for k in range(3):
    jax.jit(lambda x, k=k: jnp.sin(x) * (k + 2.0))(jnp.arange(5.0)).block_until_ready()
print(json.dumps({"max": jax.config.jax_compilation_cache_max_size, **runtime.cache_summary(folder)}))
"""


def test_a_bounded_cache_in_a_real_process_keeps_its_lock_out_of_the_entries(tmp_path):
    """Where filelock is installed (a jturbo dependency): JAX bounds the cache and keeps its lock file."""
    pytest.importorskip("filelock")
    env = dict(os.environ, PYTHONPATH=str(REPO), JTURBO_CACHE_DIR=str(tmp_path / "c"),
               JTURBO_CACHE_MAX_BYTES="64M")
    env.pop("JTURBO_NO_CACHE", None)
    p = subprocess.run([sys.executable, "-c", _BOUNDED_CHILD], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout.strip().splitlines()[-1])
    assert d["max"] == 64 * 1024**2 and d["entries"] >= 3 and d["other_files"] == 0
    assert d["lock_file"] is True and d["bytes"] <= 64 * 1024**2
