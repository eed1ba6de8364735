"""A fixture body that keeps JAX's compilation-cache settings and :mod:`jturbo.runtime`'s state as they
were around a test that changes them (the test process's own cache, e.g. tests/fit_cache.py's, must
survive the test)."""

from __future__ import annotations

import contextlib

import jax

from jturbo import runtime

_OPTIONS = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
            "jax_persistent_cache_min_entry_size_bytes", "jax_compilation_cache_max_size")
_ENVS = (runtime.CACHE_ENV, *runtime.LEGACY_CACHE_ENVS, runtime.NO_CACHE_ENV, runtime.MAX_BYTES_ENV, "XDG_CACHE_HOME")


@contextlib.contextmanager
def pristine_cache(monkeypatch):
    """No jturbo cache variables set, no cache folder configured; everything restored afterwards."""
    from jax.experimental.compilation_cache import compilation_cache

    saved = {k: getattr(jax.config, k) for k in _OPTIONS}
    saved_state = dict(runtime._configured)
    for name in _ENVS:
        monkeypatch.delenv(name, raising=False)
    jax.config.update("jax_compilation_cache_dir", None)
    runtime._configured["folder"] = None
    try:
        yield
    finally:
        for k, v in saved.items():
            jax.config.update(k, v)
        runtime._configured.clear()
        runtime._configured.update(saved_state)
        compilation_cache.reset_cache()
