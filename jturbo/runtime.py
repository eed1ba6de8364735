"""JAX's persistent compilation cache for jturbo: where it lives, switching it on, listing and clearing it.

A fresh Python process traces and compiles every jitted solver it runs (XLA:CPU compilation of a
Levenberg-Marquardt loop takes seconds). With the persistent cache on, a compiled executable is
written to a folder the first time (a *cold* run) and loaded from it by every later process (*warm*);
tracing and lowering still happen in every process, the XLA compilation does not.

Where the cache lives (first that applies):

1. the ``path`` given to :func:`enable_cache`;
2. ``$JTURBO_NO_CACHE`` set to ``1``/``yes``/``true``/``on``: no cache (nothing is written);
3. ``$JTURBO_CACHE_DIR`` (older names, still read: ``$JTURBO_JAX_CACHE``, ``$JTURBO_JAX_CACHE_DIR``);
   the value ``off`` (or ``0``, ``no``, ``none``, empty) disables the cache;
4. a folder the user already gave JAX (``jax.config.update("jax_compilation_cache_dir", ...)`` or
   ``$JAX_COMPILATION_CACHE_DIR``): kept as it is, with the user's own thresholds;
5. ``$XDG_CACHE_HOME/jturbo/jax``, i.e. ``~/.cache/jturbo/jax`` (:func:`default_cache_dir`).

Who switches it on: every ``jturbo`` command (once, in :func:`jturbo.cli.main`), :func:`jturbo.fit`
at its first call, and the lab's and fitting's worker processes. ``import jturbo`` alone writes
nothing and changes no JAX setting but float64 (:mod:`jturbo._config`). A script that wants the cache
for its own ``jax.jit`` code calls :func:`enable_cache` before its first compilation.

The cache folder is trusted code (JAX's warning: whoever can write to it can make your process run
what they put there); do not point it at a folder others can write to. Every compilation is stored,
however quick; ``jturbo cache info`` shows its size, ``jturbo cache clear`` deletes the cache entries
(:func:`clear_cache`).

Size bound. In a folder jturbo configures, the cache holds at most :data:`DEFAULT_MAX_BYTES` (2 GiB) of
compiled programs; ``$JTURBO_CACHE_MAX_BYTES`` changes the bound (bytes, or with a ``K``/``M``/``G``
suffix, powers of 1024; ``-1`` or ``unlimited``: no bound). Beyond it JAX deletes the least recently
used entries (``jax_compilation_cache_max_size``). JAX needs the ``filelock`` package for that (a jturbo
dependency): it then serialises the reads and writes of the cache with a lock file in the folder
(``.lockfile``, which ``jturbo cache info`` shows as the lock and never counts as an entry), which also
makes concurrent writers from several processes (the lab's and the fitting's worker pools) safe.
Without ``filelock`` installed the cache stays unbounded, as before, and :func:`cache_bound` says why.

Public JAX API only: ``jax.config`` options (``jax_compilation_cache_dir``,
``jax_persistent_cache_min_compile_time_secs = 0``, ``jax_persistent_cache_min_entry_size_bytes = -1``,
``jax_compilation_cache_max_size``) and ``jax.experimental.compilation_cache.compilation_cache.reset_cache``
(JAX decides once per process, at its first compilation, whether the cache is used; the reset makes it
decide again).
"""

from __future__ import annotations

import importlib.util
import os
import re
import sys
import tempfile
from pathlib import Path

from jturbo.errors import JturboError

#: the folder of the cache (see the module docstring for the order of precedence)
CACHE_ENV = "JTURBO_CACHE_DIR"
#: older names of :data:`CACHE_ENV`, still honoured (in this order, after it)
LEGACY_CACHE_ENVS = ("JTURBO_JAX_CACHE", "JTURBO_JAX_CACHE_DIR")
#: set to 1/yes/true/on: no persistent cache
NO_CACHE_ENV = "JTURBO_NO_CACHE"
#: the size bound of the cache [bytes] (module docstring)
MAX_BYTES_ENV = "JTURBO_CACHE_MAX_BYTES"
#: the bound without ``$JTURBO_CACHE_MAX_BYTES``: 2 GiB (a jturbo compare of every family on one map writes
#: about 60 MB; the bound keeps years of different maps and versions from filling a disk)
DEFAULT_MAX_BYTES = 2 * 1024**3
#: the lock file JAX's size-bounded cache keeps in the folder (jax/_src/lru_cache.py)
LOCK_FILE = ".lockfile"
_SUFFIX = {"": 1, "B": 1, "K": 1024, "KB": 1024, "KIB": 1024, "M": 1024**2, "MB": 1024**2, "MIB": 1024**2,
           "G": 1024**3, "GB": 1024**3, "GIB": 1024**3}


class CacheSettingError(JturboError, ValueError):
    """A cache setting (environment variable) has a value jturbo cannot use."""

_OFF = ("off", "0", "no", "none", "false", "")
_ON = ("1", "yes", "true", "on")

#: the files JAX's file cache writes (jax/_src/lru_cache.py): ``<name>-<sha256 hex>-cache`` (the
#: executable) and ``<name>-<sha256 hex>-atime`` (its last use)
CACHE_FILE = re.compile(r"^.+-[0-9a-f]{64}-(cache|atime)$")

#: the folder :func:`enable_cache` configured last in this process (None: not configured by jturbo)
_configured: dict = {"folder": None}


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/jturbo/jax`` (``~/.cache/jturbo/jax`` without ``$XDG_CACHE_HOME``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jturbo" / "jax"


def _env_folder() -> tuple[str | None, str | None]:
    """(value, variable name) of the first cache-folder variable that is set, else (None, None)."""
    for name in (CACHE_ENV, *LEGACY_CACHE_ENVS):
        value = os.environ.get(name)
        if value is not None:
            return value, name
    return None, None


def cache_location() -> tuple[Path | None, str]:
    """Where :func:`enable_cache` without a path would put the cache, without touching anything:
    ``(folder, source)``, folder None when the cache is disabled. ``source`` names what decided:
    ``"$JTURBO_NO_CACHE"``, ``"$JTURBO_CACHE_DIR"`` (or an older variable's name),
    ``"jax_compilation_cache_dir"`` (a folder the user gave JAX), ``"jturbo"`` (the folder
    :func:`enable_cache` set earlier in this process) or ``"default"`` (:func:`default_cache_dir`)."""
    import jax

    if os.environ.get(NO_CACHE_ENV, "").strip().lower() in _ON:
        return None, f"${NO_CACHE_ENV}"
    value, name = _env_folder()
    if value is not None:
        if value.strip().lower() in _OFF:
            return None, f"${name}"
        return Path(value).expanduser(), f"${name}"
    current = jax.config.jax_compilation_cache_dir
    if current:  # set by jturbo earlier in this process, or by the user (then theirs is kept)
        return Path(current), "jturbo" if Path(current) == _configured["folder"] else "jax_compilation_cache_dir"
    return default_cache_dir(), "default"


def max_cache_bytes() -> int:
    """The size bound of the cache [bytes] from ``$JTURBO_CACHE_MAX_BYTES`` (default :data:`DEFAULT_MAX_BYTES`;
    -1: no bound). A value that is not a whole number >= 1 (with an optional K/M/G suffix), -1 or
    ``unlimited`` raises :class:`CacheSettingError`."""
    raw = os.environ.get(MAX_BYTES_ENV)
    if raw is None or not raw.strip():
        return DEFAULT_MAX_BYTES
    text = raw.strip().upper()
    if text in ("-1", "UNLIMITED", "NONE", "OFF"):
        return -1
    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([KMG]?I?B?)", text)
    if m is None or m.group(2) not in _SUFFIX:
        raise CacheSettingError(f"${MAX_BYTES_ENV}={raw!r}: expected a size in bytes (e.g. 2147483648, 512M, 2G), "
                                "-1 or 'unlimited'")
    n = int(float(m.group(1)) * _SUFFIX[m.group(2)])
    if n < 1:
        raise CacheSettingError(f"${MAX_BYTES_ENV}={raw!r}: the size must be at least 1 byte (-1: no bound)")
    return n


def filelock_available() -> bool:
    """Whether the ``filelock`` package, which JAX needs for a size-bounded cache, is installed."""
    return importlib.util.find_spec("filelock") is not None


def cache_bound() -> tuple[int, str]:
    """``(bytes, why)``: the bound :func:`enable_cache` sets (-1: none) and where it comes from
    (``"default"``, ``"$JTURBO_CACHE_MAX_BYTES"``, or why there is none)."""
    n = max_cache_bytes()
    source = f"${MAX_BYTES_ENV}" if os.environ.get(MAX_BYTES_ENV, "").strip() else "default"
    if n == -1:
        return -1, f"no bound ({source})"
    if not filelock_available():
        return -1, "no bound: the filelock package is not installed (pip install filelock)"
    return n, source


def _warn(message: str) -> None:
    print(f"jturbo: warning: {message}", file=sys.stderr)


def enable_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Switch JAX's persistent compilation cache on for this process; return its folder, or None.

    ``path``: the folder (created if missing); without it the folder is chosen as the module docstring
    says (env variables, a folder already given to JAX, ``~/.cache/jturbo/jax``). In a folder jturbo
    chose, every compiled program is stored, however quick its compilation
    (``jax_persistent_cache_min_compile_time_secs = 0``, ``jax_persistent_cache_min_entry_size_bytes =
    -1``), and the folder holds at most :func:`cache_bound` bytes (``jax_compilation_cache_max_size``;
    a bad ``$JTURBO_CACHE_MAX_BYTES`` raises :class:`CacheSettingError` before anything changes). Returns None when the cache is disabled (``$JTURBO_NO_CACHE=1``, ``$JTURBO_CACHE_DIR=off``)
    or the folder cannot be created or written: then one warning line on stderr (only in the second
    case) and JAX's configuration is left as it was. Idempotent and cheap after the first call.
    Call it before the first compilation of a process; a later call also works (the cache applies to
    the compilations after it).
    """
    import jax

    if path is not None:
        folder, source = Path(path).expanduser(), "the cache folder"
    else:
        folder, source = cache_location()
        if folder is None:
            return None
        if source == "jax_compilation_cache_dir":  # the user's own JAX set-up: leave it as it is
            return folder
    bound, _ = cache_bound()
    if (_configured["folder"] == folder and jax.config.jax_compilation_cache_dir == str(folder)
            and jax.config.jax_compilation_cache_max_size == bound):
        return folder
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".jturbo-write-test.")  # the folder is writable
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        _warn(f"compilation cache off: {source} {folder} cannot be written ({e.strerror or e})")
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    jax.config.update("jax_compilation_cache_max_size", bound)
    from jax.experimental.compilation_cache import compilation_cache

    compilation_cache.reset_cache()  # JAX may have decided already (an earlier compilation): decide again
    _configured["folder"] = folder
    return folder


def cache_files(folder: str | os.PathLike) -> list[Path]:
    """The cache entries in ``folder``: regular files (not links) directly in it whose names JAX's file
    cache writes (:data:`CACHE_FILE`), sorted; [] for a folder that does not exist."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir()
                  if CACHE_FILE.match(p.name) and p.is_file() and not p.is_symlink())


def cache_summary(folder: str | os.PathLike) -> dict:
    """``{"path", "exists", "entries", "files", "bytes", "other_files", "lock_file"}`` of a cache folder:
    entries = compiled programs (``*-cache`` files), files/bytes = every cache file (executables and their
    access-time files), lock_file = whether JAX's lock file (:data:`LOCK_FILE`) is there (never an entry
    nor an other file), other_files = what else the folder holds (never touched by :func:`clear_cache`)."""
    folder = Path(folder)
    files = cache_files(folder)
    mine = set(files)
    lock = folder / LOCK_FILE
    has_lock = lock.is_file() and not lock.is_symlink()
    others = ([p for p in folder.iterdir() if p not in mine and not (has_lock and p == lock)]
              if folder.is_dir() else [])
    return {
        "path": str(folder),
        "exists": folder.is_dir(),
        "entries": sum(1 for p in files if p.name.endswith("-cache")),
        "files": len(files),
        "bytes": sum(p.stat().st_size for p in files),
        "other_files": len(others),
        "lock_file": has_lock,
    }


def clear_cache(folder: str | os.PathLike) -> dict:
    """Delete the cache files (:func:`cache_files`) in ``folder``, nothing else (other files, folders
    and links stay); the folder itself stays. Returns ``{"path", "removed", "bytes"}``."""
    removed, size = 0, 0
    for p in cache_files(folder):
        try:
            n = p.stat().st_size
            p.unlink()
        except FileNotFoundError:  # another process evicted or cleared it meanwhile
            continue
        removed += 1
        size += n
    return {"path": str(folder), "removed": removed, "bytes": size}
