"""Arguments and helpers shared by the CLI commands (loading the input map, output checks, warnings).

Result folders (``--out DIR`` of compare, fit, wiebe, actuator identify) are written by
:func:`jturbo.io.output_folder.output_folder`; single output files (``plot``, ``convert``) by
:func:`jturbo.io.atomic.atomic_output` after :func:`prepare_output`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from jturbo.data import sample_path
from jturbo.io import FORMATS, check_output_path, read_map
from jturbo.maps import KINDS


def add_input_arguments(p) -> None:
    """``[PATH] [--format F] [--kind K]``: the map to read (default: the bundled sample map)."""
    p.add_argument("path", nargs="?", metavar="PATH",
                   help="map file (canonical CSV or SAE text); default: the bundled GT35V sample map")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="input format (default: from the content, then the extension)")
    p.add_argument("--kind", choices=KINDS, default=None,
                   help="map kind, for files that do not state it")


def add_output_arguments(p, what: str) -> None:
    p.add_argument("--out", required=True, metavar="FILE", help=f"{what} to write")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")


def add_result_folder_arguments(p, contents: str) -> None:
    """``--out DIR [--force] [--json]`` of a command that writes a result folder holding ``contents``."""
    p.add_argument("--out", metavar="DIR", help=f"folder for {contents}, required")
    p.add_argument("--force", action="store_true",
                   help="replace DIR if it is a results folder jturbo wrote (nothing else is ever replaced)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a report")


def progress(command: str):
    """A ``say(message)`` that prints ``command [  12.3 s] message`` to stderr (time since this call)."""
    t0 = time.perf_counter()

    def say(message: str) -> None:
        print(f"{command} [{time.perf_counter() - t0:6.1f} s] {message}", file=sys.stderr, flush=True)

    return say


def input_path(args) -> Path:
    return Path(args.path) if args.path else sample_path()


def load(args):
    """``(map, path)`` for the command's input arguments; warnings go to stderr."""
    path = input_path(args)
    return read_map(path, format=args.format, kind=args.kind), path


def prepare_output(args) -> Path:
    """The ``--out`` path, its folder created; fails early if it exists and ``--force`` is not given."""
    out = Path(args.out)
    if out.parent != Path("") and not out.parent.exists():
        out.parent.mkdir(parents=True)
    return check_output_path(out, overwrite=args.force)


def command_line() -> str | None:
    """The command line of this process as a shell would read it (recorded in result folders)."""
    import shlex

    return "jturbo " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else None


def warn(message: str) -> None:
    print(f"jturbo: warning: {message}", file=sys.stderr)


def warn_all(m) -> None:
    for w in m.warnings:
        warn(w)
