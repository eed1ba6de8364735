"""pytest plugin: where each test's time goes in JAX (tracing, lowering, XLA compilation, cache loads) and
which programs it lowers, to find what the suite compiles more than once.

Active only when ``JTURBO_COMPILE_PROFILE`` names a folder; each pytest process (an xdist worker or the
only process) appends one JSON line per test to ``<folder>/<worker>.jsonl``::

    {"test": nodeid, "worker": "gw0", "wall_s": 12.3, "trace_s": ..., "lower_s": ..., "compile_s": ...,
     "cache_load_s": ..., "hits": 3, "misses": 5, "programs": [["jit_solve", "3f2a9c1b"], ...]}

``programs`` are the (module name, hash of the argument shapes and dtypes) pairs JAX lowered during the
test (a persistent-cache hit is lowered too; only the XLA compilation is skipped); ``compiled`` the
(name, seconds) of each backend compilation (a cache load included). The same pair lowered
twice in one process is a re-trace: a jitted function built anew per call, or a program released by
:func:`jturbo.program_memory.release_if_near_limit` (counted as ``releases``).

Used as ``python -m pytest -p compile_profile_plugin`` with ``tools/`` on ``PYTHONPATH``; read with
``python tools/compile_profile.py FOLDER``. Test-tooling only.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from pathlib import Path

FOLDER = os.environ.get("JTURBO_COMPILE_PROFILE")

_acc: dict[str, float] = {}
_n: dict[str, int] = {}
_programs: list[list[str]] = []
_compiled: list[list] = []
_releases = [0]


class _Lowered(logging.Handler):
    def emit(self, record):
        msg = record.msg
        if isinstance(msg, str) and msg.startswith("Compiling %s with global shapes"):
            name, avals = record.args[0], record.args[1]
            _programs.append([str(name), hashlib.sha1(repr(avals).encode()).hexdigest()[:8]])


class _Released(logging.Handler):
    def emit(self, record):
        if "releas" in record.getMessage().lower():
            _releases[0] += 1


def pytest_configure(config):
    if not FOLDER:
        return
    from jax import monitoring

    def duration(event, secs, **kw):
        _acc[event] = _acc.get(event, 0.0) + secs
        if event == "/jax/core/compile/backend_compile_duration":
            _compiled.append([str(kw.get("fun_name")), round(secs, 3)])

    monitoring.register_event_duration_secs_listener(duration)
    monitoring.register_event_listener(lambda event, **kw: _n.__setitem__(event, _n.get(event, 0) + 1))
    pxla = logging.getLogger("jax._src.interpreters.pxla")
    pxla.setLevel(logging.DEBUG)
    pxla.propagate = False
    pxla.addHandler(_Lowered())
    jlog = logging.getLogger("jturbo")
    jlog.setLevel(min(jlog.level or logging.INFO, logging.INFO))
    jlog.addHandler(_Released())


def _snapshot():
    return dict(_acc), dict(_n), len(_programs), _releases[0], len(_compiled)


def pytest_runtest_protocol(item, nextitem):
    if not FOLDER:
        return None
    item._profile_start = (time.perf_counter(), _snapshot())
    return None


def pytest_runtest_makereport(item, call):
    if not FOLDER or call.when != "teardown" or not hasattr(item, "_profile_start"):
        return
    t0, (acc0, n0, p0, r0, c0) = item._profile_start
    d = lambda key: _acc.get(key, 0.0) - acc0.get(key, 0.0)  # noqa: E731
    c = lambda key: _n.get(key, 0) - n0.get(key, 0)  # noqa: E731
    load = d("/jax/compilation_cache/cache_retrieval_time_sec")
    row = {"test": item.nodeid, "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"),
           "wall_s": round(time.perf_counter() - t0, 3),
           "trace_s": round(d("/jax/core/compile/jaxpr_trace_duration"), 3),
           "lower_s": round(d("/jax/core/compile/jaxpr_to_mlir_module_duration"), 3),
           "compile_s": round(d("/jax/core/compile/backend_compile_duration") - load, 3),
           "cache_load_s": round(load, 3),
           "hits": c("/jax/compilation_cache/cache_hits"), "misses": c("/jax/compilation_cache/cache_misses"),
           "releases": _releases[0] - r0, "programs": _programs[p0:],
           "compiled": _compiled[c0:]}
    folder = Path(FOLDER)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"{row['worker']}.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")
