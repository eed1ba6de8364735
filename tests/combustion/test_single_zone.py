"""Single-zone pressure model: closed form vs RK4, analytic motored case, heat loss."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from jturbo.combustion import geometry as geo
from jturbo.combustion.single_zone import (SingleZoneInputs, SingleZoneParams, simulate_cycle, simulate_pressure,
                                           simulate_pressure_rk4)
from jturbo.combustion.wiebe import DoubleWiebe, SingleWiebe
from jturbo.traces import EngineGeometry

G = EngineGeometry(0.086, 0.070, 0.1175, 17.0)
TH = np.arange(-114.5, 114.5 + 1e-9, 0.5)
INP = SingleZoneInputs(TH, G, 3396.2, 308.15, 440.0)
P = SingleZoneParams(DoubleWiebe(1.0, 6.0, 8.5, 70.0, 2.4, 1.1, 0.38), 340.0, 15.8, 1.42e5, -2e3, 1.5, 1.0, 1.35)


def test_closed_form_agrees_with_rk4_reference():
    for ht in (True, False):
        a = np.asarray(simulate_pressure(P, INP, heat_transfer=ht))
        b = np.asarray(simulate_pressure_rk4(P, INP, substeps=16, heat_transfer=ht))
        assert np.max(np.abs(a - b)) < 30.0  # Pa, on a 55 bar trace
        assert 50e5 < a.max() < 60e5


def test_motored_adiabatic_is_the_isentrope_and_heat_loss_lowers_pressure():
    P0 = P._replace(q_total_J=0.0, tdc_offset_deg=0.0)
    p = np.asarray(simulate_pressure(P0, INP, heat_transfer=False))
    V = np.asarray(geo.volume(TH, G, 15.8))
    assert np.allclose(p, 1.42e5 * (V[0] / V) ** 1.35, rtol=1e-13)
    cyc = {k: np.asarray(v) for k, v in simulate_cycle(P, INP).items()}
    ad = {k: np.asarray(v) for k, v in simulate_cycle(P, INP, heat_transfer=False).items()}
    assert cyc["Qw_J"][-1] > 10.0  # net loss over the cycle
    # early in compression the gas is colder than the wall (308 < 440 K): heat flows in, p above adiabatic
    cold = cyc["T_K"] < 440.0
    assert cold[0] and np.all(cyc["p_Pa"][cold][1:] > ad["p_Pa"][cold][1:])
    assert cyc["p_Pa"].max() < ad["p_Pa"].max() and cyc["p_Pa"][-1] < ad["p_Pa"][-1]
    # energy check: T from p V / (m R) starts at the given temperature
    assert float(cyc["T_K"][0]) == pytest.approx(308.15)


def test_model_is_differentiable_and_vmappable_over_traces():
    def peak(q):
        return simulate_pressure(P._replace(q_total_J=q), INP).max()

    g = float(jax.grad(peak)(340.0))
    h = 1e-3
    fd = (float(peak(340.0 + h)) - float(peak(340.0 - h))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-6) and g > 0
    Ps = jax.tree_util.tree_map(lambda x: np.stack([x, x]), P._replace(wiebe=SingleWiebe(0.0, 50.0, 2.0)))
    Ps = Ps._replace(q_total_J=np.array([300.0, 200.0]))
    out = jax.vmap(lambda p: simulate_pressure(p, INP))(Ps)
    assert out.shape == (2, TH.size) and float(out[0].max()) > float(out[1].max())
