"""The thesis' qualitative outcomes of the studies (spec 07), checked on a study result object.

Study 2 (3.7), thesis: the TLF is held under 0.85 TLF_ref in every case, BSFC falls by 3 to 4.5 %, by more
EGR, more spark advance and a more closed wastegate. :func:`bsfc_min_outcome` states each of these per
study (over all cases) as ``{"check", "holds", "detail"}``; it judges, it does not assert.
"""

from __future__ import annotations


def _limit_ok(c, name):
    k = next(x for x in c["constraints"] if x["name"] == name or x["output"] == name)
    return k["margin_pct"] is not None and k["margin_pct"] >= -1e-4, k


def bsfc_min_outcome(result: dict) -> list[dict]:
    cases = result["cases"]
    names = [c["case"] for c in cases]
    out = []
    tl = [_limit_ok(c, "tlf") for c in cases]
    out.append({"check": "TLF <= 0.85 TLF_ref in every case", "holds": all(ok for ok, _ in tl),
                "detail": ", ".join(f"{n}: {k['value'] / k['limit'] * 0.85:.3f} TLF_ref" for n, (_, k) in zip(names, tl))})
    ch = [c["change_pct"] for c in cases]
    out.append({"check": "BSFC -3 % to -4.5 %", "holds": all(v is not None and -4.5 <= v <= -3.0 for v in ch),
                "detail": ", ".join(f"{n}: {v:+.2f} %" for n, v in zip(names, ch))})
    for ctl, word, sign in (("egr", "more EGR", 1), ("spark_deg", "more spark advance", 1),
                            ("wastegate", "wastegate more closed", -1)):
        d = [sign * (c["controls_opt"][ctl] - c["controls_base"][ctl]) for c in cases if ctl in c["controls_opt"]]
        out.append({"check": word, "holds": bool(d) and all(v > 0 for v in d),
                    "detail": ", ".join(f"{n}: {c['controls_base'][ctl]:.3g} -> {c['controls_opt'][ctl]:.3g}"
                                        for n, c in zip(names, cases) if ctl in c["controls_opt"])})
    return out
