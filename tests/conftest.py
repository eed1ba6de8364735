"""Shared test fixtures: where the repository's data copy lives, and the canonical maps."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import jturbo  # noqa: F401  (float64 on)
from jturbo.program_memory import release_if_near_limit

from testpaths import (  # noqa: F401  (re-exported for fixtures)
    CANONICAL,
    CANONICAL_MAPS,
    COMPRESSOR_MAPS,
    JAX_CACHE,
    REPO,
    TURBINE_MAPS,
    excluded_files,
    kind_of,
    skip_reason,
    skip_reason_for_error,
)

EXCLUDED = excluded_files()

# The suite's compiled programs go to testpaths.JAX_CACHE, not the user's ~/.cache/jturbo/jax:
# the lowest-precedence cache variable (jturbo.runtime), so a test that sets JTURBO_CACHE_DIR or
# JTURBO_JAX_CACHE itself still wins; subprocesses inherit it.
os.environ.setdefault("JTURBO_JAX_CACHE_DIR", str(JAX_CACHE))


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item, nextitem):
    """After each test: a worker that holds 40 % of the process's memory-map limit drops JAX's compiled
    programs (jturbo.program_memory). XLA:CPU maps every kernel of a compiled program separately; an xdist
    worker that ran a few hundred tests reached Linux's 65 530 mappings and died in XLA (segfault or abort
    while compiling, docs/notes/2026-12-22-xla-crash.md)."""
    release_if_near_limit(0.4)


@pytest.fixture(scope="session")
def gt35v_path() -> Path:
    return CANONICAL / "gt35v_compressor.csv"


def pytest_collection_modifyitems(items):
    """A test parametrised with a data file left out of the repository for its licence skips, naming why."""
    if not EXCLUDED:
        return
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        for value in params.values():
            if reason := skip_reason(value, EXCLUDED):
                item.add_marker(pytest.mark.skip(reason=reason))
                break


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A test that fails because it needs a left-out data file (an OSError on it, or its path in the test's
    captured output, as the CLI's one-line error) is reported as skipped with the reason."""
    outcome = yield
    report = outcome.get_result()
    if EXCLUDED and report.failed and call.excinfo is not None:
        reason = skip_reason_for_error(call.excinfo.value, EXCLUDED)
        if reason is None:  # e.g. the CLI turned the missing file into its one-line error and exit 2
            text = "".join(content for title, content in report.sections if title.startswith("Captured"))
            reason = next((skip_reason(p, EXCLUDED) for p in EXCLUDED if str(p) in text), None)
        if reason:
            report.outcome = "skipped"
            report.longrepr = (str(item.path), item.location[1] or 0, f"Skipped: {reason}")
