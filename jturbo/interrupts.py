"""SIGINT and SIGTERM as one exception, :class:`Interrupted`, so that a command cleans up on the way out.

The command line (:func:`jturbo.cli.main`) installs :func:`handle_signals` for the time of one command:
SIGINT (Ctrl-C) and SIGTERM then raise :class:`Interrupted` in the main thread; every ``finally`` and
context manager on the way out runs (helper processes are stopped, temporary folders removed), and the
command line prints one line and exits with ``128 + signal number`` (130 for SIGINT, 143 for SIGTERM),
the shell convention for a process ended by a signal.

:func:`deferred` marks a short critical section (the final renames of an output folder, the clean-up of
a temporary folder): a signal arriving inside it is remembered and raised when the section ends, so the
section is never left half done. Without :func:`handle_signals` (the Python API) the sections change
nothing and Python's defaults apply.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)

_depth = 0
_pending: list[int] = []


class Interrupted(BaseException):
    """The process received SIGINT or SIGTERM (a BaseException, like KeyboardInterrupt: ``except
    Exception`` blocks do not swallow it)."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal_name(signum))

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def interrupted_in(exc: BaseException | None) -> BaseException | None:
    """The :class:`Interrupted` (or, without :func:`handle_signals`, the ``KeyboardInterrupt``) in ``exc``'s
    chain of causes and contexts, or None.

    A signal handler that raises while Python code runs inside a C call (e.g. NumPy calling back into a
    Python method of a JAX dtype) leaves that C function returning a result with an exception set, and
    CPython replaces the exception by a ``SystemError`` whose cause is the :class:`Interrupted`: an
    ``except Exception`` block that records a failure would swallow the signal."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (Interrupted, KeyboardInterrupt)):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def reraise_if_interrupted(exc: BaseException) -> None:
    """Raise the signal's exception hidden in ``exc``'s chain (:func:`interrupted_in`), if any; call it first
    in an ``except Exception`` block that records a failure instead of stopping."""
    hidden = interrupted_in(exc)
    if hidden is not None:
        raise hidden


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _handler(signum, frame):
    if _depth > 0:
        _pending.append(signum)
        return
    raise Interrupted(signum)


def _unraisable(hook):
    """A ``sys.unraisablehook``: Python runs signal handlers also inside garbage-collector callbacks and
    finalizers (JAX registers one), where a raised exception is printed and dropped. An
    :class:`Interrupted` dropped there is not lost: a moment later (from a timer thread, so that the
    handler does not run inside this hook again) the signal is sent again and raised at the next
    ordinary point of the main thread; nothing is printed."""
    def unraisable(u):
        if isinstance(u.exc_value, Interrupted):
            t = threading.Timer(0.02, os.kill, (os.getpid(), u.exc_value.signum))
            t.daemon = True
            t.start()
            return
        hook(u)

    return unraisable


@contextmanager
def handle_signals() -> Iterator[bool]:
    """Within the block SIGINT and SIGTERM raise :class:`Interrupted` (main thread only; elsewhere the
    block changes nothing and yields False). A signal ignored on entry (``nohup``, a background job of
    a shell without job control) stays ignored. The previous handlers are restored at the end."""
    if threading.current_thread() is not threading.main_thread():
        yield False
        return
    old = {s: signal.getsignal(s) for s in SIGNALS}
    old_hook = sys.unraisablehook
    sys.unraisablehook = _unraisable(old_hook)
    for s in SIGNALS:
        if old[s] is not signal.SIG_IGN:  # ignored on entry (nohup, a background job): stays ignored
            signal.signal(s, _handler)
    try:
        yield True
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        sys.unraisablehook = old_hook
        _pending.clear()


@contextmanager
def deferred() -> Iterator[None]:
    """A critical section: a SIGINT/SIGTERM arriving inside is raised (as :class:`Interrupted`) only when
    the outermost section ends (and only if no other exception is on its way out)."""
    global _depth
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
    if _depth == 0 and _pending:
        signum = _pending[0]
        _pending.clear()
        raise Interrupted(signum)
