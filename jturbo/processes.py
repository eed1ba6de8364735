"""The one process pool of jturbo: spawned JAX worker processes with the same hygiene everywhere.

Used by the fitting's :class:`jturbo.fitting.pool.FitPool` (a batch of fits cut into shards) and by the lab's
parallel comparison (:mod:`jturbo.lab.parallel`). Why processes and not threads: tracing is single-threaded
Python, and two XLA:CPU executions at once in one process can deadlock on 2 cores. Why *spawn*: JAX is not
fork-safe; every worker is a fresh interpreter that imports jturbo (float64) and JAX itself.

What every worker of :func:`spawn_executor` does, before the caller's own ``initializer``:

- ignores SIGINT (Ctrl-C reaches the whole process group; the parent handles it and stops the workers);
- watches its parent (:func:`watch_parent`) and exits at once when the parent is gone, even after a SIGKILL
  of the parent (a worker blocked on the pool's pipe would otherwise wait forever, holding memory);
- switches on the parent's persistent compilation cache (:func:`jturbo.runtime.enable_cache`, so that what
  one process compiled the others load);
- exits without the interpreter's teardown (:func:`exit_now`, ~0.6 s with JAX loaded, which the parent
  would wait for).

:func:`stop_executor` with ``kill=True`` (an error or a signal on the way out) terminates the workers and
waits until they are gone. :func:`cap_workers` caps a requested worker count by the usable cores and the
available memory (:data:`WORKER_MEMORY_BYTES` per worker).
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

from jturbo.resources import available_memory_bytes

#: seconds between two looks of a worker at its parent process
PARENT_POLL_S = 0.25
#: resident memory of one worker process once it has imported JAX and fitted (GT35V, measured ~0.3-0.5 GB)
WORKER_MEMORY_BYTES = 500 * 1024**2


def watch_parent(parent_pid: int) -> threading.Thread:
    """A daemon thread that ends this worker at once when its parent process is gone (killed, even by
    SIGKILL): otherwise a worker blocked on the pool's pipe would wait forever (it holds the pipe's write
    end itself, so it never sees end-of-file), holding its memory and the inherited stdout open."""

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(PARENT_POLL_S)

    t = threading.Thread(target=watch, name="jturbo-parent-watch", daemon=True)
    t.start()
    return t


def exit_now():
    """A worker's last act: exit without the interpreter's teardown (with JAX loaded it takes ~0.6 s,
    which the parent waits for). Safe here: results went back through the pool's pipe synchronously,
    a worker writes files only atomically inside its tasks, and stdout/stderr are flushed."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed stream has nothing to flush
            pass
    os._exit(0)


def init_worker(cache_dir: str | None, parent_pid: int | None, initializer=None, initargs: tuple = ()) -> None:
    """The initializer of every worker of :func:`spawn_executor` (see the module docstring), then
    ``initializer(*initargs)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        watch_parent(parent_pid)
    if cache_dir:
        from jturbo.runtime import enable_cache

        enable_cache(cache_dir)
    if initializer is not None:
        initializer(*initargs)
    import jax  # noqa: F401  (its exit handlers are registered before ours, so ours runs first)

    atexit.register(exit_now)


def current_cache_dir() -> str | None:
    """The persistent compilation cache folder of this process (None when off)."""
    import jax

    return jax.config.jax_compilation_cache_dir or None


def spawn_executor(workers: int, *, cache_dir: str | None = None, initializer=None, initargs: tuple = (),
                   watch: bool = True) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes (:func:`init_worker` in each). ``cache_dir``: the
    persistent compilation cache of the workers (None: this process' own, :func:`current_cache_dir`;
    ``""``: none). ``initializer(*initargs)``: the caller's own set-up, run after the common one; a
    module-level function (it travels by reference). ``watch``: the workers exit when this process dies."""
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    folder = current_cache_dir() if cache_dir is None else (cache_dir or None)
    return ProcessPoolExecutor(max_workers=int(workers), mp_context=multiprocessing.get_context("spawn"),
                               initializer=init_worker,
                               initargs=(folder, os.getpid() if watch else None, initializer, tuple(initargs)))


def stop_executor(executor: ProcessPoolExecutor | None, *, kill: bool = False, timeout_s: float = 5.0) -> None:
    """Shut ``executor`` down. ``kill=False``: wait for the running tasks (queued ones are cancelled).
    ``kill=True`` (an error or a signal on the way out): terminate the worker processes now (SIGTERM,
    then SIGKILL after ``timeout_s``) and wait until they are gone, so that none outlives this process."""
    if executor is None:
        return
    if not kill:
        executor.shutdown(wait=True, cancel_futures=True)
        return
    procs = list((getattr(executor, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.terminate()
        except (OSError, ValueError, AttributeError):
            pass
    for p in procs:
        try:
            p.join(timeout_s)
            if p.is_alive():
                p.kill()
                p.join(timeout_s)
        except (OSError, ValueError, AssertionError, AttributeError):
            pass
    try:  # the pool's manager thread sees the dead workers and closes the queues; wait for it, so that
        # their semaphores are released (else the resource tracker warns of "leaked semaphore objects")
        executor.shutdown(wait=True, cancel_futures=True)
    except Exception:  # noqa: BLE001 - a pool whose workers were killed may complain; they are gone
        pass


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask; else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def cap_workers(requested: int, *, cores: int | None = None, memory_bytes: int | None = -1) -> tuple[int, str | None]:
    """``(workers, why)``: ``requested`` capped by the usable CPU cores and by the available memory at
    :data:`WORKER_MEMORY_BYTES` per worker (at least 1); ``why`` says what capped it, None when nothing
    did. ``cores``/``memory_bytes`` default to this machine's (``memory_bytes=None``: unknown, no cap)."""
    cores = usable_cores() if cores is None else int(cores)
    memory = available_memory_bytes() if memory_bytes == -1 else memory_bytes
    by_memory = None if memory is None else max(1, int(memory // WORKER_MEMORY_BYTES))
    n = max(1, min(int(requested), cores, by_memory if by_memory is not None else int(requested)))
    if n >= requested:
        return int(requested), None
    mem = "" if memory is None else (f", {memory / 1024**3:.1f} GB available memory at about "
                                     f"{WORKER_MEMORY_BYTES / 1024**3:.1f} GB per worker")
    return n, f"{cores} usable CPU core{'s' if cores != 1 else ''}{mem}"
