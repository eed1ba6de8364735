"""The extrapolation lab (ARCHITECTURE "jturbo.lab"): error metrics, physical sanity scores, protocols."""

from jturbo.lab.compare import Comparison, compare  # noqa: E402  (the lab's entry point: jturbo.lab.compare(map, ...))

__all__ = ["Comparison", "compare"]
