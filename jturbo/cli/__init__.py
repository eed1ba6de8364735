"""The ``jturbo`` command line: ``jturbo <command> ...``.

Each command is a module ``jturbo.cli.<name>`` with ``register(subparsers)``, which adds its parser and
sets ``handler`` (a function ``args -> exit code``). Adding a command = one module + one entry in
:data:`_COMMANDS`. Errors jturbo raises on purpose (:class:`~jturbo.errors.JturboError`, e.g. a
malformed map) and file-system errors are printed as ``jturbo: error: <message>`` on stderr with exit
code 2 and no traceback.

Signals: during a command SIGINT (Ctrl-C) and SIGTERM raise :class:`jturbo.interrupts.Interrupted`;
the command stops its helper processes and removes its temporary folders on the way out, then
``jturbo: interrupted (SIGINT)`` is printed (one line, no traceback) and the exit code is 130 (SIGINT)
or 143 (SIGTERM).

Every command but ``jturbo cache`` first switches JAX's persistent compilation cache on
(:func:`jturbo.runtime.enable_cache`; ``~/.cache/jturbo/jax``, ``JTURBO_NO_CACHE=1`` disables it).

``--json``: the JSON object is the only thing on stdout. For the time of the command file descriptor 1
points at stderr, so whatever a C library prints (LAPACK's ``** On entry to DLASCL ...``, XLA logs) goes
to stderr; Python's ``sys.stdout`` writes to a duplicate of the real stdout.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from jturbo import __version__
from jturbo.errors import JturboError

#: command modules, in the order ``jturbo --help`` lists them
_COMMANDS = ("info", "plot", "convert", "families", "fit", "wiebe", "compare", "actuator", "import", "mvem",
             "cycle", "engine", "optimize", "cache")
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
    from jturbo.interrupts import Interrupted, handle_signals, signal_name

    with handle_signals():
        try:
            parser = build_parser()
            try:
                args = parser.parse_args(argv)
            except SystemExit as e:  # argparse: --help / --version (0) or a usage error (2, already printed)
                return e.code if isinstance(e.code, int) else EXIT_ERROR
            restore = _route_native_stdout() if getattr(args, "json", False) else None
            try:
                return _run(args)
            finally:
                if restore is not None:
                    restore()
        except Interrupted as e:
            return _interrupted(signal_name(e.signum), e.exit_code)
        except KeyboardInterrupt:  # SIGINT before the handlers were installed, or outside the main thread
            return _interrupted("SIGINT", 128 + 2)


def _run(args) -> int:
    from jturbo.io.atomic import OutputExistsError

    if getattr(args, "compile_cache", True):  # every command but `jturbo cache` (jturbo.runtime)
        from jturbo.runtime import enable_cache

        enable_cache()
    try:
        return int(args.handler(args))
    except OutputExistsError as e:  # the Python API's message says overwrite=True; here it is --force
        return error(f"{e.path} already exists (pass --force to replace it)")
    except JturboError as e:
        return error(str(e))
    except OSError as e:  # FileNotFoundError, PermissionError, IsADirectoryError, ...
        return error(_os_message(e))


def _interrupted(name: str, code: int) -> int:
    try:
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    print(f"jturbo: interrupted ({name})", file=sys.stderr)
    return code


def _route_native_stdout():
    """Point file descriptor 1 at stderr and ``sys.stdout`` at a duplicate of the real stdout (module
    docstring); return the function that undoes it, or None when ``sys.stdout`` is not fd 1 (e.g. a test
    capturing it) and nothing was changed."""
    try:
        if sys.stdout.fileno() != 1:
            return None
        sys.stdout.flush()
        saved = os.dup(1)
    except (AttributeError, OSError, ValueError):
        return None
    try:
        os.dup2(2, 1)
    except OSError:
        os.close(saved)
        return None
    old = sys.stdout
    json_out = os.fdopen(saved, "w", encoding=old.encoding or "utf-8", errors=old.errors or "strict",
                         newline=None)
    sys.stdout = json_out

    def restore():
        try:
            json_out.flush()
        except (OSError, ValueError):
            pass
        try:
            os.dup2(saved, 1)
        except OSError:
            pass
        sys.stdout = old
        try:
            json_out.close()
        except (OSError, ValueError):
            pass

    return restore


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
