"""pytest plugin of ``tools/mutation_check.py``: makes one fitted model wrong, so the check can see which
tests notice. Active only when ``JTURBO_MUTATE`` names a target (otherwise it changes nothing):

- a family name (compressor or turbine): every ``family.fit`` of that family returns its fit with every
  floating-point parameter multiplied by ``JTURBO_MUTATE_FACTOR`` (default 1.05), as a fitted model that
  is 5 % off would be;
- ``wiebe``: :func:`jturbo.combustion.fit.fit_pressure` reports a fit whose Wiebe parameters are multiplied
  by the factor, with the predicted pressure, RMSE and R2 recomputed from them (a perturbation of the fit's
  own parameters would be re-absorbed by the fit, so the mutation acts on what the fit reports);
- ``compensator``: the supply-voltage compensator (4.12) uses a reference voltage x the factor
  (``PWM_comp = (12 f / U) PWM_12``: 12.6 V instead of 12 V at 1.05), everywhere it is called;
- ``ranking``: the lab's ranking (:func:`jturbo.lab.comparison.ranking_table`) has its first two families
  swapped (rank numbers kept), as a wrong ordering rule would.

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


def _rebind(original, replacement) -> None:
    """Replace ``original`` by ``replacement`` in every loaded jturbo module that bound it by name."""
    import sys

    for name, module in list(sys.modules.items()):
        if name.split(".")[0] != "jturbo" or module is None:
            continue
        for attr, value in list(vars(module).items()):
            if value is original:
                setattr(module, attr, replacement)


def _mutate_compensator(factor: float) -> None:
    import jturbo.actuator.closed_loop  # noqa: F401  (the modules that import the compensator by name)
    import jturbo.mvem.boost_control  # noqa: F401
    from jturbo.actuator import control

    original = control.voltage_compensate

    def voltage_compensate(pwm12_pct, supply_V, voltage_ref_V: float = 12.0):
        return original(pwm12_pct, supply_V, voltage_ref_V * factor)

    _rebind(original, voltage_compensate)


def _mutate_ranking() -> None:
    import jturbo.lab.compare  # noqa: F401  (re-exports ranking_table)
    from jturbo.lab import comparison

    original = comparison.ranking_table

    def ranking_table(c, rank_by=None):
        df = original(c, rank_by)
        if len(df) >= 2:
            cols = [k for k in df.columns if k != "rank"]
            first, second = df.loc[0, cols].copy(), df.loc[1, cols].copy()
            df.loc[0, cols], df.loc[1, cols] = second.values, first.values
        return df

    _rebind(original, ranking_table)


def pytest_configure(config):
    target = os.environ.get(TARGET, "").strip()
    if not target:
        return
    factor = float(os.environ.get(FACTOR, "1.05"))
    if target == "wiebe":
        _mutate_wiebe(factor)
    elif target == "compensator":
        _mutate_compensator(factor)
    elif target == "ranking":
        _mutate_ranking()
    else:
        _mutate_family(target, factor)
    config.addinivalue_line("markers", f"mutated: {target} x {factor}")
