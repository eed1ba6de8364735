"""The repository's own data copy (``data/``, issue 28 item 5; issue 25's one data fixture): complete,
verified by checksum (equality with its source is `make sync-data`'s check, not the suite's), licensed, and the only data the code
reads; the sync tool (tools/sync_data.py) copies, verifies, excludes and reports stale files."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest
from testpaths import (
    CANONICAL,
    CANONICAL_MAPS,
    COMPRESSOR_MAPS,
    DATA,
    REPO,
    TURBINE_MAPS,
    excluded_files,
    kind_of,
    skip_reason,
    skip_reason_for_error,
)


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("sync_data", REPO / "tools" / "sync_data.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclass resolves annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


def test_repo_copy_matches_its_checksums_and_holds_no_unverified_file(tool):
    rep = tool.check(DATA, source=None)
    assert rep.problems == []
    # 84 files in the project's shared data set at the copy, less those left out for their licence
    assert len(rep.unchanged) == len(tool.read_sums(DATA)) >= 84 - len(excluded_files())


def test_canonical_map_list_is_the_expected_one_and_every_kind_is_right():
    on_disk = {p.name for p in CANONICAL.glob("*.csv")}
    left_out = {p.name for p in excluded_files() if p.parent == CANONICAL.resolve()}  # skip, naming why
    assert len(CANONICAL_MAPS) == 23 and [p.name for p in CANONICAL_MAPS] == sorted(on_disk | left_out)
    assert not on_disk & left_out
    assert len(COMPRESSOR_MAPS) == 18 and len(TURBINE_MAPS) == 5
    assert all(kind_of(p) == "compressor" for p in COMPRESSOR_MAPS if p.name not in left_out)
    assert all(kind_of(p) == "turbine" for p in TURBINE_MAPS if p.name not in left_out)


def test_every_data_folder_has_its_provenance_and_licence_text():
    copying = (DATA / "COPYING.md").read_text()
    folders = sorted({p.parent for p in DATA.rglob("*.csv")})
    assert len(folders) == 10
    for folder in folders:
        rel = folder.relative_to(DATA).as_posix()
        assert (folder / "PROVENANCE.md").is_file() or (folder / "README.md").is_file(), rel
        assert f"`{rel}/`" in copying, f"data/COPYING.md does not name {rel}"
        if rel != "maps/canonical":  # canonical files carry their source folder's licence (COPYING.md table)
            licences = list(folder.glob("LICENSE-*.txt"))
            assert len(licences) == 1, rel
            text = licences[0].read_text()
            assert ("MIT License" in text and "Permission is hereby granted" in text) or \
                   ("Apache License" in text and "Version 2.0, January 2004" in text), licences[0]
            assert licences[0].name in copying, licences[0].name


def test_the_package_bundles_the_same_bytes_as_the_repo_copy():
    pairs = {"gt35v_compressor.csv": "maps/canonical/gt35v_compressor.csv",
             "nasa_hecc_vaned_diffuser_12mil.csv": "maps/canonical/nasa_hecc_vaned_diffuser_12mil.csv"}
    for name in ("ignition_dtheta_matrix.csv", "ignition_grids.csv", "scalar_parameters.csv",
                 "vector_parameters.csv"):
        pairs[f"vep4/{name}"] = f"engine/liu_vep4_tcsi_params/{name}"
    for bundled, copy in pairs.items():
        assert (REPO / "jturbo" / "data" / bundled).read_bytes() == (DATA / copy).read_bytes(), bundled


# a path expression that reaches the sibling folder: dot-dot/shared/data, / "shared" / "data", parent / "shared"
SHARED_READ = re.compile(r"""\bSHARED_DATA\b|\.\./shared/data|["']shared["']\s*\\?["']?\s*/\s*\\?["']data|parent\s*/\s*\\?["']shared""")


def test_no_code_notebook_or_script_reads_the_sibling_shared_folder():
    roots = ("jturbo", "tests", "notebooks", "fits", "identification", "benchmarks")
    allowed = {REPO / "tests" / "testpaths.py", REPO / "tools" / "sync_data.py"}  # the copy's source, named once
    hits = []
    for root in roots:
        for p in sorted((REPO / root).rglob("*")):
            if p.suffix in (".py", ".ipynb") and p not in allowed and p != Path(__file__).resolve():
                for i, line in enumerate(p.read_text().splitlines(), start=1):
                    if SHARED_READ.search(line):
                        hits.append(f"{p.relative_to(REPO)}:{i}: {line.strip()}")
    assert hits == []


def test_the_pattern_finds_the_path_expressions_it_guards_against():
    for line in ('GT35V = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "maps"',
                 'SHARED = REPO.parent / "shared"',
                 '"DATA = Path(\\"..\\").resolve().parent / \\"shared\\" / \\"data\\" / \\"engine\\"\\n",',
                 "jturbo wiebe " + ".." + "/shared/data/engine/x/pressure_trace.csv",
                 'SMALL = SHARED_DATA / "engine" / "small_diesel_3396rpm_wiebepy"'):
        assert SHARED_READ.search(line), line
    assert not SHARED_READ.search('CANONICAL = REPO / "data" / "maps" / "canonical"')


def test_sync_copies_verifies_detects_changes_excludes_and_keeps_stale_files(tool, tmp_path, capsys):
    src, dest = tmp_path / "shared", tmp_path / "repo" / "data"
    (src / "maps").mkdir(parents=True)
    (src / "README.md").write_text("top\n")
    (src / "maps" / "a.csv").write_text("x,y\n1,2\n")
    (src / "maps" / "b.csv").write_text("x,y\n3,4\n")
    assert tool.main(["--source", str(src), "--dest", str(dest)]) == 0
    assert (dest / "maps" / "a.csv").read_text() == "x,y\n1,2\n"
    assert tool.read_sums(dest)["maps/a.csv"] == tool.sha256(src / "maps" / "a.csv")
    (dest / "maps" / "LICENSE-x-MIT.txt").write_text("licence\n")  # repository-only: kept, not compared
    assert tool.main(["--check", "--source", str(src), "--dest", str(dest)]) == 0
    # one changed byte in the copy, and a changed source, are both found
    (dest / "maps" / "a.csv").write_text("x,y\n1,3\n")
    assert tool.main(["--check", "--source", str(tmp_path / "none"), "--dest", str(dest)]) == 1
    assert "maps/a.csv: SHA-256 differs" in capsys.readouterr().err
    assert tool.main(["--source", str(src), "--dest", str(dest)]) == 0  # re-sync restores it
    (src / "maps" / "b.csv").write_text("x,y\n3,5\n")
    assert tool.main(["--check", "--source", str(src), "--dest", str(dest)]) == 1
    assert "maps/b.csv: the source" in capsys.readouterr().err
    # an unlisted file in the copy is an unverified file
    (dest / "maps" / "c.csv").write_text("x\n")
    assert tool.main(["--check", "--source", str(src), "--dest", str(dest)]) == 1
    assert "maps/c.csv: in" in capsys.readouterr().err
    (dest / "maps" / "c.csv").unlink()
    # excluded: removed from the copy, recorded with its reason
    rep = tool.sync(src, dest, excluded={"maps/b.csv": "licence forbids redistribution"})
    assert rep.excluded == ["maps/b.csv"] and not (dest / "maps" / "b.csv").exists()
    assert (dest / "EXCLUDED.txt").read_text() == "maps/b.csv\tlicence forbids redistribution\n"
    assert "maps/b.csv" not in tool.read_sums(dest) and tool.check(dest, src).ok
    # stale: gone from the source, kept (exit 1) until --prune
    (src / "maps" / "a.csv").unlink()
    rep = tool.sync(src, dest, excluded={"maps/b.csv": "licence forbids redistribution"})
    assert rep.stale == ["maps/a.csv"] and (dest / "maps" / "a.csv").is_file() and not rep.ok
    tool.sync(src, dest, excluded={"maps/b.csv": "licence forbids redistribution"}, prune=True)
    assert not (dest / "maps" / "a.csv").exists() and (dest / "maps" / "LICENSE-x-MIT.txt").is_file()
    assert tool.main(["--source", str(tmp_path / "none"), "--dest", str(dest)]) == 2


def test_left_out_files_give_a_named_skip_reason(tmp_path):
    missing = (tmp_path / "maps" / "x.csv").resolve()
    excluded = {missing: "vendor data, no licence"}
    assert "x.csv is not in the repository: vendor data, no licence" in skip_reason(missing, excluded)
    assert skip_reason(tmp_path / "other.csv", excluded) is None and skip_reason(3, excluded) is None
    try:
        try:
            missing.read_text()
        except FileNotFoundError as e:
            raise ValueError("wrapped") from e
    except ValueError as e:
        assert "vendor data, no licence" in skip_reason_for_error(e, excluded)
    assert skip_reason_for_error(FileNotFoundError(2, "No such file", str(tmp_path / "y.csv")), excluded) is None


def test_sync_tool_runs_as_a_script_and_finds_the_copy_complete():
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "sync_data.py"), "--check"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"^\d+ files verified against SHA256SUMS", proc.stdout)
