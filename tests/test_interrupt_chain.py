"""A signal raised inside a C callback reaches Python as a SystemError whose cause is the Interrupted
(seen in CI: SIGINT during `jturbo compare` became "SystemError: <function _ScalarMeta.__numpy_dtype__>
returned a result with an exception set" and was recorded as a failed ellipse fit, exit 0 instead of 130).
The lab's failure-recording paths re-raise it."""

from __future__ import annotations

import signal

import pytest

from jturbo.interrupts import Interrupted, interrupted_in, reraise_if_interrupted
from jturbo.lab import comparison


def _hidden(signum=signal.SIGINT) -> SystemError:
    try:
        try:
            raise Interrupted(signum)
        except Interrupted as i:
            raise SystemError("<function f> returned a result with an exception set") from i
    except SystemError as e:
        return e


def test_interrupted_found_through_cause_and_context():
    e = _hidden(signal.SIGTERM)
    assert isinstance(interrupted_in(e), Interrupted) and interrupted_in(e).signum == signal.SIGTERM
    try:  # implicit chaining (__context__) too
        try:
            raise Interrupted(signal.SIGINT)
        except Interrupted:
            raise ValueError("while handling")  # noqa: B904
    except ValueError as v:
        assert interrupted_in(v).signum == signal.SIGINT
    assert interrupted_in(ValueError("plain")) is None
    try:  # the Python API (no jturbo signal handler): Ctrl-C is a KeyboardInterrupt
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as k:
            raise SystemError("returned a result with an exception set") from k
    except SystemError as e:
        assert isinstance(interrupted_in(e), KeyboardInterrupt)
    reraise_if_interrupted(ValueError("plain"))  # no signal: nothing raised


def test_a_hidden_signal_is_not_recorded_as_a_failed_fit():
    with pytest.raises(Interrupted):
        comparison._message(_hidden())
    assert comparison._message(ValueError("bad\nsecond line")) == "ValueError: bad"
