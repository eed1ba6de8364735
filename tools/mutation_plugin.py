"""pytest plugin of ``tools/mutation_check.py``: makes one fitted model wrong, so the check can see which
tests notice. Active only when ``JTURBO_MUTATE`` names a target (otherwise it changes nothing):

- a family name (compressor or turbine): every ``family.fit`` of that family returns its fit with every
  floating-point parameter multiplied by ``JTURBO_MUTATE_FACTOR`` (default 1.05), as a fitted model that
  is 5 % off would be;
- ``wiebe``: :func:`jturbo.combustion.fit.fit_pressure` reports a fit whose Wiebe parameters are multiplied
  by the factor, with the predicted pressure, RMSE and R2 recomputed from them (a perturbation of the fit's
  own parameters would be re-absorbed by the fit, so the mutation acts on what the fit reports).

Used as ``python -m pytest -p mutation_plugin`` with ``tools/`` on ``PYTHONPATH`` (the check does that).
Test-tooling only: the library is never patched outside such a run.
"""

from __future__ import annotations

import dataclasses
import os

TARGET = "JTURBO_MUTATE"
FACTOR = "JTURBO_MUTATE_FACTOR"


def _scaled(tree, factor: float):
    import jax
    import jax.numpy as jnp

    def scale(x):
        a = jnp.asarray(x)
        return a * factor if jnp.issubdtype(a.dtype, jnp.floating) else x
    return jax.tree.map(scale, tree)


def _mutate_family(name: str, factor: float) -> None:
    from jturbo.family import AbstractFamily

    original = AbstractFamily.fit

    def fit(self, *args, **kwargs):
        result = original(self, *args, **kwargs)
        if self.name != name:
            return result
        return dataclasses.replace(result, params=_scaled(result.params, factor))

    AbstractFamily.fit = fit


def _mutate_wiebe(factor: float) -> None:
    import numpy as np

    from jturbo.combustion import fit as wf
    from jturbo.combustion.single_zone import predict_measured

    original = wf.fit_pressure

    def fit_pressure(trace, **kwargs):
        f = original(trace, **kwargs)
        params = f.params._replace(wiebe=_scaled(f.params.wiebe, factor))
        inputs = wf._inputs_for(trace, f.theta_deg, kwargs.get("T_start_K"), kwargs.get("T_wall_K"))
        p = np.asarray(predict_measured(params, inputs, heat_transfer=f.heat_transfer,
                                        oversample=kwargs.get("oversample", wf.DEFAULT_OVERSAMPLE),
                                        n_picard=kwargs.get("n_picard", wf.DEFAULT_PICARD)))
        rmse = float(np.sqrt(np.mean((p - f.p_meas_Pa) ** 2)))
        return dataclasses.replace(f, params=params, p_fit_Pa=p, rmse_Pa=rmse, r2=wf._r2(f.p_meas_Pa, p))

    wf.fit_pressure = fit_pressure


def pytest_configure(config):
    target = os.environ.get(TARGET, "").strip()
    if not target:
        return
    factor = float(os.environ.get(FACTOR, "1.05"))
    if target == "wiebe":
        _mutate_wiebe(factor)
    else:
        _mutate_family(target, factor)
    config.addinivalue_line("markers", f"mutated: {target} x {factor}")
