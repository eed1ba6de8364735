"""The every-canonical-map tests' measured results: rows per (family, map), the results file, the check.

``tests/expected/every_map_compressor.json`` (written by ``tools/expected_every_map.py``, which runs the
same fits as the tests) holds, per family and canonical map (the 18 compressor maps; for the fixed-geometry
turbine families of :data:`TURBINE` the 5 turbine maps), whether the fit converged (and which fit stages did
not), the in-map RMS error of its own output (``ratio_rms_pct``: pressure ratio for Model II fits, flow for
zslm's Model I fit and the turbines, relative [%]) and of efficiency (``eff_rms_pts``, percentage points,
points with a measured efficiency > 0), each with its ceiling. The rule (``RULE``): ceiling = 1.2 x measured
(at least :data:`FLOOR`), so a 20 % regression on any one map fails, and tuning a family to GT35V shows up
on the other maps. A test module (ellipse, zslm, the grey-box table, the data-driven families, the
turbines) computes its rows from the fits it runs and calls :func:`mismatches`.
"""

from __future__ import annotations

import functools
import json

import numpy as np
from testpaths import COMPRESSOR_MAPS, COMPRESSOR_NAMES, REPO, TURBINE_MAPS, TURBINE_NAMES

EXPECTED = REPO / "tests" / "expected" / "every_map_compressor.json"
CEILING = 1.2
#: the smallest ceiling [% or points], a tenth of a typical map's measurement uncertainty (~0.5 %): a fit
#: that reproduces a smooth, model-generated map almost exactly (jk_effective_area on the fully choked NPSS
#: HBTF HPT to 1e-14 %, the MLPs on the NASA/NPSS maps to 0.004-0.06 %) is bounded at 0.05, not at 1.2 x
#: a number that round-off and the multistart's winner move between machines
FLOOR = 0.05
RULE = (f"per (family, map): converged (and the stages that did not) as measured; ratio_rms_pct and "
        f"eff_rms_pts <= max({CEILING} x the measured value, {FLOOR}) (fails on a 20 % regression on any map)")
#: the canonical compressor maps, by file name: an every-map test visits exactly these (never none)
EXPECTED_MAPS = (
    "eckardt_impeller_A_pressure_ratio", "eckardt_impeller_O_pressure_ratio", "gspy_radcomp10_compressor",
    "gt35v_compressor", "nasa_hecc_vaned_diffuser_12mil", "nasa_hecc_vaneless_baseline_metal_inlet_12mil",
    "nasa_hecc_vaneless_transition_duct_TD00_12mil", "nasa_hecc_vaneless_transition_duct_TD00_12mil_CLSDP0",
    "nasa_hecc_vaneless_transition_duct_TD01_12mil", "npss_axi3_2_compressor", "npss_axi5_compressor",
    "npss_hbtf_fan_compressor", "npss_hbtf_hpc_compressor", "npss_hbtf_lpc_compressor",
    "npss_n3ref_fan_compressor", "npss_n3ref_hpc_compressor", "npss_n3ref_lpc_compressor",
    "npss_ncp01_compressor",
)


#: the canonical turbine maps, by file name (the turbine families' rows)
EXPECTED_TURBINE_MAPS = ("npss_hbtf_hpt_turbine", "npss_hbtf_lpt_turbine", "npss_hpt1269_turbine",
                         "npss_lpt2269_turbine", "turbotools_fixed_turbine")
#: the turbine families of the every-map test (tests/turbine/test_turbine_real_maps.py): every one that fits
#: a fixed-geometry map; ``vgt_nozzle`` needs vane positions (no canonical turbine map has them: it is tested
#: on the synthetic VGT map)
TURBINE = ("canova_turbine", "canova_turbine_staged", "jk_effective_area", "mlp_turbine")


def turbine_map_names() -> list[str]:
    """The canonical turbine maps' stems, asserted equal to :data:`EXPECTED_TURBINE_MAPS` (5, none missing)."""
    names = [p.stem for p in TURBINE_MAPS]
    assert tuple(names) == EXPECTED_TURBINE_MAPS == tuple(sorted(n[:-4] for n in TURBINE_NAMES)), names
    return names


@functools.cache
def turbine_fits() -> dict:
    """{family: {map stem: (fit, map)}} of :data:`TURBINE` on every canonical turbine map (Model I), made once
    per process (the every-map test and the NPSS checks share them)."""
    from jturbo.io import read_map
    from jturbo.turbine import get_family

    maps = {p.stem: read_map(p) for p in TURBINE_MAPS}
    return {f: {k: (get_family(f).fit(m), m) for k, m in maps.items()} for f in TURBINE}


def turbine_rows() -> dict[str, dict[str, dict]]:
    """{family: {map stem: row}} of :func:`turbine_fits`."""
    return {f: {k: turbine_row(fit, m) for k, (fit, m) in per.items()} for f, per in turbine_fits().items()}


def turbine_row(fit, m) -> dict:
    """Row of a turbine fit (Model I) on its map: relative flow RMS [%], efficiency RMS [points]."""
    err = fit.errors(m)
    return {"converged": bool(fit.converged), "not_converged": stages_not_converged(fit),
            "ratio_output": "mass_flow", "ratio_rms_pct": float(err["flow"]["rms_pct"]),
            "eff_rms_pts": None if err["efficiency"] is None else float(err["efficiency"]["rms_pct"])}


def map_names() -> list[str]:
    """The canonical compressor maps' stems, asserted equal to :data:`EXPECTED_MAPS` (18, none missing)."""
    names = [p.stem for p in COMPRESSOR_MAPS]
    assert len(names) == 18 and tuple(names) == EXPECTED_MAPS == tuple(sorted(n[:-4] for n in COMPRESSOR_NAMES)), names
    return names


def _rms(e) -> float:
    e = np.asarray(e, float)
    return float(np.sqrt(np.mean(e**2)))


def stages_not_converged(fit) -> list[str]:
    return sorted(k for k, r in fit.results.items() if not bool(np.all(r.converged)))


def fit_row(fit, m, output: str) -> dict:
    """Row of one fit on its map: ``output`` ``"pressure_ratio"`` (Model II error) or ``"mass_flow"``."""
    if output == "pressure_ratio":
        e = (np.asarray(fit.predict_pressure_ratio(m.speed, m.mass_flow)) / m.pressure_ratio - 1.0) * 100.0
    else:
        e = (np.asarray(fit.predict_mass_flow(m.speed, m.pressure_ratio)) / m.mass_flow - 1.0) * 100.0
    row = {"converged": bool(fit.converged), "not_converged": stages_not_converged(fit),
           "ratio_output": output, "ratio_rms_pct": _rms(e), "eff_rms_pts": None}
    if m.efficiency is not None and fit.has_efficiency:
        ok = np.asarray(m.efficiency) > 0
        eta = np.asarray(fit.predict_efficiency(m.speed, m.mass_flow))
        row["eff_rms_pts"] = _rms((eta - m.efficiency)[ok] * 100.0)
    return row


#: the data-driven families of the every-map test (tests/compressor/test_every_map_data_driven.py)
DATA_DRIVEN = ("mls", "hybrid")
#: the MLP family of the every-map test (its own test there: one compiled multistart per point bucket, then
#: ~1-2 s a map); ``mlp_model1`` (Model I network, "not accurate enough to use", docs/families.md) is guarded
#: on GT35V only
MLP = ("mlp",)


def data_driven_rows() -> dict[str, dict[str, dict]]:
    """{family: {map stem: row}} of :data:`DATA_DRIVEN` (Model II, default options) on every canonical map.

    Per map one reuse scope (:func:`jturbo.compressor.memo.reuse_fits`): hybrid takes the MLS fit made just
    before (and fits its Canova member), as inside the lab."""
    from jturbo.compressor import get_family, memo
    from jturbo.io import read_map

    out: dict[str, dict[str, dict]] = {f: {} for f in DATA_DRIVEN}
    for path in COMPRESSOR_MAPS:
        m = read_map(path)
        with memo.reuse_fits():
            for f in DATA_DRIVEN:
                out[f][path.stem] = fit_row(memo.fit_once(get_family(f), m, "II"), m, "pressure_ratio")
    return out


def _opt(x) -> float | None:
    return None if x is None else float(x)


def mlp_rows() -> dict[str, dict[str, dict]]:
    """{"mlp": {map stem: row}}: the MLP (Model II, default options: the 384-start multistart) on every map."""
    from jturbo.compressor import get_family
    from jturbo.io import read_map

    out: dict[str, dict[str, dict]] = {f: {} for f in MLP}
    for path in COMPRESSOR_MAPS:
        m = read_map(path)
        for f in MLP:
            out[f][path.stem] = fit_row(get_family(f).fit(m, "II"), m, "pressure_ratio")
    return out


def accuracy_table_row(r: dict) -> dict:
    """Row from a :func:`jturbo.lab.accuracy_table.accuracy_row` dictionary (the grey-box table).

    Besides the asserted fields it keeps the table's other columns (point count, mean and largest errors,
    the NaN flag, the nominal scales): ``docs/compressor_greybox_accuracy.md`` is rendered from these rows
    (``tools/results_tables.py``); the point count, the NaN flag and the nominal scales are asserted
    equal, the means and maxima are shown only."""
    return {"converged": bool(r["converged"]), "ratio_output": r["ratio_output"],
            "ratio_rms_pct": float(r["ratio_rms_pct"]),
            "eff_rms_pts": _opt(r["eff_rms_pts"]),
            "n_points": int(r["n_points"]), "nan": bool(r["nan"]), "nominal": list(r["nominal"]),
            "ratio_mean_pct": float(r["ratio_mean_pct"]), "ratio_max_pct": float(r["ratio_max_pct"]),
            "eff_mean_pts": _opt(r["eff_mean_pts"]), "eff_max_pts": _opt(r["eff_max_pts"])}


def expected_entry(row: dict) -> dict:
    e = dict(row)
    e["ratio_ceiling"] = max(CEILING * row["ratio_rms_pct"], FLOOR)
    e["eff_ceiling"] = None if row["eff_rms_pts"] is None else max(CEILING * row["eff_rms_pts"], FLOOR)
    return e


def load() -> dict:
    return json.loads(EXPECTED.read_text())


def mismatches(family: str, rows: dict[str, dict]) -> list[str]:
    """Differences of ``rows`` ({map stem: row}) of ``family`` from the results file: maps missing or new,
    convergence, errors above their ceilings."""
    want = load()["families"][family]
    bad = [f"{family}: no row for map {k}" for k in sorted(want.keys() - rows.keys())]
    bad += [f"{family}: map {k} is not in {EXPECTED.name}" for k in sorted(rows.keys() - want.keys())]
    for k in sorted(want.keys() & rows.keys()):
        g, w = rows[k], want[k]
        for f in ("converged", "not_converged", "ratio_output", "n_points", "nan", "nominal"):
            if f in w and g.get(f) != w[f]:
                bad.append(f"{family} / {k}: {f} {g.get(f)!r}, expected {w[f]!r}")
        if not (np.isfinite(g["ratio_rms_pct"]) and g["ratio_rms_pct"] <= w["ratio_ceiling"]):
            bad.append(f"{family} / {k}: {g['ratio_output']} RMS {g['ratio_rms_pct']:.4g} % > ceiling "
                       f"{w['ratio_ceiling']:.4g} (measured {w['ratio_rms_pct']:.4g})")
        if (g["eff_rms_pts"] is None) != (w["eff_rms_pts"] is None):
            bad.append(f"{family} / {k}: efficiency RMS {g['eff_rms_pts']!r}, expected {w['eff_rms_pts']!r}")
        elif w["eff_rms_pts"] is not None and not (np.isfinite(g["eff_rms_pts"]) and g["eff_rms_pts"] <= w["eff_ceiling"]):
            bad.append(f"{family} / {k}: efficiency RMS {g['eff_rms_pts']:.4g} points > ceiling "
                       f"{w['eff_ceiling']:.4g} (measured {w['eff_rms_pts']:.4g})")
    return bad
