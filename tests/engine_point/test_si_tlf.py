"""Acceptance 4 of issue 21: the Cursor 8 CNG SI engine (6 cyl, 115 x 125 mm, CR 11, stoichiometric)
reaches 1100 Nm at 1500 rpm with the wastegate partly closed, and reports the thermal-load factor.

The wastegate opening for 1100 Nm is found from one vmapped sweep of openings (torque falls monotonically
as the wastegate opens) and checked by solving at it.
"""

from __future__ import annotations

import numpy as np

import engine_setup as es
from jturbo.engine.cylinder import Controls

SWEEP = np.linspace(0.0, 1.0, 16)


def test_cursor8_reaches_1100_Nm_with_the_wastegate_partly_closed_and_reports_tlf():
    m = es.si_model()
    r = m.solve(Controls(timing_deg=20.0, wastegate=SWEEP, lambda_=1.0), 1500.0, pad_to=es.BATCH)
    assert r.converged.all(), set(r.reason)
    tq = r.values["torque_Nm"]
    assert np.all(np.diff(tq) < 0)  # opening the wastegate lowers boost and torque
    assert tq[0] > 1100.0 > tq[-1]
    wg = float(np.interp(1100.0, tq[::-1], SWEEP[::-1]))
    assert 0.05 < wg < 0.95  # partly closed
    pt = m.solve(Controls(timing_deg=20.0, wastegate=np.array([wg]), lambda_=1.0), 1500.0, pad_to=es.BATCH)
    assert pt.converged[0]
    assert abs(pt.values["torque_Nm"][0] / 1100.0 - 1) < 0.01
    # stoichiometric: lambda of the trapped charge is the commanded one
    assert abs(pt.values["lambda_"][0] - 1.0) < 1e-9
    tlf = r.values["tlf"]
    assert np.all(np.isfinite(tlf)) and np.all(tlf > 0)
    assert np.all(np.diff(tlf) < 0)  # more load, more fuel and a hotter burned zone: a higher thermal load
    assert 1800.0 < pt.values["T_burned_max_K"][0] < 3500.0
