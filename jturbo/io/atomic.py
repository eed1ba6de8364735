"""Atomic file output: write to a temporary file in the target folder, then move it into place.

A reader never sees a half-written file, and an interrupted write leaves the old file (if any) intact.
An existing file is never replaced unless ``overwrite=True``; without it the final step is a hard link
(``os.link``), which fails if the target appeared in the meantime, so the refusal is race-free where the
file system supports links (elsewhere it falls back to a check followed by ``os.replace``).
"""

from __future__ import annotations

import errno
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from jturbo.errors import JturboError


class OutputExistsError(JturboError, FileExistsError):
    """The output file exists and the caller did not ask to overwrite it (the command line reports it as
    "pass --force", :func:`jturbo.cli.main`)."""

    def __init__(self, path: Path):
        self.path = path
        super().__init__(f"{path} already exists (pass overwrite=True to replace it)")


def _default_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def check_output_path(path, *, overwrite: bool = False) -> Path:
    """Fail early (before any work) if ``path`` cannot be written: folder missing, a folder, or exists."""
    path = Path(path)
    parent = path.parent
    if not parent.is_dir():
        raise FileNotFoundError(errno.ENOENT, "output folder does not exist", str(parent))
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "output path is a folder", str(path))
    if path.exists() and not overwrite:
        raise OutputExistsError(path)
    return path


@contextmanager
def atomic_output(path, *, overwrite: bool = False) -> Iterator[Path]:
    """Context manager yielding a temporary path (same folder, same suffix) to write to.

    On normal exit the temporary file becomes ``path``; on an exception it is removed and ``path`` is
    untouched. Raises :class:`OutputExistsError` if ``path`` exists and ``overwrite`` is false.
    """
    path = check_output_path(path, overwrite=overwrite)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp" + path.suffix)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, _default_mode())
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise OutputExistsError(path) from None
            except OSError:  # no hard links on this file system
                if path.exists():
                    raise OutputExistsError(path) from None
                os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically; return ``Path(path)``."""
    with atomic_output(path, overwrite=overwrite) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)
