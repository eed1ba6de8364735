"""The extrapolation lab (ARCHITECTURE "jturbo.lab"): error metrics, physical sanity scores, protocols."""
