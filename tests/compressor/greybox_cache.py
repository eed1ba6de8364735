"""Fits shared by the grey-box test modules (one fit per (map, family, direction) per test session)."""

from __future__ import annotations

import functools

import jturbo
from jturbo.io import read_map
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"


@functools.lru_cache(maxsize=None)
def load(path: str):
    return read_map(path)


@functools.lru_cache(maxsize=None)
def real_fit(path: str, family: str, direction: str = "II"):
    return jturbo.fit(load(path), family=family, direction=direction)


def gt35v():
    return load(str(GT35V))


def gt35v_fit(family: str, direction: str = "II"):
    return real_fit(str(GT35V), family, direction)
