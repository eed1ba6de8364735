"""MVEM input profiles: the CSV format of ``jturbo mvem simulate --inputs`` and the built-in scenarios.

File layout (UTF-8 text, ``,``-separated, decimal points)::

    # optional comment lines starting with '#', at the top only
    time_s,throttle_deg,wastegate,speed_rpm,lambda      <- header; lambda optional (default 1)
    0.0,30,0.3,3000,1.0
    ...

``time_s`` [s] strictly increasing (at least 2 rows); ``throttle_deg`` the VEP4 plate angle [deg] in
[0, 90]; ``wastegate`` the opening command in [0, 1] (0 = closed ... 1 = fully open; the VEP4 actuator
lag follows it); ``speed_rpm`` [rpm] in [1, 12000]; ``lambda`` [-] in [0.5, 2]. The inputs are linearly
interpolated between rows and held after the last one (a step is two rows at close times). Every problem
raises :class:`~jturbo.errors.InputValidationError` naming the file, line, data row and column.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jturbo.errors import InputValidationError

TIME = "time_s"
CHANNELS = ("throttle_deg", "wastegate", "speed_rpm", "lambda")
#: allowed range and meaning of each channel
RANGES = {"throttle_deg": (0.0, 90.0, "throttle plate angle [deg]"),
          "wastegate": (0.0, 1.0, "wastegate opening command (0 = closed ... 1 = fully open)"),
          "speed_rpm": (1.0, 12000.0, "engine speed [rpm]"),
          "lambda": (0.5, 2.0, "lambda [-]")}
DEFAULTS = {"lambda": 1.0}


class Profile(NamedTuple):
    """Input time series: ``t`` (n,) [s], ``u`` (n, 4) in the order of :data:`CHANNELS`."""

    t: np.ndarray
    u: np.ndarray
    source: str

    def column(self, name):
        return self.u[:, CHANNELS.index(name)]


def read_profile(path) -> Profile:
    """Read and validate an input-profile CSV (module docstring)."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as e:
        raise InputValidationError(f"cannot read the file ({e.strerror})", path=str(path)) from None
    except UnicodeDecodeError:
        raise InputValidationError("not a UTF-8 text file", path=str(path)) from None
    lines = text.splitlines()
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        i += 1
    if i == len(lines):
        raise InputValidationError("no header line", path=str(path), expected=",".join((TIME,) + CHANNELS))
    header = [h.strip() for h in lines[i].split(",")]
    head_line = i + 1
    expected = f"header {TIME},{','.join(CHANNELS[:3])}[,lambda]"
    for h in header:
        if h != TIME and h not in CHANNELS:
            raise InputValidationError(f"unknown column '{h}'", path=str(path), line=head_line, column=h,
                                       expected=expected)
    if len(set(header)) != len(header):
        raise InputValidationError("duplicate column", path=str(path), line=head_line, expected=expected)
    for need in (TIME,) + CHANNELS[:3]:
        if need not in header:
            raise InputValidationError(f"missing column '{need}'", path=str(path), line=head_line, expected=expected)
    rows = []
    for ln, line in enumerate(lines[i + 1:], start=head_line + 1):
        if not line.strip():
            continue
        cells = [c.strip() for c in line.split(",")]
        r = len(rows) + 1
        if len(cells) != len(header):
            raise InputValidationError(f"{len(cells)} fields, the header has {len(header)}", path=str(path),
                                       line=ln, row=r)
        vals = {}
        for name, c in zip(header, cells):
            try:
                v = float(c)
            except ValueError:
                raise InputValidationError(f"not a number: {c!r}", path=str(path), line=ln, row=r,
                                           column=name) from None
            if not math.isfinite(v):
                raise InputValidationError(f"not a finite number: {c!r}", path=str(path), line=ln, row=r,
                                           column=name, expected="a finite number")
            if name in RANGES:
                lo, hi, what = RANGES[name]
                if not lo <= v <= hi:
                    raise InputValidationError(f"{v:g} is outside [{lo:g}, {hi:g}]", path=str(path), line=ln,
                                               row=r, column=name, expected=what)
            vals[name] = v
        if rows and vals[TIME] <= rows[-1][0][TIME]:
            raise InputValidationError(f"time {vals[TIME]:g} s does not increase", path=str(path), line=ln, row=r,
                                       column=TIME, expected=f"> {rows[-1][0][TIME]:g} s")
        rows.append((vals, ln))
    if len(rows) < 2:
        raise InputValidationError(f"{len(rows)} data row(s)", path=str(path), expected="at least 2 data rows")
    t = np.array([v[TIME] for v, _ in rows])
    u = np.array([[v.get(c, DEFAULTS.get(c)) for c in CHANNELS] for v, _ in rows], float)
    return Profile(t, u, str(path))


def write_profile(profile: Profile, path) -> None:
    """Write a profile in the format :func:`read_profile` reads (the caller makes sure ``path`` is new)."""
    with Path(path).open("x") as f:
        f.write(f"# source: {profile.source}\n")
        f.write(",".join((TIME,) + CHANNELS) + "\n")
        for ti, ui in zip(profile.t, profile.u):
            f.write(",".join([repr(float(ti))] + [repr(float(x)) for x in ui]) + "\n")


def _steps(knots, duration_s, ramp_s=1e-3):
    """Rows of piecewise-constant inputs: ``knots`` = [(t, {channel: value}), ...] (changes at t)."""
    cur = dict(knots[0][1])
    t, u = [0.0], [[cur[c] for c in CHANNELS]]
    for tk, change in knots[1:]:
        t.append(tk)
        u.append([cur[c] for c in CHANNELS])
        cur.update(change)
        t.append(tk + ramp_s)
        u.append([cur[c] for c in CHANNELS])
    t.append(duration_s)
    u.append([cur[c] for c in CHANNELS])
    return np.array(t), np.array(u, float)


#: built-in scenarios: (description, knots, duration [s])
SCENARIOS = {
    "steps": ("3000 rpm, lambda 1: throttle 30 -> 60 deg at 1 s, wastegate command 0.3 -> 0.1 at 4 s",
              [(0.0, {"throttle_deg": 30.0, "wastegate": 0.3, "speed_rpm": 3000.0, "lambda": 1.0}),
               (1.0, {"throttle_deg": 60.0}), (4.0, {"wastegate": 0.1})], 10.0),
    "part_load": ("3000 rpm, lambda 1: throttle 25 -> 35 deg at 1 s, wastegate command 0.3 -> 0.1 at 4 s (10 s)",
                  [(0.0, {"throttle_deg": 25.0, "wastegate": 0.3, "speed_rpm": 3000.0, "lambda": 1.0}),
                   (1.0, {"throttle_deg": 35.0}), (4.0, {"wastegate": 0.1})], 10.0),
    "benchmark": ("3000 rpm: throttle 30 -> 60 deg at 2 s, wastegate 0.3 -> 0.1 at 8 s, 60 -> 40 deg at 14 s (20 s)",
                  [(0.0, {"throttle_deg": 30.0, "wastegate": 0.3, "speed_rpm": 3000.0, "lambda": 1.0}),
                   (2.0, {"throttle_deg": 60.0}), (8.0, {"wastegate": 0.1}), (14.0, {"throttle_deg": 40.0})], 20.0),
}


def scenario(name: str) -> Profile:
    """A built-in scenario (:data:`SCENARIOS`) as a :class:`Profile`."""
    if name not in SCENARIOS:
        raise InputValidationError(f"unknown scenario '{name}'", expected="one of " + ", ".join(sorted(SCENARIOS)))
    what, knots, duration = SCENARIOS[name]
    t, u = _steps(knots, duration)
    return Profile(t, u, f"built-in scenario '{name}': {what}")
