"""Acceptance 5 of issue 23: MVEM parameters recovered from a noisy simulated transient by LM through diffrax.

Truth: vep4_bounded with its published turbo inertia J, turbo friction xi and intercooler restriction H_ic.
Data: the built-in 'part_load' scenario (3000 rpm, throttle 25 -> 35 deg, wastegate 0.3 -> 0.1), pressures before
and after the intercooler, intake and exhaust manifold pressure and turbo speed sampled at 10 Hz, plus white
noise of known std. The data come from an independent solve (adaptive Tsit5, rtol 1e-10), the fit runs through
the identification solver (Tsit5, constant 1 ms steps). Start 30 %/-40 %/25 % off. One compiled LM
(forward-mode Jacobian), used twice: noise-free and noisy data.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jturbo.mvem import identify as ID
from jturbo.mvem import profile as PF
from jturbo.mvem import vep4
from jturbo.mvem.model import SolverOptions
from jturbo.mvem.steady import compiled_steady_point
from jturbo.mvem.transient import model_inputs

OUTPUTS = ("p_c_Pa", "p_ic_Pa", "p_im_Pa", "p_em_Pa", "omega_tc_rad_s")
SIGMA = np.array([300.0, 300.0, 300.0, 300.0, 20.0])  # [Pa, Pa, Pa, rad/s]
NAMES = ("J", "xi", "H_ic")
START = {"J": 1.3, "xi": 0.6, "H_ic": 1.25}


@pytest.fixture(scope="module")
def problem():
    model, params, lim = vep4.config("vep4_bounded")
    prof = PF.scenario("part_load")
    us = model_inputs(model, prof.u)
    y0 = compiled_steady_point(model)(params, jnp.asarray(us[0]), lim["y_init"])["y"]
    t_obs = np.linspace(0.0, 10.0, 101)
    truth_solver = SolverOptions(solver="tsit5", rtol=1e-10, atol=1e-12, max_steps=200_000)
    clean = np.asarray(ID.simulate_outputs(model, params, y0, prof.t, us, t_obs, OUTPUTS, truth_solver))
    truth = {k: float(ID.get_parameter(params, k)) for k in NAMES}
    theta0 = {k: truth[k] * START[k] for k in NAMES}
    return model, params, y0, prof.t, us, t_obs, clean, truth, theta0


def test_noise_free_transient_recovers_the_parameters(problem):
    model, params, y0, ts, us, t_obs, clean, truth, theta0 = problem
    assert np.all(np.isfinite(clean))
    fit = ID.identify(model, params, y0, ts, us, t_obs, clean, SIGMA, OUTPUTS, theta0)
    print(fit)
    assert fit.converged
    for k in NAMES:
        assert fit.estimate[k] == pytest.approx(truth[k], rel=1e-4), k  # the two solvers differ by ~1e-8


def test_noisy_transient_recovers_the_parameters_within_3_standard_errors(problem):
    model, params, y0, ts, us, t_obs, clean, truth, theta0 = problem
    rng = np.random.default_rng(7)
    obs = clean + SIGMA * rng.standard_normal(clean.shape)
    fit = ID.identify(model, params, y0, ts, us, t_obs, obs, SIGMA, OUTPUTS, theta0)
    print(fit)
    assert fit.converged
    for k in NAMES:
        se = fit.std_error[k]
        assert np.isfinite(se) and 0 < se < 0.3 * truth[k], (k, se)
        assert abs(fit.estimate[k] - truth[k]) <= 3.0 * se, (k, fit.estimate[k], truth[k], se)
    # the noise level is what the residuals say: chi^2 / dof close to 1
    dof = fit.n_residuals - len(NAMES)
    assert 0.8 < 2.0 * fit.cost / dof < 1.2


def test_unknown_parameter_is_a_clear_error(problem):
    model, params, y0, ts, us, t_obs, clean, _, _ = problem
    with pytest.raises(ID.ModelError, match="unknown identification parameter 'V_im'"):
        ID.identify(model, params, y0, ts, us, t_obs, clean, SIGMA, OUTPUTS, {"V_im": 1.0})
