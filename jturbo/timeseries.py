"""Sampled time series (measured or synthetic experiments) as a JAX pytree.

A :class:`TimeSeries` holds a strictly increasing time vector ``time_s`` [s] and any subset of the
canonical channels below, each a 1-D array of the same length, plus string metadata (``key: value``,
as in the map files; e.g. ``source: synthetic``). The arrays are pytree leaves, the metadata and the
channel names are static, so a TimeSeries can be passed through ``jax.jit``/``vmap``.

Canonical channels (SI units; the file layer :mod:`jturbo.io.timeseries` reads and writes them):

============================  =====  ==========================================================
name                          unit   meaning
============================  =====  ==========================================================
``pwm_pct``                   %      solenoid-valve PWM duty cycle command (0..100)
``supply_voltage_V``          V      supply voltage of the solenoid valve
``p_ambient_Pa``              Pa     ambient pressure
``p_tank_Pa``                 Pa     vacuum tank pressure (absolute)
``p_actuator_Pa``             Pa     actuator chamber pressure (absolute)
``position_mm``               mm     wastegate actuator rod position (0 = wastegate closed)
============================  =====  ==========================================================
"""

from __future__ import annotations

from typing import Mapping

import jax
import numpy as np

from jturbo.errors import TimeSeriesValidationError

TIME = "time_s"
CHANNEL_UNITS: dict[str, str] = {
    "pwm_pct": "%",
    "supply_voltage_V": "V",
    "p_ambient_Pa": "Pa",
    "p_tank_Pa": "Pa",
    "p_actuator_Pa": "Pa",
    "position_mm": "mm",
}
CANONICAL_CHANNELS: tuple[str, ...] = tuple(CHANNEL_UNITS)
#: inputs an actuator identification needs (the model is driven by them)
ACTUATOR_INPUTS: tuple[str, ...] = ("pwm_pct", "supply_voltage_V")
#: measured outputs the actuator model predicts
ACTUATOR_OUTPUTS: tuple[str, ...] = ("p_tank_Pa", "p_actuator_Pa", "position_mm")


@jax.tree_util.register_pytree_node_class
class TimeSeries:
    """``time_s`` (n,) and channels {name: (n,)}; ``meta`` a mapping of str -> str (static)."""

    def __init__(self, time_s, channels: Mapping[str, object], meta: Mapping[str, str] | None = None):
        self.time_s = time_s
        self.channels = dict(channels)
        self.meta = dict(meta or {})

    # -- pytree protocol ------------------------------------------------------------------------
    def tree_flatten(self):
        names = tuple(self.channels)
        leaves = (self.time_s,) + tuple(self.channels[k] for k in names)
        return leaves, (names, tuple(sorted(self.meta.items())))

    @classmethod
    def tree_unflatten(cls, aux, leaves):
        names, meta = aux
        return cls(leaves[0], dict(zip(names, leaves[1:])), dict(meta))

    # -- access -----------------------------------------------------------------------------------
    def __getitem__(self, name: str):
        if name == TIME:
            return self.time_s
        try:
            return self.channels[name]
        except KeyError:
            raise KeyError(f"time series has no channel '{name}' (it has: {', '.join(self.channels)})")

    def __contains__(self, name: str) -> bool:
        return name == TIME or name in self.channels

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.channels)

    @property
    def n(self) -> int:
        return int(np.shape(self.time_s)[0])

    @property
    def duration_s(self) -> float:
        t = np.asarray(self.time_s)
        return float(t[-1] - t[0])

    @property
    def is_synthetic(self) -> bool:
        return self.meta.get("source", "").strip().lower().startswith("synthetic")

    def __repr__(self) -> str:
        src = self.meta.get("source", "unknown source")
        return f"TimeSeries(n={self.n}, {self.duration_s:.3f} s, channels={list(self.channels)}, {src})"

    # -- derived series (numpy, host side) ---------------------------------------------------------
    def with_channels(self, **channels) -> "TimeSeries":
        new = dict(self.channels)
        new.update(channels)
        return TimeSeries(self.time_s, new, self.meta)

    def with_meta(self, **meta) -> "TimeSeries":
        m = dict(self.meta)
        m.update({k: str(v) for k, v in meta.items()})
        return TimeSeries(self.time_s, self.channels, m)

    def select(self, names) -> "TimeSeries":
        return TimeSeries(self.time_s, {k: self[k] for k in names}, self.meta)

    def slice_time(self, t0: float, t1: float) -> "TimeSeries":
        """Samples with ``t0 <= t <= t1``."""
        t = np.asarray(self.time_s)
        keep = (t >= t0) & (t <= t1)
        return TimeSeries(t[keep], {k: np.asarray(v)[keep] for k, v in self.channels.items()}, self.meta)

    def downsample(self, step: int) -> "TimeSeries":
        """Every ``step``-th sample (no filtering: measured noise stays white)."""
        if int(step) < 1:
            raise ValueError(f"downsample step must be >= 1, got {step}")
        s = slice(None, None, int(step))
        return TimeSeries(np.asarray(self.time_s)[s], {k: np.asarray(v)[s] for k, v in self.channels.items()},
                          self.meta)

    def validate(self, *, required=(), path=None) -> "TimeSeries":
        """Check shapes, finiteness and strictly increasing time; raise TimeSeriesValidationError."""
        t = np.asarray(self.time_s, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise TimeSeriesValidationError(f"time has shape {t.shape}", path=path, column=TIME,
                                            expected="a 1-D array of at least 2 samples")
        for name in required:
            if name not in self.channels:
                raise TimeSeriesValidationError(f"required channel '{name}' is missing", path=path,
                                                expected="channels " + ", ".join(required))
        for name, v in [(TIME, t)] + [(k, np.asarray(v, dtype=float)) for k, v in self.channels.items()]:
            if v.shape != t.shape:
                raise TimeSeriesValidationError(f"channel has shape {v.shape}", path=path, column=name,
                                                expected=f"shape {t.shape} like time_s")
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                raise TimeSeriesValidationError(f"value {v[bad[0]]} is not finite", path=path, row=int(bad[0]) + 1,
                                                column=name, expected="finite numbers")
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise TimeSeriesValidationError(f"time {t[i]} does not increase (previous {t[i - 1]})", path=path,
                                            row=i + 1, column=TIME, expected="strictly increasing time")
        return self
