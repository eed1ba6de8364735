"""The one writer of result folders (``--out DIR`` of ``compare``, ``fit``, ``wiebe``, ``actuator identify``).

Rule (the same for every command):

* Before any work the destination is checked: ``DIR`` is not the current folder, one of its parents or a
  mount point; it does not exist, or is an empty folder, or -- only with ``force`` -- is a folder jturbo
  itself wrote, recognised by its marker file :data:`MARKER` (command, version, time and the list of the
  files jturbo wrote). ``force`` is refused when ``DIR`` holds anything not in that list, and whenever an
  input file of the run lies inside ``DIR``. The parent folder must exist or be creatable and writable:
  the temporary folder is created there at once, which proves it.
* The command writes into a temporary sibling ``.NAME.tmp.<random>`` (:func:`output_folder` yields it).
* At the end the marker is written and the folder is renamed into place without ever replacing a folder
  that appeared meanwhile: ``renameat2(RENAME_NOREPLACE)`` on Linux; elsewhere, or on file systems without
  it, ``mkdir(DIR)`` (exclusive) followed by ``rename`` onto that empty folder, which fails if anything
  was put into it meanwhile. An empty ``DIR`` the user gave is replaced by ``rename``, which POSIX allows
  only while it is still empty. If ``DIR`` appeared (another run with the same ``--out``), nothing is
  replaced: the finished folder is kept as the visible sibling ``NAME.jturbo-N`` and
  :class:`OutputFolderRaceError` says so.
* ``force``: the conditions are checked again at the moment of the move; the old folder is renamed aside
  (into a hidden ``.NAME.old.<random>``), checked once more there (only the files of its marker), the new one
  renamed into place (no-replace), then only the files the old marker lists are deleted; on a failure the
  old folder is put back.
* On an exception (also :class:`jturbo.interrupts.Interrupted`, i.e. SIGINT/SIGTERM under the command
  line) the temporary folder and any parent folders created for it are removed; ``DIR`` is untouched.
  The renames and the clean-up run as :func:`jturbo.interrupts.deferred` sections.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import datetime
import errno
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from jturbo.errors import JturboError
from jturbo.interrupts import deferred

#: marker file jturbo writes into every result folder (hidden; lists what jturbo wrote there)
MARKER = ".jturbo-output.json"
MARKER_FORMAT = 1


class OutputFolderError(JturboError):
    """The destination folder cannot be used (checked before the work, or again at the final move)."""


class OutputFolderRaceError(OutputFolderError):
    """``DIR`` appeared (or changed) while the command ran; the finished results were kept in ``kept``."""

    def __init__(self, message: str, kept: Path | None):
        self.kept = kept
        super().__init__(message)


@dataclass
class Destination:
    """What :func:`check_destination` found at ``path``: ``state`` "new", "empty" or "jturbo" (a folder
    jturbo wrote, only with force); ``files``: the files of its marker (relative, POSIX)."""

    path: Path
    state: str
    files: frozenset = field(default_factory=frozenset)


def _abspath(p) -> Path:
    return Path(os.path.abspath(os.fspath(p)))


def _contents(folder: Path) -> list[str]:
    """Every file, link and folder below ``folder`` (relative POSIX paths; links not followed)."""
    out = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        rel = Path(root).relative_to(folder)
        for d in dirs:
            out.append((rel / d).as_posix() + "/")
        for f in files:
            out.append((rel / f).as_posix())
    return sorted(out)


def read_marker(folder) -> dict | None:
    """The parsed marker of ``folder``, or None when it has none (or not a valid one)."""
    try:
        d = json.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(d, dict) or d.get("jturbo_output") != MARKER_FORMAT or not isinstance(d.get("files"), list):
        return None
    if not all(isinstance(f, str) for f in d["files"]):
        return None
    return d


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
        return True
    except ValueError:
        return False


def _foreign(folder: Path, listed: frozenset) -> list[str]:
    """Entries of ``folder`` that its marker does not list (folders count as listed when they hold
    listed files)."""
    dirs = {str(Path(f).parent.as_posix()) + "/" for f in listed}
    dirs |= {d for f in list(dirs) for d in _parents_of(f)}
    return [e for e in _contents(folder) if e != MARKER and e not in listed and e not in dirs]


def _parents_of(d: str) -> list[str]:
    parts = d.rstrip("/").split("/")
    return ["/".join(parts[:i]) + "/" for i in range(1, len(parts))]


def check_destination(path, *, force: bool = False, inputs: Iterable = (), option: str = "--out") -> Destination:
    """Check ``path`` against the rule of the module docstring; raise :class:`OutputFolderError` with
    the reason, else return what is there. ``inputs``: the run's input files (never inside ``path``
    when it exists); ``option``: how the message names the destination."""
    raw = os.fspath(path)
    if not raw.strip():
        raise OutputFolderError(f"{option}: empty folder name")
    p = Path(raw)
    ab = _abspath(p)
    real = p.resolve()
    cwd = Path.cwd().resolve()
    if ab.name in ("", ".", "..") or real == cwd or _inside(cwd, real):
        raise OutputFolderError(f"{option} {raw}: is the current folder or one of its parents; "
                                "give a new folder for the results")
    if p.is_symlink():
        raise OutputFolderError(f"{option} {raw}: is a symbolic link; give a new folder for the results")
    for f in inputs:
        if f is not None and _inside(Path(f).resolve(), real):
            raise OutputFolderError(f"{option} {raw}: the input file {f} lies inside it; "
                                    "give a folder that holds none of the inputs")
    if p.exists():
        if not p.is_dir():
            raise OutputFolderError(f"{option} {raw}: exists and is not a folder")
        if os.path.ismount(p):
            raise OutputFolderError(f"{option} {raw}: is a mount point; give a new folder inside it")
        entries = _contents(p)
        if not entries:
            return Destination(p, "empty")
        if not force:
            raise OutputFolderError(f"{option} {raw}: exists and is not empty (--force replaces a folder "
                                    "that jturbo wrote; give a new or empty folder)")
        marker = read_marker(p)
        if marker is None:
            raise OutputFolderError(f"{option} {raw}: --force replaces only a folder that jturbo wrote, and "
                                    f"this one has no {MARKER}: nothing was changed; remove it yourself or "
                                    "give a new folder")
        listed = frozenset(marker["files"])
        foreign = _foreign(p, listed)
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise OutputFolderError(f"{option} {raw}: holds files jturbo did not write ({shown}): --force "
                                    "replaces only what jturbo wrote; nothing was changed")
        return Destination(p, "jturbo", listed)
    parent = ab.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputFolderError(f"{option} {raw}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputFolderError(f"{option} {raw}: the folder {parent} is not writable")
    return Destination(p, "new")


# -- no-replace rename ---------------------------------------------------------------------------------

_AT_FDCWD = -100
_RENAME_NOREPLACE = 1
_renameat2 = None
_renameat2_looked_up = False


def _libc_renameat2():
    global _renameat2, _renameat2_looked_up
    if not _renameat2_looked_up:
        _renameat2_looked_up = True
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            fn = libc.renameat2
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (OSError, AttributeError):
            _renameat2 = None
    return _renameat2


def rename_noreplace(src, dst) -> None:
    """Rename ``src`` to ``dst``; raise :class:`FileExistsError` if ``dst`` exists (never replaced).

    Linux: ``renameat2(RENAME_NOREPLACE)``. Elsewhere (or where the file system lacks it), for a folder
    ``src``: ``mkdir(dst)`` (exclusive) then ``rename(src, dst)`` onto that empty folder, which fails
    (and that empty folder is removed again) if anything was put into it meanwhile."""
    s, d = os.fsencode(os.fspath(src)), os.fsencode(os.fspath(dst))
    fn = _libc_renameat2()
    if fn is not None:
        if fn(_AT_FDCWD, s, _AT_FDCWD, d, _RENAME_NOREPLACE) == 0:
            return
        e = ctypes.get_errno()
        if e not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
            raise OSError(e, os.strerror(e), os.fspath(dst))
    if not os.path.isdir(src):
        os.link(src, dst)  # fails if dst exists
        os.unlink(src)
        return
    os.mkdir(dst)  # FileExistsError if it appeared
    try:
        os.rename(src, dst)
    except OSError as e:
        try:
            os.rmdir(dst)
        except OSError:
            pass
        raise FileExistsError(errno.EEXIST, "appeared while being replaced", os.fspath(dst)) from e


_RACE_ERRNOS = (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR, errno.EISDIR, errno.EBUSY)


def _keep(tmp: Path, out: Path) -> Path | None:
    """Rename the finished ``tmp`` to the first free visible sibling ``NAME.jturbo-N``."""
    for n in range(1, 10000):
        cand = out.parent / f"{out.name}.jturbo-{n}"
        try:
            rename_noreplace(tmp, cand)
            return cand
        except FileExistsError:
            continue
        except OSError as e:
            if e.errno in _RACE_ERRNOS:
                continue
            return None
    return None


def _raced(tmp: Path, out: Path, why: str) -> OutputFolderRaceError:
    kept = _keep(tmp, out)
    where = f"the finished results are in {kept}" if kept is not None else f"the finished results are in {tmp}"
    return OutputFolderRaceError(f"{out} {why}; it was left untouched and {where}", kept if kept else tmp)


def _write_marker(folder: Path, command: str | None) -> None:
    from jturbo._config import __version__

    files = [e for e in _contents(folder) if not e.endswith("/")]
    d = {"jturbo_output": MARKER_FORMAT, "command": command, "version": __version__,
         "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), "files": files}
    with open(folder / MARKER, "w", encoding="utf-8", newline="\n") as f:
        f.write(json.dumps(d, indent=1) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _remove_listed(old: Path, listed: frozenset) -> list[str]:
    """Delete the files ``listed`` (and the marker) below ``old``, then its empty folders; return what
    was left (nothing, unless something unlisted was put there)."""
    for f in sorted(listed) + [MARKER]:
        rel = Path(f)
        if rel.is_absolute() or ".." in rel.parts:  # a hand-edited marker never reaches outside ``old``
            continue
        q = old / rel
        if q.is_symlink() or q.is_file():
            q.unlink()
    for root, dirs, _ in sorted(os.walk(old, topdown=False), key=lambda t: -len(t[0])):
        for d in dirs:
            try:
                os.rmdir(Path(root) / d)
            except OSError:
                pass
    try:
        os.rmdir(old)
    except OSError:
        return _contents(old)
    return []


def _put_back(old: Path, aside: Path, out: Path) -> str:
    """Move the folder set aside by ``--force`` back to ``out``; say where it is."""
    try:
        rename_noreplace(old, out)
        aside.rmdir()
        return f"{out} was put back unchanged"
    except OSError:
        return f"the old folder is in {old}"


def _commit(tmp: Path, dest: Destination, *, force: bool, inputs, option: str, command: str | None) -> None:
    out = dest.path
    _write_marker(tmp, command)
    os.chmod(tmp, 0o777 & ~_umask())
    try:  # the conditions again, as they are now
        now = check_destination(out, force=force, inputs=inputs, option=option)
    except OutputFolderError as e:
        if dest.state == "new":
            why = f"appeared while jturbo was running (another run with the same {option}?)"
        else:
            why = f"changed while jturbo was running ({str(e).removeprefix(f'{option} {out}: ')})"
        raise _raced(tmp, out, why) from None
    if now.state != "jturbo":
        try:
            if now.state == "empty":
                os.rename(tmp, out)  # POSIX: replaces a folder only while it is empty
            else:
                rename_noreplace(tmp, out)
        except OSError as e:
            if isinstance(e, FileExistsError) or e.errno in _RACE_ERRNOS:
                raise _raced(tmp, out, "appeared while jturbo was running (another run with the same "
                                       f"{option}?)") from None
            raise
        return
    # --force on a folder jturbo wrote: move it aside, check it there, move the new one in, delete the old
    aside = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old."))
    old = aside / out.name
    os.rename(out, old)
    marker = read_marker(old)
    foreign = None if marker is None else _foreign(old, frozenset(marker["files"]))
    if marker is None or foreign:
        put_back = _put_back(old, aside, out)
        raise _raced(tmp, out, f"changed while jturbo was running (it holds files jturbo did not write; "
                               f"{put_back})")
    try:
        rename_noreplace(tmp, out)
    except OSError:
        put_back = _put_back(old, aside, out)
        raise _raced(tmp, out, f"appeared while jturbo was replacing it ({put_back})") from None
    left = _remove_listed(old, frozenset(marker["files"]))
    if left:
        import warnings

        warnings.warn(f"the replaced folder kept files jturbo did not write; they are in {old}", stacklevel=3)
        return
    try:
        aside.rmdir()
    except OSError:
        pass


@contextmanager
def output_folder(path, *, force: bool = False, inputs: Iterable = (), command: str | None = None,
                  option: str = "--out") -> Iterator[Path]:
    """Check ``path`` (:func:`check_destination`), yield a new temporary sibling folder to write the
    results into, and on normal exit move it into place as ``path`` (module docstring). On an exception
    the temporary folder is removed and ``path`` untouched. ``command``: recorded in the marker."""
    inputs = [Path(f) for f in inputs if f is not None]
    dest = check_destination(path, force=force, inputs=inputs, option=option)
    out = dest.path
    parent = _abspath(out).parent
    created = []
    with deferred():
        q = parent
        missing = []
        while not q.exists():
            missing.append(q)
            q = q.parent
        for d in reversed(missing):
            try:
                os.mkdir(d)
            except FileExistsError:
                continue
            except OSError as e:
                _remove_dirs(created)
                raise OutputFolderError(f"{option} {out}: cannot create the folder {d} "
                                        f"({e.strerror or e})") from None
            created.append(d)
        try:
            tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out.name}.tmp."))
        except OSError as e:
            _remove_dirs(created)
            raise OutputFolderError(f"{option} {out}: cannot write into {parent} ({e.strerror or e})") from None
    try:
        yield tmp
    except BaseException:
        with deferred():
            shutil.rmtree(tmp, ignore_errors=True)
            _remove_dirs(created)
        raise
    try:
        with deferred():
            _commit(tmp, dest, force=force, inputs=inputs, option=option, command=command)
    except OutputFolderRaceError:  # the finished results were kept where the message says
        raise
    except BaseException:
        with deferred():
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        raise


def _remove_dirs(created: list[Path]) -> None:
    for d in reversed(created):
        try:
            os.rmdir(d)
        except OSError:
            break
