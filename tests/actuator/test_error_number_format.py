"""Issue 18 item 14: numbers in error messages read as numbers, not as ``np.float64(0.099)`` (repr of a
numpy scalar)."""

from __future__ import annotations

import numpy as np
import pytest

from jturbo.errors import MapValidationError, TimeSeriesValidationError
from jturbo.io.surge import check_surge_points
from jturbo.io.timeseries import read_timeseries

HEADER = "time_s,pwm_pct,supply_voltage_V,p_tank_Pa,p_actuator_Pa,position_mm"


def test_non_increasing_time_names_the_times_as_plain_numbers(tmp_path):
    p = tmp_path / "exp.csv"
    p.write_text(f"{HEADER}\n0.098,20,13.9,32000,95000,1.0\n0.099,20,13.9,32000,95000,1.0\n"
                 "0.099,20,13.9,32000,95000,1.0\n")
    with pytest.raises(TimeSeriesValidationError) as e:
        read_timeseries(p)
    msg = str(e.value)
    assert "time 0.099 s does not increase (previous row 0.099 s)" in msg
    assert "np.float64" not in msg


def test_surge_point_out_of_range_names_the_value_as_a_plain_number():
    with pytest.raises(MapValidationError) as e:
        check_surge_points(np.array([[0.1, 1.5], [-0.25, 2.0]]))
    msg = str(e.value)
    assert "value -0.25 is out of range" in msg and "np.float64" not in msg
