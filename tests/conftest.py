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


#: test files that compile the same programs (the same fits, models and solvers), run by one xdist worker one
#: after the other (``--dist loadgroup``), so the later files reuse the first one's compiled programs in
#: memory instead of tracing, lowering and compiling them again in the other worker at the same time
#: (measured: test_family_contract then test_fit_all_families in one process 271 s, the two in two workers
#: at once 404 s of test time; docs/notes/2026-12-22-suite-time.md). Notebook tests run in a kernel of
#: their own and are never grouped. A folder name groups every test file under it.
SHARED_PROGRAMS = {
    "map_fits": ("test_family_contract.py", "cli/test_fit_all_families.py", "test_predict_traceable.py",
                 "regression/test_family_numbers.py", "plot/test_figure_honesty.py",
                 "compressor/test_unfitted_efficiency.py", "compressor/test_mls.py", "compressor/test_mls_mlp.py",
                 "compressor/test_hybrid.py", "compressor/test_mlp.py", "compressor/test_mlp_lm.py",
                 "compressor/test_every_map_data_driven.py"),
    "engine_point": ("engine_point",),
    "mvem": ("mvem",),
    "actuator": ("actuator",),
    "turbine": ("turbine",),
}


def shared_program_group(path: Path) -> str:
    """The xdist group of a test file: its :data:`SHARED_PROGRAMS` group, else the file itself (as
    ``--dist loadfile``)."""
    rel = path.resolve().relative_to(REPO / "tests").as_posix()
    if not path.name.startswith("test_notebook"):
        for group, members in SHARED_PROGRAMS.items():
            if any(rel == m or rel.startswith(m + "/") for m in members):
                return group
    return rel


def pytest_collection_modifyitems(items):
    """Each test gets its :func:`shared_program_group` (used by ``--dist loadgroup``); a test parametrised with a
    data file left out of the repository for its licence skips, naming why."""
    for item in items:
        item.add_marker(pytest.mark.xdist_group(shared_program_group(Path(item.path))))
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
