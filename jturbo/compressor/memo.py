"""Reuse of identical fits inside one comparison: the :func:`reuse_fits` scope and :func:`fit_once`.

Why. A comparison asks for the same fit more than once: the ``drop_lowest`` training set is the ``loso``
fold of the lowest line (and ``drop_highest`` that of the top line), and the ``hybrid`` family fits a
Canova and an MLS member on each training set that the lab has just fitted the ``canova`` and ``mls``
families on. Inside a :func:`reuse_fits` scope, :func:`fit_once` returns the fit made earlier for equal
arguments:

* an equal family (``==``: same class, same options; an unhashable family is always fitted afresh),
* a map with identical content (SHA-256 of its pickled form: every array value and the metadata),
* the same direction, and the same options, with the physics penalty (``penalty=`` or ``physics_weight=``)
  resolved the way the family resolves it (:meth:`jturbo.family.AbstractFamily.resolve_penalty`: none
  given = the family's :meth:`~jturbo.family.AbstractFamily.default_penalty`).

The fits are deterministic, so the reused fit is the one a fresh fit would give; callers receive a
shallow copy with its own ``notes`` list. Outside a scope :func:`fit_once` simply fits. Scopes nest (the
outermost one owns the cache, which is dropped when it closes), so nothing is kept between comparisons.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import pickle

_SCOPES: list[dict] = []
_STATS = {"hits": 0, "misses": 0}


@contextlib.contextmanager
def reuse_fits():
    """Open (or join) a scope in which :func:`fit_once` reuses fits made for equal arguments."""
    if _SCOPES:
        yield _SCOPES[-1]
        return
    cache: dict = {}
    _SCOPES.append(cache)
    try:
        yield cache
    finally:
        _SCOPES.remove(cache)


def stats() -> dict:
    """``{"hits", "misses"}`` of :func:`fit_once` in this process (for reports and tests)."""
    return dict(_STATS)


def map_fingerprint(m) -> bytes:
    """SHA-256 of a map's pickled form (equal for maps with identical arrays and metadata)."""
    return hashlib.sha256(pickle.dumps(m, protocol=pickle.HIGHEST_PROTOCOL)).digest()


PENALTY_OPTIONS = ("penalty", "physics_weight")


def _key(family, m, direction: str, options: dict):
    penalty = family.resolve_penalty(options.get("penalty"), options.get("physics_weight"))
    try:
        hash(family)
        rest = tuple(sorted((k, v) for k, v in options.items() if k not in PENALTY_OPTIONS))
        hash(rest)
        fingerprint = map_fingerprint(m)
    except (TypeError, pickle.PicklingError, AttributeError):
        return None
    return (type(family), family, fingerprint, direction, penalty.weight, rest)


def _copy(fit):
    if dataclasses.is_dataclass(fit) and not isinstance(fit, type):
        names = {f.name for f in dataclasses.fields(fit)}
        if "notes" in names:
            return dataclasses.replace(fit, notes=list(fit.notes))
        return dataclasses.replace(fit)
    return fit


def fit_once(family, m, direction: str = "II", **options):
    """``family.fit(m, direction, **options)``, or, inside a :func:`reuse_fits` scope, the fit already
    made there for equal arguments (module docstring)."""
    key = _key(family, m, direction, options) if _SCOPES else None
    if key is None:
        return family.fit(m, direction, **options)
    cache = _SCOPES[-1]
    if key in cache:
        _STATS["hits"] += 1
        return _copy(cache[key])
    _STATS["misses"] += 1
    fit = family.fit(m, direction, **options)
    cache[key] = fit
    return _copy(fit)
