"""Copy the shared data set into the repository's ``data/`` folder and verify the copy by checksum.

    python tools/sync_data.py            # re-copy ../shared/data -> data/, rewrite data/SHA256SUMS
    python tools/sync_data.py --check    # verify data/ against data/SHA256SUMS (and ../shared/data if present)

``data/`` mirrors ``../shared/data`` (the project's source of the real maps and engine traces) file for
file, same sub-folders, bytes unchanged, so a clone of the repository needs no sibling folder. What the
repository adds and the source does not have (licence texts ``LICENSE*.txt``, ``data/COPYING.md``, the
checksum list itself) is never touched by a sync. ``data/SHA256SUMS`` lists every mirrored file with its
SHA-256 (``sha256sum`` format, paths relative to ``data/``), so the copy can be verified without the source.

A file of the source whose licence does not allow redistribution is listed in :data:`EXCLUDED` with the
reason; it is not copied, and ``data/EXCLUDED.txt`` records it (path, reason) for the tests, which then skip
what needs it with that reason. Today no file is excluded (see ``data/COPYING.md`` for the two sources whose
licences carry a caveat).

Exit status: 0 when the copy is complete and verified; 1 when ``--check`` finds a difference or a sync
finds mirrored files that the source no longer has (they are kept; ``--prune`` removes them); 2 on bad
arguments or a missing source folder.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SOURCE = REPO.parent / "shared" / "data"
DEFAULT_DEST = REPO / "data"
SUMS = "SHA256SUMS"
EXCLUDED_LIST = "EXCLUDED.txt"

#: source files (paths relative to the data folder) that are NOT copied, with the reason (the licence
#: does not allow redistribution). Empty: every source licence allows it (see data/COPYING.md).
EXCLUDED: dict[str, str] = {}

#: files only the repository has: never compared with the source, never removed by a sync
REPO_ONLY_NAMES = ("COPYING.md", SUMS, EXCLUDED_LIST)
REPO_ONLY_PREFIX = "LICENSE"


def is_repo_only(rel: str) -> bool:
    """True for the repository's own files in ``data/`` (licence texts, COPYING.md, checksum lists)."""
    name = rel.rsplit("/", 1)[-1]
    return rel in REPO_ONLY_NAMES or name.startswith(REPO_ONLY_PREFIX)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def files_under(root: Path) -> list[str]:
    """Every plain file below ``root``, as sorted POSIX paths relative to it (hidden files skipped)."""
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*")
                  if p.is_file() and not any(part.startswith(".") for part in p.relative_to(root).parts))


def read_sums(dest: Path) -> dict[str, str]:
    """``data/SHA256SUMS`` as {relative path: hex digest}; a malformed line raises ValueError naming it."""
    path = dest / SUMS
    out: dict[str, str] = {}
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        digest, sep, rel = line.partition("  ")
        if not sep or len(digest) != 64 or not rel:
            raise ValueError(f"{path}, line {i}: expected '<sha256 hex>  <path>', got {line!r}")
        out[rel] = digest
    return out


def read_excluded(dest: Path) -> dict[str, str]:
    """``data/EXCLUDED.txt`` as {relative path: reason} (empty when the file is absent)."""
    path = dest / EXCLUDED_LIST
    if not path.is_file():
        return {}
    out = {}
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        rel, sep, reason = line.partition("\t")
        if not sep or not reason.strip():
            raise ValueError(f"{path}, line {i}: expected '<path><TAB><reason>', got {line!r}")
        out[rel] = reason.strip()
    return out


@dataclass
class Report:
    copied: list[str] = field(default_factory=list)  # new or changed in dest
    unchanged: list[str] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)
    stale: list[str] = field(default_factory=list)  # mirrored earlier, gone from the source
    problems: list[str] = field(default_factory=list)  # one line each, for --check

    @property
    def ok(self) -> bool:
        return not self.problems and not self.stale


def sync(source: Path, dest: Path, excluded: dict[str, str] | None = None, prune: bool = False) -> Report:
    """Copy every file of ``source`` into ``dest`` (same layout, bytes unchanged) except ``excluded``;
    rewrite ``dest/SHA256SUMS`` (and ``dest/EXCLUDED.txt`` when something is excluded). Files mirrored
    before but gone from the source are reported as stale and kept unless ``prune``."""
    excluded = dict(EXCLUDED if excluded is None else excluded)
    if not source.is_dir():
        raise FileNotFoundError(f"source data folder not found: {source}")
    previous = read_sums(dest) if (dest / SUMS).is_file() else {}
    rep = Report()
    sums: dict[str, str] = {}
    for rel in files_under(source):
        if is_repo_only(rel):
            rep.problems.append(f"{rel}: the source has a file whose name is reserved for the repository copy")
            continue
        if rel in excluded:
            rep.excluded.append(rel)
            continue
        src, dst = source / rel, dest / rel
        digest = sha256(src)
        if dst.is_file() and sha256(dst) == digest:
            rep.unchanged.append(rel)
        else:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
            rep.copied.append(rel)
        sums[rel] = digest
    for rel in sorted(set(previous) - set(sums)):
        if prune or rel in excluded:  # a newly excluded file must not stay in the repository
            (dest / rel).unlink(missing_ok=True)
        else:
            rep.stale.append(rel)
            sums[rel] = previous[rel]  # kept, still verified
    dest.mkdir(parents=True, exist_ok=True)
    (dest / SUMS).write_text("".join(f"{sums[r]}  {r}\n" for r in sorted(sums)))
    if excluded:
        (dest / EXCLUDED_LIST).write_text("".join(f"{r}\t{excluded[r]}\n" for r in sorted(excluded)))
    else:
        (dest / EXCLUDED_LIST).unlink(missing_ok=True)
    return rep


def check(dest: Path, source: Path | None) -> Report:
    """Verify ``dest`` against its ``SHA256SUMS`` (every listed file present with that digest, no unlisted
    data file) and, when ``source`` is a folder, every source file present in ``dest`` with equal bytes
    (excluded ones absent)."""
    rep = Report()
    if not (dest / SUMS).is_file():
        rep.problems.append(f"{dest / SUMS}: missing (run tools/sync_data.py)")
        return rep
    sums, excluded = read_sums(dest), read_excluded(dest)
    for rel, digest in sums.items():
        p = dest / rel
        if not p.is_file():
            rep.problems.append(f"{rel}: listed in {SUMS} but missing from {dest}")
        elif sha256(p) != digest:
            rep.problems.append(f"{rel}: SHA-256 differs from {SUMS}")
        else:
            rep.unchanged.append(rel)
    for rel in files_under(dest):
        if rel not in sums and not is_repo_only(rel):
            rep.problems.append(f"{rel}: in {dest} but not in {SUMS} (unverified file)")
    for rel in excluded:
        if (dest / rel).exists():
            rep.problems.append(f"{rel}: excluded ({excluded[rel]}) but present in {dest}")
    if source is not None and source.is_dir():
        for rel in files_under(source):
            if rel in excluded:
                rep.excluded.append(rel)
            elif rel not in sums:
                rep.problems.append(f"{rel}: in the source {source} but not copied (run tools/sync_data.py)")
            elif sha256(source / rel) != sums[rel]:
                rep.problems.append(f"{rel}: the source {source} changed since the copy (run tools/sync_data.py)")
        gone = set(sums) - set(files_under(source))
        rep.stale.extend(sorted(gone))
    return rep


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, default=DEFAULT_SOURCE, help="folder to copy from (../shared/data)")
    ap.add_argument("--dest", type=Path, default=DEFAULT_DEST, help="repository copy (data/)")
    ap.add_argument("--check", action="store_true", help="verify only, copy nothing")
    ap.add_argument("--prune", action="store_true", help="remove mirrored files the source no longer has")
    args = ap.parse_args(argv)
    if args.check:
        rep = check(args.dest, args.source)
        for line in rep.problems:
            print(line, file=sys.stderr)
        for rel in rep.stale:
            print(f"{rel}: in {args.dest} but the source no longer has it (sync with --prune)", file=sys.stderr)
        where = f" and {args.source}" if args.source.is_dir() else f" (no source at {args.source}: checksums only)"
        print(f"{len(rep.unchanged)} files verified against {SUMS}{where}; "
              f"{len(rep.problems) + len(rep.stale)} problems")
        return 0 if rep.ok else 1
    try:
        rep = sync(args.source, args.dest, prune=args.prune)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for line in rep.problems:
        print(line, file=sys.stderr)
    for rel in rep.stale:
        print(f"{rel}: mirrored earlier, the source no longer has it; kept (sync with --prune to remove)",
              file=sys.stderr)
    print(f"{len(rep.copied)} copied, {len(rep.unchanged)} unchanged, {len(rep.excluded)} excluded, "
          f"{len(rep.stale)} stale -> {args.dest}")
    return 0 if rep.ok else 1


if __name__ == "__main__":
    sys.exit(main())
