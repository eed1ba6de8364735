"""The one calibration of the multi-zone cycle to the shared hd_diesel trace, used by
tests/engine/test_calibrate.py (acceptance 6, the measured numbers, the fit's improvement, the synthetic
recovery started from it, the ``--calibrate`` output; all in that one module, so that one test process of
``--dist loadfile`` makes it). It is the most expensive computation of the suite (20 Levenberg-Marquardt steps, each a forward-mode Jacobian through the whole cycle), so it runs
once per test process (``functools.lru_cache``), through the CLI:

    jturbo cycle engine.csv --calibrate pressure_trace.csv --max-steps 20 --out DIR --json

which is :func:`jturbo.engine.calibrate.calibrate` on ``read_case(engine.csv, calibrating=True)`` with the
default constants and ``CycleConfig(n_pulses=1)`` - the call tests/engine/test_calibrate.py made itself before
(the case's operating_point.csv is the same file as its engine.csv).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import io
import json
import shutil
import tempfile
from pathlib import Path
from typing import NamedTuple

import pytest

from testpaths import ENGINE, JAX_CACHE

HD = ENGINE / "hd_diesel_6cyl_1500rpm"
MAX_STEPS = 20


def run_cycle_cli(argv):
    """``jturbo cycle ARGV`` in-process: (exit code, stdout, stderr); the compilation cache of the test suite."""
    from jturbo.cli import main

    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JTURBO_JAX_CACHE", str(JAX_CACHE))
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["cycle", *[str(a) for a in argv]])
    return code, out.getvalue(), err.getvalue()


class CliCalibration(NamedTuple):
    code: int
    stdout: str
    stderr: str
    out: Path  # the result folder
    obj: dict  # the --json object
    summary: dict  # summary.json


@functools.lru_cache(maxsize=1)
def cli_calibration() -> CliCalibration:
    """The calibration run (module docstring), once per process; its folder in a fresh temporary directory."""
    tmp = Path(tempfile.mkdtemp(prefix="jturbo-cycle-cal-"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    out = tmp / "cal"
    code, stdout, err = run_cycle_cli([HD / "engine.csv", "--calibrate", HD / "pressure_trace.csv", "--max-steps",
                                       MAX_STEPS, "--out", out, "--json"])
    if code not in (0, 1):
        raise AssertionError(f"jturbo cycle --calibrate failed with exit {code}: {err}")
    return CliCalibration(code, stdout, err, out, json.loads(stdout), json.loads((out / "summary.json").read_text()))
