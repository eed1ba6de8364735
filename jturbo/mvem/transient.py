"""Transient simulation of an MVEM over an input profile (no I/O): the numerics of ``jturbo mvem simulate``.

:func:`simulate_profile` starts from the steady state of the first input row (root solve,
:mod:`jturbo.mvem.steady`; if it does not converge, from the configuration's initial state, and says so),
integrates the ODE of :mod:`jturbo.mvem.model` (diffrax Kvaerno5, PI step control) with the inputs
linearly interpolated between the profile rows, and evaluates the model's named outputs at the samples
``t0, t0 + 1/rate, ...``. A failed integration raises :class:`SimulationError` (never NaN traces).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.errors import JturboError
from jturbo.mvem.model import InterpolatedInputs, Model, SolverOptions, compiled_simulate, named_outputs
from jturbo.mvem.profile import CHANNELS, Profile
from jturbo.mvem.steady import compiled_steady_point


class SimulationError(JturboError, RuntimeError):
    """The ODE integration failed (step-size underflow, too many steps, non-finite states)."""


def model_inputs(model: Model, u_profile):
    """Profile columns (:data:`~jturbo.mvem.profile.CHANNELS`) reordered as ``model.inputs``."""
    u_profile = np.asarray(u_profile, float)
    return np.stack([u_profile[:, CHANNELS.index(name)] for name in model.inputs], axis=-1)


def sample_times(profile: Profile, rate_hz: float) -> np.ndarray:
    """``t0, t0 + 1/rate, ...`` up to the last profile time (which is always included)."""
    t0, t1 = float(profile.t[0]), float(profile.t[-1])
    n = int(np.floor((t1 - t0) * rate_hz + 1e-9))
    t = t0 + np.arange(n + 1) / rate_hz
    return t if np.isclose(t[-1], t1) else np.append(t, t1)


def simulate_profile(model: Model, params, y_init, profile: Profile, rate_hz: float = 100.0,
                     options: SolverOptions = SolverOptions()) -> dict:
    """``{"t", "inputs" {name: (T,)}, "outputs" {name: (T,)}, "states" (T, n), "initial_state"}``."""
    us = model_inputs(model, profile.u)
    start = compiled_steady_point(model)(params, jnp.asarray(us[0]), y_init)
    if bool(start["converged"]):
        y0, how = start["y"], "steady state of the first input row"
    else:
        y0, how = jnp.asarray(y_init), "the configuration's initial state (the steady root solve did not converge)"
    t = sample_times(profile, rate_hz)
    ys = compiled_simulate(model, options)(params, y0, InterpolatedInputs(jnp.asarray(profile.t), jnp.asarray(us)),
                                           jnp.asarray(t))
    ys = np.asarray(ys)
    if not np.all(np.isfinite(ys)):
        raise SimulationError(f"the ODE integration of '{model.name}' failed (solver {options.solver}, "
                              f"max_steps {options.max_steps}); no results written")
    u_t = np.stack([np.interp(t, profile.t, us[:, k]) for k in range(us.shape[1])], axis=-1)
    outs = _outputs(model)(params, jnp.asarray(ys), jnp.asarray(u_t))
    return {"t": t, "inputs": {name: u_t[:, k] for k, name in enumerate(model.inputs)},
            "outputs": {k: np.asarray(v) for k, v in outs.items()}, "states": ys, "initial_state": how}


@functools.lru_cache(maxsize=128)
def _outputs(model: Model):
    return jax.jit(jax.vmap(lambda p, y, u: named_outputs(model, p, y, u), in_axes=(None, 0, 0)))
