"""The numbers the family-contract regression guard records and checks (fitted parameters, in-map metrics).

Every registered compressor family is fitted to the bundled GT35V map and every registered turbine family to
the TurboTools fixed-geometry turbine map, with the cheap shared fits of :mod:`fit_cache` (iteration cap
``fit_cache.MAX_STEPS``; the MLP families with their default seed, so their multistart is deterministic).
:data:`PHYSICS_CASES` adds fits with the physics penalties of spec 02 §2.8 (``physics_weight``), two for
families that get the generic penalised polish and one for a family with its own penalised fit (MLS), so that the
way the penalty reaches ``fit`` is guarded too.

Recorded per case: ``params`` (the fit summary's nested lists: ``None`` for unfitted efficiency
parameters), ``metrics`` (:func:`jturbo.api.in_map_metrics`), ``converged`` and ``direction``.
"""

from __future__ import annotations

import functools

import jturbo
from jturbo.api import in_map_metrics

import fit_cache

#: (case name, family, fit options): extra fits with the physics penalty
PHYSICS_CASES = (
    ("canova+physics3", "canova", {"physics_weight": 3.0}),
    ("jensen_kristensen+physics3", "jensen_kristensen", {"physics_weight": 3.0}),
    ("mls+physics3", "mls", {"physics_weight": 3.0}),
)


def case_names() -> list[str]:
    return list(fit_cache.ALL_FAMILIES) + [c[0] for c in PHYSICS_CASES]


@functools.lru_cache(maxsize=None)
def case_fit(case: str):
    for name, family, options in PHYSICS_CASES:
        if name == case:
            return jturbo.fit(fit_cache.bundled_map("compressor"), family=family, max_steps=fit_cache.MAX_STEPS,
                              **options)
    return fit_cache.family_fit(case)


def numbers(case: str) -> dict:
    """The recorded numbers of one case (plain JSON data)."""
    fit = case_fit(case)
    kind = "turbine" if case in fit_cache.TURBINE_FAMILIES else "compressor"
    s = fit.summary()
    return {"family": s["family"], "kind": kind, "direction": s["direction"], "converged": bool(s["converged"]),
            "params": s["params"], "metrics": in_map_metrics(fit, fit_cache.bundled_map(kind))}


#: the families of the recorded ``jturbo compare`` run on GT35V (the deterministic grey boxes: every
#: protocol, the physics sanity checks and the ranking; the data-driven families are guarded above)
COMPARE_FAMILIES = ("canova", "canova_staged", "jensen_kristensen", "mueller")


def compare_numbers() -> dict:
    """``jturbo.lab.compare`` on GT35V with :data:`COMPARE_FAMILIES`: metrics, sanity rows and ranking."""
    from jturbo.lab.compare import compare

    # bands=False: the recorded run predates the band rows (issue 24); the ranking keeps its recorded keys
    c = compare(fit_cache.bundled_map("compressor"), families=list(COMPARE_FAMILIES), curves=False, bands=False)
    d = c.to_json_dict()
    keep = ("family", "protocol", "output", "mean_pct", "std_pct", "rms_pct", "max_pct", "n", "status")
    return {"metrics": [{k: r[k] for k in keep} for r in d["metrics"]],
            "sanity": [{k: r[k] for k in ("family", "check", "value", "passed", "status")} for r in d["sanity"]],
            "ranking": [{k: r[k] for k in ("rank", "family", "status", "score", "reason")} for r in d["ranking"]],
            "family_options": c.settings["family_options"]}
