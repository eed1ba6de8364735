"""Where the repository and its data are, and the canonical map lists (importable by test modules).

Test modules import these names from here (``from testpaths import CANONICAL``), not from ``conftest``:
sub-folders have conftest files of their own, and ``conftest`` is not a unique module name.

The one place tests find data: the repository's own copy ``data/`` (a byte-for-byte mirror of
the project's shared data set, made by ``tools/sync_data.py``, checksums in ``data/SHA256SUMS``), so a clone with no
sibling folder runs the suite. The canonical map lists are written out by name, not globbed: a missing
file fails the tests that use it (and ``tests/test_data_copy.py``), it never shrinks a parametrisation.
A file left out of the repository for its licence (``data/EXCLUDED.txt``, path TAB reason) makes the
tests that need it skip with that reason (hooks in ``tests/conftest.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _jax_cache() -> Path:
    """The suite's persistent compilation cache: ``$JTURBO_TEST_JAX_CACHE`` if set, else
    ``${XDG_CACHE_HOME:-~/.cache}/jturbo/test-jax`` — outside the clone, so a fresh clone on a machine that
    ran the suite before (a developer's, a CI runner that keeps its home) loads what an earlier run compiled;
    a separate folder from the library's own ``~/.cache/jturbo/jax``. Entries are keyed by the program, the
    JAX/jaxlib versions, the backend and the XLA flags, so a stale entry is never loaded."""
    if os.environ.get("JTURBO_TEST_JAX_CACHE"):
        return Path(os.environ["JTURBO_TEST_JAX_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "jturbo" / "test-jax"


#: where the suite's compiled programs go (the test processes and the commands and kernels they start)
JAX_CACHE = _jax_cache()
DATA = REPO / "data"
CANONICAL = DATA / "maps" / "canonical"
ENGINE = DATA / "engine"

COMPRESSOR_NAMES = (
    "eckardt_impeller_A_pressure_ratio.csv",
    "eckardt_impeller_O_pressure_ratio.csv",
    "gspy_radcomp10_compressor.csv",
    "gt35v_compressor.csv",
    "nasa_hecc_vaned_diffuser_12mil.csv",
    "nasa_hecc_vaneless_baseline_metal_inlet_12mil.csv",
    "nasa_hecc_vaneless_transition_duct_TD00_12mil.csv",
    "nasa_hecc_vaneless_transition_duct_TD00_12mil_CLSDP0.csv",
    "nasa_hecc_vaneless_transition_duct_TD01_12mil.csv",
    "npss_axi3_2_compressor.csv",
    "npss_axi5_compressor.csv",
    "npss_hbtf_fan_compressor.csv",
    "npss_hbtf_hpc_compressor.csv",
    "npss_hbtf_lpc_compressor.csv",
    "npss_n3ref_fan_compressor.csv",
    "npss_n3ref_hpc_compressor.csv",
    "npss_n3ref_lpc_compressor.csv",
    "npss_ncp01_compressor.csv",
)
TURBINE_NAMES = (
    "npss_hbtf_hpt_turbine.csv",
    "npss_hbtf_lpt_turbine.csv",
    "npss_hpt1269_turbine.csv",
    "npss_lpt2269_turbine.csv",
    "turbotools_fixed_turbine.csv",
)

CANONICAL_MAPS = [CANONICAL / n for n in sorted(COMPRESSOR_NAMES + TURBINE_NAMES)]
COMPRESSOR_MAPS = [CANONICAL / n for n in sorted(COMPRESSOR_NAMES)]
TURBINE_MAPS = [CANONICAL / n for n in sorted(TURBINE_NAMES)]


def kind_of(path: Path) -> str:
    for line in path.read_text().splitlines():
        if line.startswith("# kind:"):
            return line.split(":", 1)[1].strip()
    raise ValueError(f"{path} has no kind line")


def excluded_files(data: Path = DATA) -> dict[Path, str]:
    """Files left out of ``data`` for their licence: {absolute path: reason} from ``data/EXCLUDED.txt``
    (written by tools/sync_data.py; absent = nothing left out)."""
    listing = data / "EXCLUDED.txt"
    if not listing.is_file():
        return {}
    out = {}
    for i, line in enumerate(listing.read_text().splitlines(), start=1):
        rel, sep, reason = line.partition("\t")
        if not sep or not reason.strip():
            raise ValueError(f"{listing}, line {i}: expected '<path><TAB><reason>', got {line!r}")
        out[(data / rel).resolve()] = reason.strip()
    return out


def skip_reason(path, excluded: dict[Path, str]) -> str | None:
    """The skip reason if ``path`` is a data file left out of the repository, else None."""
    if not isinstance(path, (str, Path)) or not excluded:
        return None
    p = Path(path).resolve()
    return f"{p.relative_to(REPO) if p.is_relative_to(REPO) else p} is not in the repository: {excluded[p]}" \
        if p in excluded else None


def skip_reason_for_error(exc: BaseException | None, excluded: dict[Path, str]) -> str | None:
    """The skip reason if ``exc`` (or an exception it was raised from) is an OSError on a left-out file."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and (reason := skip_reason(exc.filename, excluded)):
            return reason
        exc = exc.__cause__ or exc.__context__
    return None


def load_script(relative: str, name: str | None = None):
    """The repository script ``relative`` (e.g. ``"fits/compressor_greybox_table.py"``) imported as a module, so
    a test can call its ``main(argv)`` in-process."""
    import importlib.util

    path = REPO / relative
    spec = importlib.util.spec_from_file_location(name or path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
