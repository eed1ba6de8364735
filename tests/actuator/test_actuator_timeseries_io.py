"""TimeSeries pytree and the time-series CSV reader/writer: round trip and every validation error."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from jturbo.errors import JturboError, TimeSeriesValidationError
from jturbo.io.timeseries import format_timeseries, read_actuator_experiment, read_timeseries, write_timeseries
from jturbo.timeseries import TimeSeries

HEADER = "time_s,pwm_pct,supply_voltage_V,p_tank_Pa,p_actuator_Pa,position_mm"


def _series(n=50, dt=0.001):
    t = np.arange(n) * dt
    ch = {
        "pwm_pct": np.where(t < 0.02, 20.0, 60.0),
        "supply_voltage_V": np.full(n, 13.9),
        "p_tank_Pa": 32000.0 + 10.0 * np.arange(n),
        "p_actuator_Pa": 95000.0 - 3.0 * np.arange(n),
        "position_mm": np.linspace(0.0, 2.0, n),
    }
    return TimeSeries(t, ch, {"source": "synthetic (test)", "experiment": "unit"})


def _write(tmp_path, text, name="exp.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(n=5):
    return "\n".join(f"{0.001 * i:.3f},20,13.9,32000,95000,1.0" for i in range(n))


def test_round_trip_preserves_values_and_metadata(tmp_path):
    ts = _series()
    path = write_timeseries(ts, tmp_path / "a.csv")
    back = read_timeseries(path)
    assert back.names == ts.names
    assert back.meta == ts.meta
    assert back.is_synthetic
    for k in ts.names:
        np.testing.assert_allclose(back[k], ts[k], rtol=1e-9)
    np.testing.assert_allclose(back.time_s, ts.time_s, rtol=0, atol=1e-12)
    # refuses to overwrite without the flag
    with pytest.raises(FileExistsError):
        write_timeseries(ts, tmp_path / "a.csv")
    write_timeseries(ts, tmp_path / "a.csv", overwrite=True)


def test_timeseries_is_a_pytree_and_slices():
    ts = _series()
    leaves, treedef = jax.tree_util.tree_flatten(ts)
    assert len(leaves) == 1 + len(ts.names)
    doubled = jax.tree_util.tree_map(lambda x: 2 * x, ts)
    np.testing.assert_allclose(doubled["position_mm"], 2 * ts["position_mm"])
    assert doubled.meta == ts.meta
    assert ts.downsample(10).n == 5
    s = ts.slice_time(0.01, 0.02)
    assert s.n == 11 and s.time_s[0] == pytest.approx(0.01)
    with pytest.raises(KeyError, match="has no channel 'nope'"):
        ts["nope"]


def test_subset_of_channels_and_comments(tmp_path):
    p = _write(tmp_path, "# source: measured\n#\n# note: two channels only\ntime_s,pwm_pct,supply_voltage_V\n"
                         "0.0,10,12\n0.1,20,12\n0.2,30,12\n")
    ts = read_actuator_experiment(p)
    assert ts.names == ("pwm_pct", "supply_voltage_V")
    assert ts.meta == {"source": "measured", "note": "two channels only"}
    assert not ts.is_synthetic


@pytest.mark.parametrize(
    "text, pattern, line, column",
    [
        (f"{HEADER}\n0.000,20,13.9,32000,95000,1.0\n0.001,20,13.9,32000,95000,1.0\n0.001,20,13.9,32000,95000,1.0\n",
         "does not increase", 4, "time_s"),
        (f"{HEADER}\n0.000,20,13.9,32000,95000,1.0\n0.001,20,13.9,nan,95000,1.0\n0.002,20,13.9,32000,95000,1.0\n",
         "'nan' is not a finite number", 3, "p_tank_Pa"),
        (f"{HEADER}\n0.000,20,13.9,32000,95000,1.0\n0.001,20,,32000,95000,1.0\n0.002,20,13.9,32000,95000,1.0\n",
         "empty cell", 3, "supply_voltage_V"),
        (f"{HEADER}\n0.000,20,13.9,32000,95000,1.0\n0.001,20,13.9,32000,abc,1.0\n0.002,20,13.9,32000,95000,1.0\n",
         "'abc' is not a finite number", 3, "p_actuator_Pa"),
        (f"{HEADER}\n{_rows(5)}\n0.050,20,13.9,32000,95000,1.0\n", "sampling gap", 7, "time_s"),
        (f"time_s,pwm_pct,supply_voltage_V,boost_kPa\n0,1,12,100\n0.1,1,12,100\n", "unknown channel 'boost_kPa'",
         1, "boost_kPa"),
        (f"time_s,pwm_pct,pwm_pct,supply_voltage_V\n0,1,1,12\n0.1,1,1,12\n", "appears twice", 1, "pwm_pct"),
        (f"pwm_pct,time_s,supply_voltage_V\n0,1,12\n0.1,1,12\n", "first column", 1, "pwm_pct"),
        (f"{HEADER}\n0.000,20,13.9,32000,95000\n0.001,20,13.9,32000,95000,1.0\n", "row has 5 field", 2, None),
        (f"{HEADER}\n0.000,20,13.9,32000,95000,1.0\n# late: comment\n0.001,20,13.9,32000,95000,1.0\n",
         "after the header", 3, None),
        (f"# this is not key value\n{HEADER}\n{_rows(3)}\n", "malformed metadata", 1, None),
    ],
)
def test_validation_errors_name_line_and_column(tmp_path, text, pattern, line, column):
    p = _write(tmp_path, text)
    with pytest.raises(TimeSeriesValidationError, match=pattern) as ei:
        read_timeseries(p)
    e = ei.value
    assert isinstance(e, JturboError)
    assert e.path == str(p) and str(p) in str(e)
    assert e.line == line
    assert e.column == column
    assert f"line {line}" in str(e)


def test_missing_required_inputs(tmp_path):
    p = _write(tmp_path, "time_s,pwm_pct,p_tank_Pa\n0,1,30000\n0.1,1,30000\n")
    read_timeseries(p)  # fine without requirements
    with pytest.raises(TimeSeriesValidationError, match="required channel 'supply_voltage_V' is missing"):
        read_actuator_experiment(p)


def test_binary_empty_and_gap_check_can_be_disabled(tmp_path):
    b = tmp_path / "b.csv"
    b.write_bytes(b"time_s\x00\x01")
    with pytest.raises(TimeSeriesValidationError, match="binary"):
        read_timeseries(b)
    with pytest.raises(TimeSeriesValidationError, match="no header"):
        read_timeseries(_write(tmp_path, "# source: x\n", "e.csv"))
    with pytest.raises(TimeSeriesValidationError, match="at least 2 data rows"):
        read_timeseries(_write(tmp_path, f"{HEADER}\n0,1,12,1,1,1\n", "one.csv"))
    gap = _write(tmp_path, f"{HEADER}\n{_rows(5)}\n0.050,20,13.9,32000,95000,1.0\n", "gap.csv")
    assert read_timeseries(gap, max_gap_factor=None).n == 6


def test_array_validation_and_writer_refuses_unknown_channels():
    ts = _series()
    bad = ts.with_channels(position_mm=np.where(np.arange(ts.n) == 7, np.nan, ts["position_mm"]))
    with pytest.raises(TimeSeriesValidationError, match="not finite") as ei:
        bad.validate()
    assert ei.value.row == 8 and ei.value.column == "position_mm"
    with pytest.raises(TimeSeriesValidationError, match="unknown channel 'torque'"):
        format_timeseries(ts.with_channels(torque=np.zeros(ts.n)))
    with pytest.raises(TimeSeriesValidationError, match="required channel 'p_ambient_Pa'"):
        ts.validate(required=("p_ambient_Pa",))
