"""jturbo.optimize imports only the standard library, jax, numpy, jturbo.errors and jturbo._config
(the import-linter contract in pyproject.toml covers the jturbo side; this also covers third parties)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import jturbo.optimize

ALLOWED_THIRD_PARTY = {"jax", "numpy"}
ALLOWED_JTURBO = {"jturbo", "jturbo._config", "jturbo.errors"}


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            if node.module == "jturbo":
                yield from (f"jturbo.{a.name}" for a in node.names)
            else:
                yield node.module


def test_optimize_imports_only_jax_numpy_errors_config():
    pkg = Path(jturbo.optimize.__file__).parent
    files = sorted(pkg.glob("*.py"))
    assert len(files) >= 7
    bad = []
    for f in files:
        for mod in _imports(f):
            top = mod.split(".")[0]
            if mod.startswith("jturbo."):
                if not (mod.startswith("jturbo.optimize") or mod in ALLOWED_JTURBO):
                    bad.append((f.name, mod))
            elif top not in ALLOWED_THIRD_PARTY and top not in sys.stdlib_module_names and top != "__future__":
                bad.append((f.name, mod))
    assert not bad, bad
