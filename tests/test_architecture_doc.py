"""docs/architecture.md shows the layer contracts that ``lint-imports`` enforces (pyproject.toml is the
source of truth; issue 28): every contract's name appears in the page, and the page lists no other."""

from __future__ import annotations

import re
import tomllib

from testpaths import REPO


def test_architecture_doc_lists_every_import_contract():
    contracts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    names = [c["name"] for c in contracts]
    assert len(names) >= 11
    doc = (REPO / "docs" / "architecture.md").read_text()
    listed = re.findall(r"^- (.+)$", doc.split("`[tool.importlinter]`", 1)[1].split("\n\n", 2)[1], re.M)
    assert listed == names
    for c in contracts:  # no contract hides an exception
        assert not c.get("ignore_imports") and not c.get("ignored_imports"), c["name"]
