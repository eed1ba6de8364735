"""An analytic stand-in for the CNG operating-point model with the outputs of jturbo.studies.cng.OUTPUTS
(same controls, parameters and output order), cheap to compile: the fast tests of the study code path
(served model, TLF fit, base calibration, SQP, report, figures) run on it, and SciPy SLSQP on the same
functions is the independent truth of its optimum.

    boost = 1 + 2.2 (1 - wastegate) [bar];   m_f = 0.5 boost (1 - EGR) N/1000 [g/s per cylinder]
    eta = 0.40 - 6e-4 (spark - 15 - 40 EGR)^2 + 0.03 EGR - 0.15 EGR^2   (MBT moves with dilution)
    T_max = 2900 (1 - 1.2 EGR) (1 + 0.004 (spark - 15)) [K]
    torque = eta W_fuel LHV / omega - 60 N m,  W_fuel = 6 m_f / 1000 [kg/s],  BSFC = W_fuel / P_b 3.6e9
    wall heat Q_w = 900 m_f^0.8 (T_max / 1000)^1.0 [W]    (so the TLF fit (3.6) must return 0.8, 1.0)
"""

from __future__ import annotations

import jax.numpy as jnp

N_CYL = 6
LHV = 47.0e6
ALPHA, BETA = 0.8, 1.0


def surrogate(u, p):
    spark, egr, wg = u[0], u[1], u[2]
    speed, alpha, beta = p[0], p[1], p[2]
    boost = 1.0 + 2.2 * (1.0 - wg)
    m_f = 0.5 * boost * (1.0 - egr) * speed / 1000.0
    eta = 0.40 - 6e-4 * (spark - 15.0 - 40.0 * egr) ** 2 + 0.03 * egr - 0.15 * egr ** 2
    tmax = 2900.0 * (1.0 - 1.2 * egr) * (1.0 + 0.004 * (spark - 15.0))
    w_fuel = N_CYL * m_f / 1000.0
    omega = speed * jnp.pi / 30.0
    torque = eta * w_fuel * LHV / omega - 60.0
    p_b = torque * omega
    bsfc = w_fuel / p_b * 3.6e9
    tlf = m_f ** alpha * (tmax / 1000.0) ** beta
    q_w = 900.0 * m_f ** ALPHA * (tmax / 1000.0) ** BETA
    return jnp.stack([torque, bsfc, tlf, tmax, w_fuel, q_w, boost, 60.0 * boost * (1 + 0.01 * spark),
                      900.0 + 100.0 * wg, torque * 4 * jnp.pi / 0.0078 / 1e5, 8e4 * boost, 0.0 * spark])
