"""The README front page and the docs site's wiring (issue 28 item 4).

The site itself is built by ``mkdocs build --strict`` in ``make test`` (after pytest, so that the executed
notebooks exist); these tests check, in well under a second, what that build does not: the README's length
and links, and the two jobs of the docs hooks (executed-notebook copies, reference pages from the files).
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import nbformat
import pytest
import yaml

import notebook_run
from testpaths import REPO

README = REPO / "README.md"
DOCS = REPO / "docs"
README_LIMIT = 8500  # characters: "a user's front page, at most ~8 k characters" (issue 28 item 4)
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _load_hooks():
    spec = importlib.util.spec_from_file_location("jturbo_docs_hooks", REPO / "tools" / "docs_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _local_links(text: str) -> list[str]:
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]


def _slug(heading: str) -> str:
    """Python-Markdown's toc slug (what mkdocs makes the anchor of a heading)."""
    text = re.sub(r"[`*_]", "", heading).strip().lower()
    text = re.sub(r"[^\w\s-]", "", text)
    return re.sub(r"[-\s]+", "-", text).strip("-")


def _nav_paths(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    if isinstance(node, list):
        return [p for item in node for p in _nav_paths(item)]
    if isinstance(node, dict):
        return [p for value in node.values() for p in _nav_paths(value)]
    return []


def _mkdocs_nav() -> list[str]:
    class Loader(yaml.SafeLoader):
        pass

    # mkdocs.yml may use mkdocs' !ENV / !relative tags: read them as plain strings here
    Loader.add_multi_constructor("!", lambda loader, suffix, node: None)
    config = yaml.load((REPO / "mkdocs.yml").read_text(encoding="utf-8"), Loader=Loader)
    return _nav_paths(config["nav"])


def test_readme_is_a_front_page_of_at_most_8500_characters():
    text = README.read_text(encoding="utf-8")
    assert len(text) <= README_LIMIT, f"README.md has {len(text)} characters (limit {README_LIMIT})"
    for must in ("make demo", "make test", "```python", "jturbo fit", "jturbo compare"):
        assert must in text


def test_every_page_the_readme_links_exists_and_is_in_the_site():
    text = README.read_text(encoding="utf-8")
    links = _local_links(text)
    assert len(links) >= 10  # the front page links the docs pages
    nav = set(_mkdocs_nav())
    for link in links:
        path, _, anchor = link.partition("#")
        target = (README.parent / path).resolve()
        assert target.is_file(), f"README links {link}, which does not exist"
        if target.is_relative_to(DOCS.resolve()) and target.suffix == ".md":
            assert target.relative_to(DOCS.resolve()).as_posix() in nav, f"{link} is not in mkdocs.yml's nav"
        if anchor:
            headings = re.findall(r"^#+\s+(.+)$", target.read_text(encoding="utf-8"), flags=re.M)
            assert anchor in {_slug(h) for h in headings}, f"README links {link}: no heading has that anchor"


def test_every_nav_page_exists():
    for page in _mkdocs_nav():
        if page.startswith("notebooks/"):  # executed copies of notebooks/*.ipynb (tools/docs_hooks.py)
            assert (REPO / page).is_file(), page
        else:
            assert (DOCS / page).is_file(), f"mkdocs.yml's nav names docs/{page}, which does not exist"


def test_every_notebook_is_in_the_site():
    nav = set(_mkdocs_nav())
    for nb in sorted((REPO / "notebooks").glob("*.ipynb")):
        assert f"notebooks/{nb.name}" in nav, f"{nb.name} is not in mkdocs.yml's nav"


def test_reference_marker_lists_every_public_module_on_disk_in_the_given_order():
    hooks = _load_hooks()
    folder = REPO / "jturbo" / "compressor"
    on_disk = sorted(p.stem for p in folder.glob("*.py") if not p.stem.startswith("_"))
    assert "canova" in on_disk and "mls" in on_disk
    page = "# t\n<!-- jturbo-modules jturbo.compressor order: mls no_such_module canova skip: base -->\ntext\n"
    out = hooks.on_page_markdown(page, None, None, None)
    blocks = re.findall(r"^::: (\S+)$", out, flags=re.M)
    assert blocks[:2] == ["jturbo.compressor.mls", "jturbo.compressor.canova"]  # order first, unknown skipped
    # each public module once, except the skipped one
    assert sorted(blocks) == sorted(f"jturbo.compressor.{n}" for n in on_disk if n != "base")
    assert blocks[2:] == sorted(blocks[2:])  # the rest alphabetically
    assert "jturbo-modules" not in out and out.startswith("# t\n") and out.endswith("text\n")


def test_every_reference_page_marker_names_a_package():
    hooks = _load_hooks()
    pages = sorted((DOCS / "reference").glob("*.md"))
    markers = [m for p in pages for m in hooks.MODULES_MARKER.finditer(p.read_text(encoding="utf-8"))]
    assert len(markers) >= 8
    for m in markers:
        assert hooks.public_modules(m.group(1)), m.group(0)


@pytest.fixture
def executed_dir(tmp_path, monkeypatch):
    folder = tmp_path / "executed"
    monkeypatch.setattr(notebook_run, "EXECUTED_DIR", folder)
    return folder


def _notebook(path: Path, source: str) -> Path:
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)])
    nbformat.write(nb, path)
    return path


def test_executed_copy_is_current_only_for_the_notebook_version_it_ran(tmp_path, executed_dir):
    path = _notebook(tmp_path / "demo.ipynb", "print(1)")
    assert not notebook_run.executed_copy_is_current(path)  # no copy yet
    executed = nbformat.read(path, as_version=4)
    executed.cells[0].outputs = [nbformat.v4.new_output("stream", name="stdout", text="1\n")]
    copy = notebook_run.save_executed(executed, path)
    assert copy == executed_dir / "demo.ipynb" and notebook_run.executed_copy_is_current(path)
    saved = nbformat.read(copy, as_version=4)
    assert saved.cells[0].outputs[0]["text"] == "1\n"  # the outputs are kept
    assert saved.metadata[notebook_run.STAMP_KEY] == notebook_run.source_digest(path)
    assert nbformat.read(path, as_version=4).cells[0].outputs == []  # the committed notebook is untouched
    assert [p.name for p in executed_dir.iterdir()] == ["demo.ipynb"]  # no temporary file left
    _notebook(path, "print(2)")  # the notebook is edited: its copy is stale
    assert not notebook_run.executed_copy_is_current(path)
    copy.write_text("{ truncated")  # a broken copy is not current either (re-executed, not crashed on)
    _notebook(path, "print(1)")
    assert not notebook_run.executed_copy_is_current(path)


def test_sphinx_roles_read_as_markdown_code():
    spec = importlib.util.spec_from_file_location("griffe_roles", REPO / "tools" / "griffe_sphinx_roles.py")
    roles = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(roles)
    text = ("Fit by :func:`jturbo.fitting.least_squares` (see :mod:`~jturbo.lab.judge`)::\n\n    y = a x\n"
            "::\n\n    z = 1\nratio a::b, :class:`the fit <jturbo.api.Fit>`.")
    assert roles.markdown_from_sphinx(text) == (
        "Fit by `jturbo.fitting.least_squares` (see `judge`):\n\n    y = a x\n\n\n    z = 1\n"
        "ratio a::b, `the fit`.")
    table = "Protocols:\n\n=====  ====\nname   fit\n=====  ====\nin     all\n=====  ====\n\nAfter."
    assert roles.markdown_from_sphinx(table) == (
        "Protocols:\n\n\n    =====  ====\n    name   fit\n    =====  ====\n    in     all\n    =====  ====\n\n\nAfter.")


def test_docs_hook_executes_a_notebook_only_when_its_copy_is_missing_or_stale(tmp_path, executed_dir, monkeypatch):
    hooks = _load_hooks()
    folder = tmp_path / "notebooks"
    folder.mkdir()
    path = _notebook(folder / "tiny.ipynb", "print(6 * 7)")
    monkeypatch.setattr(hooks, "NOTEBOOKS", folder)
    assert hooks.ensure_executed_notebooks() == [executed_dir / "tiny.ipynb"]  # missing: executed
    copy = nbformat.read(executed_dir / "tiny.ipynb", as_version=4)
    assert copy.cells[0].outputs[0]["text"] == "42\n"
    mtime = (executed_dir / "tiny.ipynb").stat().st_mtime_ns
    hooks.ensure_executed_notebooks()  # current: not executed again
    assert (executed_dir / "tiny.ipynb").stat().st_mtime_ns == mtime
    _notebook(path, "print(6 * 8)")  # edited: executed again
    hooks.ensure_executed_notebooks()
    assert nbformat.read(executed_dir / "tiny.ipynb", as_version=4).cells[0].outputs[0]["text"] == "48\n"
    _notebook(path, "1 / 0")  # a failing notebook stops the build, naming the notebook
    from mkdocs.exceptions import PluginError
    with pytest.raises(PluginError, match=r"notebooks/tiny.ipynb failed to execute.*ZeroDivisionError"):
        hooks.ensure_executed_notebooks()
