"""The ``jturbo`` command line: ``jturbo <command> ...``.

Each command is a module ``jturbo.cli.<name>`` with ``register(subparsers)``, which adds its parser and
sets ``handler`` (a function ``args -> exit code``). Adding a command = one module + one entry in
:data:`_COMMANDS`. Errors jturbo raises on purpose (:class:`~jturbo.errors.JturboError`, e.g. a
malformed map) and file-system errors are printed as ``jturbo: error: <message>`` on stderr with exit
code 2 and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from jturbo import __version__
from jturbo.errors import JturboError

#: command modules, in the order ``jturbo --help`` lists them
_COMMANDS = ("info", "plot", "convert", "families", "fit", "wiebe", "compare", "actuator", "import")
#: command -> module name, where the command is a Python keyword
_MODULES = {"import": "import_"}

EXIT_OK = 0
EXIT_ERROR = 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jturbo",
        description="Turbocharger map lab: inspect, plot and convert compressor and turbine maps.",
    )
    parser.add_argument("--version", action="version", version=f"jturbo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _COMMANDS:
        importlib.import_module(f"{__name__}.{_MODULES.get(name, name)}").register(sub)
    return parser


def _os_message(e: OSError) -> str:
    if e.filename is not None and e.strerror:
        return f"{e.filename}: {e.strerror}"
    return str(e)


def error(message: str) -> int:
    print(f"jturbo: error: {message}", file=sys.stderr)
    return EXIT_ERROR


def main(argv: list[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: --help / --version (0) or a usage error (2, already printed)
        return e.code if isinstance(e.code, int) else EXIT_ERROR
    try:
        return int(args.handler(args))
    except JturboError as e:
        return error(str(e))
    except OSError as e:  # FileNotFoundError, PermissionError, IsADirectoryError, ...
        return error(_os_message(e))


def console_main() -> None:
    """Entry point of the installed ``jturbo`` script and of ``python -m jturbo``: :func:`main` on
    ``sys.argv[1:]``, then exit with its code without the interpreter's teardown, which takes 0.5-1 s
    once JAX has loaded compiled programs. Safe because a command returns only after every file it wrote
    is closed (atomic writes) and its helper processes are shut down and collected; logging, stdout and
    stderr are flushed here. An exception escaping :func:`main` (a bug) takes the normal way out, with
    its traceback."""
    import gc
    import logging

    code = main(sys.argv[1:])
    gc.collect()  # finalizers of closed pools and files (multiprocessing's semaphores among them)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken pipe: nothing more can be written to it
            pass
    os._exit(code if isinstance(code, int) else EXIT_ERROR)
