"""Where the repository and the shared data are, and the canonical map lists (importable by test modules).

Test modules import these names from here (``from testpaths import CANONICAL``), not from ``conftest``:
sub-folders have conftest files of their own, and ``conftest`` is not a unique module name.
"""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
SHARED_DATA = SHARED / "data"
CANONICAL = SHARED_DATA / "maps" / "canonical"
CANONICAL_MAPS = sorted(CANONICAL.glob("*.csv"))


def kind_of(path: Path) -> str:
    for line in path.read_text().splitlines():
        if line.startswith("# kind:"):
            return line.split(":", 1)[1].strip()
    raise ValueError(f"{path} has no kind line")


COMPRESSOR_MAPS = [p for p in CANONICAL_MAPS if kind_of(p) == "compressor"]
TURBINE_MAPS = [p for p in CANONICAL_MAPS if kind_of(p) == "turbine"]
