"""Checks of numbers at the edge of a core class: each names the value it refuses."""
from __future__ import annotations

import math


def non_negative(name: str, v: float) -> float:
    """v as a float; ValueError naming `name` unless it is finite and >= 0 (a gain)."""
    v = float(v)
    if not math.isfinite(v) or v < 0:
        raise ValueError(f'{name} must be a finite non-negative number, got {v!r}')
    return v


def time_step(dt: float) -> float:
    """dt as a float; ValueError unless it is a positive finite number of seconds."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f'dt must be a positive finite time step in s, got {dt!r}')
    return float(dt)
