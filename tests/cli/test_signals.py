"""Issue 18 items 8, 9 and the real race of item 2, on ``python -m jturbo`` subprocesses.

* SIGTERM / SIGINT mid-run of ``jturbo compare``: exit 143 / 130, one line ``jturbo: interrupted
  (SIG...)``, no traceback, the helper process gone, no temporary folder, the existing DIR (a folder
  jturbo wrote, replaced with --force) intact. SIGKILL of the parent: the helper exits by itself, and a
  caller reading the output is not left hanging (the old helper kept stdout open forever).
* Two ``compare`` runs on one ``--out`` at once: exactly one succeeds; the other fails naming where its
  results went (or, if it came second to the check, that DIR exists), and nothing is lost.
* ``--json`` with native code writing to file descriptor 1 during the fit: stdout is one JSON object.

Each subprocess pays JAX's start-up (~5-15 s here); the compiled solvers come from the persistent
cache the other CLI tests use. Kept to tiny runs: GT35V, few families, ``--no-figures``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import psutil
import pytest
from testpaths import CANONICAL, JAX_CACHE, REPO

from jturbo.io import output_folder as of

GT35V = CANONICAL / "gt35v_compressor.csv"
CACHE = JAX_CACHE


def env():
    e = dict(os.environ, JTURBO_JAX_CACHE=str(CACHE), PYTHONPATH=str(REPO))
    e.pop("PYTHONFAULTHANDLER", None)
    return e


def default_signals():
    """In the child before exec: SIGINT/SIGTERM at their defaults (a shell may start this test run with
    SIGINT ignored, and an ignored signal stays ignored, in jturbo as in Python)."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_DFL)


def start(argv, cwd) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "jturbo", *map(str, argv)], cwd=cwd, env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_signals)


def wait_for_helper(proc: subprocess.Popen, timeout_s: float = 60.0) -> list[psutil.Process]:
    """The child processes of ``proc`` once its spawned helper (a ``spawn_main`` process) has started
    and had a moment to import; fails if ``proc`` ends first."""
    parent = psutil.Process(proc.pid)
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        assert proc.poll() is None, proc.communicate()
        kids = parent.children(recursive=True)
        if any("spawn_main" in " ".join(k.cmdline()) for k in kids if k.is_running()):
            time.sleep(3.0)  # mid-run: the helper imports, this process reads the map and fits
            return parent.children(recursive=True)
        time.sleep(0.2)
    raise AssertionError("the helper process did not start")


def gone(procs, timeout_s: float = 10.0) -> list[psutil.Process]:
    """Those of ``procs`` still running (not zombies) after ``timeout_s``."""
    t0 = time.monotonic()
    while True:
        alive = []
        for p in procs:
            try:
                if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                    alive.append(p)
            except psutil.NoSuchProcess:
                pass
        if not alive or time.monotonic() - t0 > timeout_s:
            return alive
        time.sleep(0.2)


COMPARE = ["compare", GT35V, "--families", "canova,ellipse,mls", "--protocols", "in_map,drop_lowest",
           "--no-figures"]


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_a_signal_mid_run_stops_everything_and_leaves_dir_intact(tmp_path, sig, code):
    out = tmp_path / "res"
    with of.output_folder(out, command="earlier run") as t:
        (t / "metrics.csv").write_text("earlier results\n")
    before = sorted(p.name for p in out.iterdir())
    proc = start([*COMPARE, "--out", out, "--force"], tmp_path)
    kids = wait_for_helper(proc)
    assert any(tmp.name.startswith(".res.tmp.") for tmp in tmp_path.iterdir())  # the run is writing
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr[-3000:]
    lines = [ln.strip() for ln in stderr.replace("\r", "\n").splitlines() if ln.strip()]
    assert lines[-1] == f"jturbo: interrupted ({sig.name})", stderr[-3000:]
    assert "Traceback" not in stderr and "leaked" not in stderr and stdout == ""
    assert not gone(kids), "a helper process outlived the command"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]  # no temporary folder left
    assert sorted(p.name for p in out.iterdir()) == before
    assert (out / "metrics.csv").read_text() == "earlier results\n"


def test_the_helper_exits_when_its_parent_is_killed(tmp_path):
    proc = start([*COMPARE, "--out", tmp_path / "res"], tmp_path)
    kids = wait_for_helper(proc)
    proc.kill()
    t0 = time.monotonic()
    proc.communicate(timeout=30)  # returns only once no process holds the pipes open
    assert time.monotonic() - t0 < 30
    assert not gone(kids), "a helper process outlived its killed parent"


def test_two_runs_on_one_out_never_lose_results(tmp_path):
    out = tmp_path / "res"
    argv = ["compare", GT35V, "--families", "canova", "--protocols", "in_map", "--no-figures", "--out", out,
            "--json"]
    procs = [start(argv, tmp_path), start(argv, tmp_path)]
    results = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], results
    ok = next(r for p, r in zip(procs, results) if p.returncode == 0)
    failed = next(r for p, r in zip(procs, results) if p.returncode == 2)
    assert json.loads(ok[0])["out"] == str(out) and (out / "metrics.csv").is_file()
    err = failed[1]
    assert failed[0] == "" and "Traceback" not in err
    kept = sorted(p for p in tmp_path.iterdir() if p.name.startswith("res.jturbo-"))
    if kept:  # the loser finished its work: its results are kept and named
        assert len(kept) == 1 and str(kept[0]) in err and "appeared while jturbo was running" in err, err
        assert (kept[0] / "metrics.csv").read_text() == (out / "metrics.csv").read_text()
    else:  # the loser came to the check after the winner had finished
        assert "exists and is not empty" in err
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left


def test_json_stdout_stays_one_object_when_native_code_writes_to_fd_1(tmp_path):
    """Item 9: LAPACK printed ``** On entry to DLASCL ...`` to stdout before the JSON. Here C's
    ``write(1, ...)`` (libc through ctypes) during the fit stands in for it."""
    script = f"""
import ctypes, sys
import jturbo.api as api
libc = ctypes.CDLL(None)
real_fit = api.fit
NOTE = b" ** On entry to DLASCL parameter number  4 had an illegal value\\n"

def fit(*a, **k):
    libc.write(1, NOTE, len(NOTE))
    return real_fit(*a, **k)

api.fit = fit
sys.argv = ["jturbo", "fit", {str(GT35V)!r}, "--family", "jensen_kristensen", "--json"]
from jturbo.cli import console_main
console_main()
"""
    r = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env(), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    obj = json.loads(r.stdout)  # one JSON object, nothing else
    assert obj["family"] == "jensen_kristensen" and obj["converged"] is True
    assert "On entry to DLASCL" in r.stderr  # routed to stderr, not lost
