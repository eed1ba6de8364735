"""``jturbo cache info [--json]`` and ``jturbo cache clear [--json]``: JAX's persistent compilation cache.

The folder is the one every other command uses (:func:`jturbo.runtime.cache_location`: ``$JTURBO_CACHE_DIR``,
else a folder already given to JAX, else ``~/.cache/jturbo/jax``; ``JTURBO_NO_CACHE=1`` or
``JTURBO_CACHE_DIR=off``: disabled). This command only looks at it or deletes from it: it does not
create the folder or switch the cache on.

``info`` prints the folder, where that choice came from, the number of compiled programs (entries), the
cache files and their total size, how many other files the folder holds (JAX's lock file ``.lockfile`` is
neither an entry nor an other file) and the size bound (:func:`jturbo.runtime.cache_bound`). ``clear`` deletes the
cache files only (JAX's ``<name>-<sha256>-cache`` / ``-atime`` files directly in the folder,
:func:`jturbo.runtime.clear_cache`); other files, sub-folders, links and the folder itself stay. With
the cache disabled both print that and exit 0. ``--json``: one object, ``{"path", "source", "enabled",
"exists", "entries", "files", "bytes", "other_files", "lock_file", "max_bytes", "bound"}`` (info) or ``{"path", "source", "enabled",
"removed", "bytes"}`` (clear); ``path`` is null when disabled.
"""

from __future__ import annotations

import json

from jturbo.runtime import cache_bound, cache_location, cache_summary, clear_cache


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "cache", help="show or clear JAX's persistent compilation cache (where compiled solvers are kept)",
        description="Show (info) or delete (clear) the compiled programs jturbo keeps in JAX's persistent "
                    "compilation cache (default ~/.cache/jturbo/jax; $JTURBO_CACHE_DIR overrides it, "
                    "JTURBO_NO_CACHE=1 disables it).")
    p.add_argument("action", choices=("info", "clear"), help="info: folder, entries, size; clear: delete them")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    # this command looks at the cache; it does not switch it on (jturbo.cli._run)
    p.set_defaults(handler=run, compile_cache=False)


def _size(n: int) -> str:
    """``n`` bytes as B, KiB, MiB or GiB."""
    if n < 1024:
        return f"{n} B"
    x, unit = n / 1024, "KiB"
    for bigger in ("MiB", "GiB"):
        if x < 1024:
            break
        x, unit = x / 1024, bigger
    return f"{x:.1f} {unit}"


def run(args) -> int:
    folder, source = cache_location()
    d = {"path": None if folder is None else str(folder), "source": source, "enabled": folder is not None}
    if args.action == "info":
        if folder is not None:
            d.update(cache_summary(folder))
        else:
            d.update(exists=False, entries=0, files=0, bytes=0, other_files=0, lock_file=False)
        d["max_bytes"], d["bound"] = cache_bound()
        if args.json:
            print(json.dumps(d))
        elif folder is None:
            print(f"compilation cache: off ({source})")
        else:
            print(f"compilation cache: {folder} ({source}{'' if d['exists'] else ', does not exist yet'})")
            print(f"entries: {d['entries']} compiled programs, {d['files']} files, {_size(d['bytes'])}"
                  + (f"; {d['other_files']} other files (not the cache's)" if d["other_files"] else ""))
            print(f"size bound: {_size(d['max_bytes']) if d['max_bytes'] > 0 else 'none'} ({d['bound']})"
                  + ("; JAX's lock file present" if d["lock_file"] else ""))
        return 0
    d.update(clear_cache(folder) if folder is not None else {"removed": 0, "bytes": 0})
    if args.json:
        print(json.dumps(d))
    elif folder is None:
        print(f"compilation cache: off ({source}); nothing to clear")
    else:
        print(f"removed {d['removed']} cache files ({_size(d['bytes'])}) from {folder}")
    return 0
