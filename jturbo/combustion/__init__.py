"""Combustion analysis and Wiebe identification (spec 04): cylinder-pressure analysis, Wiebe burn laws,
a single-zone pressure model, Wiebe fits and stepwise regression of the Wiebe parameters.

Modules (one job each):

* :mod:`~jturbo.combustion.geometry` - slider-crank V(theta), dV/dtheta, wall area
* :mod:`~jturbo.combustion.smoothing` - Savitzky-Golay smoothing/differentiation
* :mod:`~jturbo.combustion.pegging` - pegging (intake BDC, polytropic) and TDC-offset estimation
* :mod:`~jturbo.combustion.heat_release` - apparent heat release, burned fraction, CA10/50/90, IMEP, peak
* :mod:`~jturbo.combustion.wiebe` - single and double Wiebe (pure JAX, smooth onset)
* :mod:`~jturbo.combustion.single_zone` - closed-cycle single-zone pressure model driven by a Wiebe burn
* :mod:`~jturbo.combustion.fit` - Wiebe fits to burned fraction, heat-release rate or pressure (jturbo.fitting)
* :mod:`~jturbo.combustion.stepwise` - stepwise multiple linear regression and Table 3.2-style reports
* :mod:`~jturbo.combustion.plot` - p-theta, log p-log V, heat release, fit overlays
"""

from jturbo import _config  # noqa: F401  (float64 before any array is made)
from jturbo.combustion.heat_release import HeatReleaseAnalysis, analyze_trace, energy_balance
from jturbo.combustion.single_zone import SingleZoneInputs, SingleZoneParams, simulate_pressure
from jturbo.combustion.wiebe import DoubleWiebe, SingleWiebe, burn_rate, burned_fraction

__all__ = [
    "DoubleWiebe",
    "HeatReleaseAnalysis",
    "SingleWiebe",
    "SingleZoneInputs",
    "SingleZoneParams",
    "analyze_trace",
    "burn_rate",
    "burned_fraction",
    "energy_balance",
    "simulate_pressure",
]
