"""jturbo.lab.metrics.error_stats against hand-computed values."""

import math

import numpy as np
import pytest

from jturbo.lab.metrics import MetricsInputError, error_stats, errors_pct


def test_relative_errors_by_hand():
    # errors: (1.1-1)/1 = +10 %, (1.8-2)/2 = -10 %, (4.2-4)/4 = +5 %
    s = error_stats([1.1, 1.8, 4.2], [1.0, 2.0, 4.0], kind="relative")
    assert s["n"] == 3
    assert s["mean_pct"] == pytest.approx(5.0 / 3.0, rel=1e-12)
    assert s["rms_pct"] == pytest.approx(math.sqrt((100 + 100 + 25) / 3), rel=1e-12)
    # population std: sqrt(mean(e^2) - mean^2) = sqrt(75 - 25/9)
    assert s["std_pct"] == pytest.approx(math.sqrt(75.0 - 25.0 / 9.0), rel=1e-12)
    assert s["max_pct"] == pytest.approx(10.0, rel=1e-12)


def test_absolute_errors_in_points_and_max_of_magnitude():
    # efficiency fractions: errors 100*(0.70-0.72) = -2, 100*(0.80-0.79) = +1 points
    s = error_stats(np.array([0.70, 0.80]), np.array([0.72, 0.79]), kind="absolute")
    assert s["mean_pct"] == pytest.approx(-0.5, abs=1e-12)
    assert s["std_pct"] == pytest.approx(1.5, abs=1e-12)
    assert s["rms_pct"] == pytest.approx(math.sqrt(2.5), abs=1e-12)
    assert s["max_pct"] == pytest.approx(2.0, abs=1e-12)  # |-2| > |+1|
    assert s["n"] == 2


def test_errors_pct_pointwise():
    np.testing.assert_allclose(errors_pct([2.0, 3.0], [2.5, 2.0]), [-20.0, 50.0], rtol=1e-14)


@pytest.mark.parametrize(
    "pred, meas, kind, match",
    [
        ([1.0], [1.0, 2.0], "relative", "1 predictions for 2"),
        ([], [], "relative", "no points"),
        ([np.nan], [1.0], "relative", "prediction 0 is nan"),
        ([1.0], [np.inf], "absolute", "measurement 0 is inf"),
        ([1.0], [0.0], "relative", "relative error is undefined"),
        ([1.0], [1.0], "squared", "unknown error kind"),
    ],
)
def test_bad_input_is_a_clear_error(pred, meas, kind, match):
    with pytest.raises(MetricsInputError, match=match):
        error_stats(pred, meas, kind=kind)
