"""Which map family matters: the same engine sweep with several families fitted to the same map (issue 21).

:func:`family_sensitivity` builds one :class:`~jturbo.engine.operating_point.OperatingPointModel` per
compressor fit (all fitted to the same compressor map; the turbine, engine, cylinder and air path shared),
solves the same sweep of controls x speeds with each, and reports per point and per output

    spread = (max - min) / |mean|    over the families that converged at that point       [-]

for boost pressure, turbo speed, BSFC and turbine-outlet temperature, split into the points inside the
measured compressor map (every family's operating point inside: no extrapolation flag) and the points
outside it (below the lowest speed line, beyond choke, ...). A point where a family did not converge counts
in ``n_failed`` of that family and is left out of the spread. The fits are passed in (the caller fits them,
e.g. with :func:`jturbo.fit`), so this module stays below the lab and CLI layers.
"""

from __future__ import annotations

import numpy as np

from jturbo.engine.air_path import FittedCompressor
from jturbo.errors import JturboError

#: outputs compared between families
STUDY_OUTPUTS = ("boost_Pa", "turbo_rpm", "bsfc_g_kWh", "T_turbine_out_K")


def family_sensitivity(compressor_fits: dict, compressor_map, turbine, engine, cylinder, controls, speed_rpm,
                       *, air=None, friction=None, scaling=None, pad_to=None) -> dict:
    """Solve the same sweep with each compressor fit; see the module docstring.

    Args:
        compressor_fits: ``{family name: fit}`` (at least two), all of ``compressor_map``.
        turbine: a :class:`~jturbo.engine.air_path.FittedTurbine`; engine, cylinder: as for the model.
        controls, speed_rpm: the sweep (broadcast together, as :meth:`OperatingPointModel.solve`).
        scaling: compressor :class:`~jturbo.engine.air_path.MapScaling` (default unscaled).

    Returns ``{"families", "points": {family: OperatingPoints}, "inside" (bool array), "spread": {output:
    array (NaN where fewer than two families converged)}, "summary": {"inside"|"outside": {output:
    {"max_pct", "mean_pct", "n"}}}, "n_failed": {family: int}}``.
    """
    from jturbo.engine.air_path import AirPath, MapScaling
    from jturbo.engine.friction import ChenFlynn
    from jturbo.engine.operating_point import OperatingPointModel

    if len(compressor_fits) < 2:
        raise JturboError("the family study needs at least two compressor fits of the same map")
    air = AirPath() if air is None else air
    friction = ChenFlynn() if friction is None else friction
    scaling = MapScaling() if scaling is None else scaling
    points = {}
    for name, fit in compressor_fits.items():
        model = OperatingPointModel(engine, cylinder, FittedCompressor(fit, compressor_map, scaling), turbine, air,
                                    friction)
        points[name] = model.solve(controls, speed_rpm, pad_to=pad_to)
    names = list(points)
    conv = np.stack([points[n].converged for n in names])
    outside = np.stack([points[n].compressor_extrapolated & points[n].converged for n in names]).any(0)
    inside = ~outside & conv.all(0)
    spread, summary = {}, {"inside": {}, "outside": {}}
    for k in STUDY_OUTPUTS:
        v = np.stack([points[n].values[k] for n in names])
        ok = np.isfinite(v)
        cnt = ok.sum(0)
        vmax = np.where(ok, v, -np.inf).max(0)
        vmin = np.where(ok, v, np.inf).min(0)
        mean = np.where(ok, v, 0.0).sum(0) / np.maximum(cnt, 1)
        s = np.where(cnt >= 2, (vmax - vmin) / np.abs(np.where(cnt >= 2, mean, 1.0)), np.nan)
        spread[k] = s
        for label, mask in (("inside", inside), ("outside", outside)):
            sel = s[mask & np.isfinite(s)]
            summary[label][k] = {"max_pct": float(100 * sel.max()) if sel.size else None,
                                 "mean_pct": float(100 * sel.mean()) if sel.size else None, "n": int(sel.size)}
    return {"families": names, "points": points, "inside": inside, "outside": outside, "spread": spread,
            "summary": summary, "n_failed": {n: int((~points[n].converged).sum()) for n in names}}
