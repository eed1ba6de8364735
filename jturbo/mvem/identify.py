"""Identification of MVEM parameters through transients (issue 23, acceptance 5).

Fit a chosen subset ``theta`` of the parameter pytree (addressed by paths such as
``("shafts", "turbo", "J")``) to sampled outputs of a transient by Levenberg-Marquardt
(:func:`jturbo.fitting.least_squares`, the project's LM engine) with the Jacobian by forward-mode
differentiation through the ODE solution (diffrax ``ForwardMode`` adjoint). The solver here
(:data:`ID_OPTIONS`) is the explicit Tsit5 with constant 1 ms steps, for two measured reasons
(docs/notes/mvem.md): forward mode through Kvaerno5's Newton stage solves failed on the VEP4 transients
(the tangent of a rejected step's failed stage solve is NaN and lineax raises on it inside the jit), and
with adaptive step control the forward-mode tangents of some parameters (turbo friction, intercooler H)
were wrong by up to 1e7 x against central finite differences (the tangent runs through the step-size
choices), while with constant steps they agree to 1e-8. 1 ms is inside Tsit5's stability region at part
load (throttle <= ~35 deg); at wide-open throttle the intake-manifold mode (~1.6e4 1/s) needs ~0.2 ms.
Residuals are the output errors divided by the stated measurement standard deviation of each output:

    r_ij(theta) = (y_j(t_i; theta) - y_ij^meas) / sigma_j

so ``s^2 (J^T J)^-1`` of the LM result is the parameter covariance (standard errors ``param_std``).
The LM unknowns are the factors ``f_k = theta_k / theta0_k`` (``Positive``): the parameters span 1e-7 ...
1e9 in SI units, and the covariance's rank test (singular values above ``max(m, n) eps s_max`` of the
physical-space Jacobian) would call a well-determined H_ic "not identifiable" next to J in kg m^2.
Assumptions: the inputs are known exactly, and the initial state is known (measured at rest before the
transient) — it is not re-solved for each ``theta``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jturbo.mvem.model import InterpolatedInputs, Model, ModelError, SolverOptions, named_outputs, simulate

#: named parameter paths into the MVEM parameter pytree (``params[a][b][c]``)
PARAMETER_PATHS = {
    "J": ("shafts", "turbo", "J"),  # turbo inertia [kg m^2]
    "xi": ("shafts", "turbo", "xi"),  # turbo viscous friction [N m s]
    "H_ic": ("links", "intercooler", "H"),  # intercooler restriction constant [Pa^2 s^2/(K kg^2)]
    "H_af": ("links", "air_filter", "H"),  # air-filter restriction constant
    "H_ex": ("links", "exhaust_system", "H"),  # exhaust-system restriction constant
}

ID_OPTIONS = SolverOptions(solver="tsit5", fixed_dt=1e-3, max_steps=100_000, adjoint="forward")


def get_parameter(params, name):
    a, b, c = _path(name)
    return params[a][b][c]


def with_parameters(params, theta: dict):
    """A copy of ``params`` with the named entries of ``theta`` (:data:`PARAMETER_PATHS`) replaced."""
    new = {k: (dict(v) if isinstance(v, dict) else v) for k, v in params.items()}
    for name, value in theta.items():
        a, b, c = _path(name)
        new[a] = dict(new[a])
        new[a][b] = dict(new[a][b])
        new[a][b][c] = value
    return new


def _path(name):
    if name not in PARAMETER_PATHS:
        raise ModelError(f"unknown identification parameter '{name}' (expected one of {', '.join(PARAMETER_PATHS)})")
    return PARAMETER_PATHS[name]


def simulate_outputs(model: Model, params, y0, ts_in, us_in, t_obs, outputs: tuple, options=ID_OPTIONS):
    """The named ``outputs`` of the model at ``t_obs`` (T, k), inputs linearly interpolated in (ts_in, us_in)."""
    inputs = InterpolatedInputs(jnp.asarray(ts_in), jnp.asarray(us_in))
    ys, _ = simulate(model, params, y0, inputs, t_obs, options)
    u_t = jax.vmap(inputs.evaluate)(jnp.asarray(t_obs))
    outs = jax.vmap(lambda y, u: named_outputs(model, params, y, u))(ys, u_t)
    return jnp.stack([outs[k] for k in outputs], axis=-1)


@functools.lru_cache(maxsize=128)
def residual_function(model: Model, names: tuple, outputs: tuple, options: SolverOptions = ID_OPTIONS):
    """``residual(theta, data)`` (one identity per model/parameter set/outputs: the LM compile-cache key)."""

    def residual(factors, data):
        params = with_parameters(data["params"], {k: factors[k] * data["theta0"][k] for k in names})
        y = simulate_outputs(model, params, data["y0"], data["ts_in"], data["us_in"], data["t_obs"], outputs, options)
        return ((y - data["obs"]) / data["sigma"]).ravel()

    return residual


class TransientFit(NamedTuple):
    names: tuple
    estimate: dict  # name -> fitted value
    std_error: dict  # name -> standard error
    start: dict
    converged: bool
    message: str
    n_steps: int
    cost: float
    n_residuals: int
    timings: dict


def identify(model: Model, params, y0, ts_in, us_in, t_obs, obs, sigma, outputs: tuple, theta0: dict,
             options: SolverOptions = ID_OPTIONS, max_steps: int = 40) -> TransientFit:
    """Fit ``theta0``'s parameters to ``obs`` (T, k) of ``outputs`` at ``t_obs`` (module docstring)."""
    from jturbo.fitting import Positive, least_squares
    from jturbo.fitting import SolverOptions as FitOptions

    names = tuple(theta0)
    for n in names:
        _path(n)
    obs = np.asarray(obs, float)
    if not np.all(np.isfinite(obs)):
        raise ModelError("identification data hold non-finite values")
    th0 = {k: float(v) for k, v in theta0.items()}
    if not all(np.isfinite(v) and v > 0 for v in th0.values()):
        raise ModelError(f"identification start values must be finite and > 0, got {th0}")
    res = least_squares(
        residual_function(model, names, tuple(outputs), options), {k: 1.0 for k in names},
        {"params": params, "theta0": th0, "y0": jnp.asarray(y0), "ts_in": jnp.asarray(ts_in),
         "us_in": jnp.asarray(us_in), "t_obs": jnp.asarray(t_obs), "obs": jnp.asarray(obs),
         "sigma": jnp.asarray(sigma, float)},
        transform={k: Positive() for k in names}, options=FitOptions(max_steps=max_steps))
    return TransientFit(names, {k: float(res.params[k]) * th0[k] for k in names},
                        {k: float(res.param_std[k]) * th0[k] for k in names}, th0, bool(res.converged),
                        str(res.message), int(res.n_steps), float(res.cost), int(res.n_residuals), dict(res.timings))
