"""The lab's error metrics: :mod:`jturbo.metrics` (moved there so that :mod:`jturbo.api` does not import
the lab), re-exported here under their old names."""

from jturbo.metrics import KINDS, MetricsInputError, error_stats, errors_pct

__all__ = ["KINDS", "MetricsInputError", "error_stats", "errors_pct"]
