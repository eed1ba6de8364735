"""Many default joint fits of one family as one vmapped solve (``loso`` folds of a map, or one fit per map).

Each problem is a map plus a boolean *fit mask* over its points. The fit mask becomes zero weights on
the full point set, so all problems of one map share array shapes (and maps of different sizes are
padded to a common size with masked copies of their last point) and the whole set runs as a single
:func:`jturbo.fitting.fit_batch` call: one compilation, one vmapped Levenberg–Marquardt solve per stage.

It reproduces :func:`jturbo.compressor.base.fit_joint` exactly (flow parameters by least squares of the
relative error of the predicted variable, then efficiency parameters): initial parameters and scales of
each lane come from the fitted subset only (``init_params(m.select(mask))``), so the judged points never
reach a fit, not even through the starting point. It serves the families that declare
``batched_refit = True`` (:meth:`jturbo.compressor.base.AbstractCompressorFamily.fit_masked_batch`),
which keep that joint fit as their procedure.

Masked residuals are set to exactly 0 (``jnp.where``, not a multiplication) so that a model returning
NaN at a judged point cannot poison the fit of the others.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.compressor.fitted import CompressorFit, efficiency_residual, flow_residual, map_arrays
from jturbo.compressor.scales import scales_for
from jturbo.maps import CompressorMap

#: same default as :func:`jturbo.compressor.base.fit_joint`
JOINT_MAX_STEPS = 300


@functools.lru_cache(maxsize=128)
def _masked(residual):
    """``residual`` with the residuals of unfitted points set to 0 (cached: stable identity)."""

    def masked(params, data):
        r = residual(params, data)
        return jnp.where(data["fit_mask"] > 0, r, 0.0)

    return masked


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x, float) for x in xs]), *trees)


def _padded(m: CompressorMap, mask: np.ndarray, size: int) -> tuple[dict, np.ndarray]:
    arrays = {k: np.asarray(v) for k, v in map_arrays(m).items()}
    n = m.n_points
    pad = size - n
    arrays = {k: np.concatenate([v, np.repeat(v[-1:], pad)]) for k, v in arrays.items()}
    return arrays, np.concatenate([np.asarray(mask, float), np.zeros(pad)])


def _signature(tree) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return repr(treedef), tuple(np.shape(x) for x in leaves)


def fit_joint_batch(family, problems, direction: str = "II", *, max_steps: int = JOINT_MAX_STEPS) -> list[CompressorFit]:
    """The default joint fit (:func:`jturbo.compressor.base.fit_joint`) of every ``(map, fit_mask)``
    problem, as one vmapped solve per stage (flow, then efficiency).

    Raises ``ValueError`` when the problems cannot share one solve (different parameter structures or
    transforms): callers then fit them one by one.
    """
    from jturbo.fitting import SolverOptions, fit_batch

    direction = family.check_direction(direction)
    problems = [(m, np.asarray(mask, bool)) for m, mask in problems]
    size = max(m.n_points for m, _ in problems)
    subs = [m.select(mask) for m, mask in problems]
    scales_nominal = [scales_for(s) for s in subs]
    p0s = [family.init_params(s, sc) for s, (sc, _) in zip(subs, scales_nominal)]
    trs = [family.transforms(p0) or {"flow": None, "eff": None} for p0 in p0s]
    if len({_signature(p0) for p0 in p0s}) != 1:
        raise ValueError(f"{family.name}: initial parameters differ in structure between problems")
    if len({repr(t) for t in trs}) != 1:
        raise ValueError(f"{family.name}: parameter transforms differ between problems")
    tr = trs[0]
    data, masks = [], []
    for (m, mask), (sc, _), p0 in zip(problems, scales_nominal, p0s):
        arrays, w = _padded(m, mask, size)
        arrays["eff_weight"] = arrays["eff_weight"] * w
        arrays.update(fit_mask=w, scales=sc, eff_params=p0["eff"])
        data.append(arrays)
        masks.append(w)
    res_flow = fit_batch(_masked(flow_residual(family, direction)), _stack([p0["flow"] for p0 in p0s]),
                         _stack(data), weights=np.stack(masks), transform=tr["flow"],
                         options=SolverOptions(max_steps=max_steps))
    flows = [res_flow[i] for i in range(len(problems))]
    res_effs = [None] * len(problems)
    with_eff = [i for i, s in enumerate(subs) if family.predicts_efficiency and s.efficiency is not None]
    if with_eff:
        data_e = []
        for i in with_eff:
            d = dict(data[i])
            del d["eff_params"]
            d["flow_params"] = flows[i].params
            data_e.append(d)
        res_eff = fit_batch(_masked(efficiency_residual(family)), _stack([p0s[i]["eff"] for i in with_eff]),
                            _stack(data_e), weights=np.stack([data[i]["eff_weight"] for i in with_eff]),
                            transform=tr["eff"], options=SolverOptions(max_steps=max_steps))
        for j, i in enumerate(with_eff):
            res_effs[i] = res_eff[j]
    fits = []
    for i, ((m, _), (sc, nominal), p0) in enumerate(zip(problems, scales_nominal, p0s)):
        params = {"flow": flows[i].params, "eff": p0["eff"]}
        results = {"flow": flows[i]}
        if res_effs[i] is not None:
            params["eff"] = res_effs[i].params
            results["efficiency"] = res_effs[i]
        fit = CompressorFit(family, params, sc, direction, results, nominal, map_name=m.meta.name)
        if nominal:
            fit.notes.append("nominal scales used (map lacks them): " + ", ".join(nominal))
        fits.append(fit)
    return fits
