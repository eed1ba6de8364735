"""Every in-process cache of jturbo is bounded (issue 28 item 4): no ``functools.cache`` or
``lru_cache(maxsize=None)``, and every module-level dict used as a cache of compiled programs or functions
drops entries beyond a size (a ``len(cache) > bound`` test in its module). Scoped caches owned by an explicit
object (``jturbo.compressor.memo``'s ``reuse_fits`` scope, dropped when it closes) are not module dicts.
A text scan of the sources (parsing 27k lines would cost seconds of the suite)."""

from __future__ import annotations

import re

from testpaths import REPO

UNBOUNDED = re.compile(r"lru_cache\(\s*(maxsize\s*=\s*)?None\s*\)|@(functools\.)?cache\b|@(functools\.)?lru_cache\s*$",
                       re.M)
#: an empty module-level dict whose name says it caches
CACHE_DICT = re.compile(r"^(_?\w*(?:CACHE|_EXE|MEMO|COMPILED)\w*)\s*(?::[^=\n]+)?=\s*(?:\{\}|dict\(\)|OrderedDict\(\))",
                        re.M | re.I)


def _sources():
    return [(p.relative_to(REPO), p.read_text()) for p in sorted((REPO / "jturbo").rglob("*.py"))]


def test_the_scan_recognises_what_it_forbids():
    assert UNBOUNDED.search("@functools.lru_cache(maxsize=None)\ndef f(): ...")
    assert UNBOUNDED.search("@lru_cache(None)\ndef f(): ...") and UNBOUNDED.search("@functools.cache\ndef f(): ...")
    assert UNBOUNDED.search("@lru_cache\ndef f(): ...")
    assert not UNBOUNDED.search("@functools.lru_cache(maxsize=128)\ndef f(): ...")
    assert CACHE_DICT.search('_OUT_CACHE: dict = {}').group(1) == "_OUT_CACHE"
    assert not CACHE_DICT.search('_CACHE_EVENTS = {"a": "b"}')  # a filled table is a constant


def test_no_unbounded_function_cache():
    bad = [f"{rel}:{text[:m.start()].count(chr(10)) + 1}: {m.group(0)}"
           for rel, text in _sources() for m in UNBOUNDED.finditer(text)]
    assert bad == []


def test_module_level_cache_dicts_are_bounded():
    found, bad = [], []
    for rel, text in _sources():
        for m in CACHE_DICT.finditer(text):
            name = m.group(1)
            found.append(f"{rel}:{name}")
            if not re.search(rf"len\({re.escape(name)}\)\s*>", text):
                bad.append(f"{rel}: {name} has no size bound (len({name}) > ...)")
    assert bad == []
    assert len(found) >= 4, found  # the solver, sharding, delta-method and MLP-search caches
