"""Savitzky-Golay smoothing and differentiation, as scipy.signal.savgol_filter(mode='interp').

    slope = savgol_filter(depth, 7, 1, deriv=1, delta=0.02)      # m/s from a 50 Hz log

Written here because importing scipy.signal imports scipy.stats with it: about 0.3-0.4 s that
every `lancelet gap diagnose` and identification process paid before its first trial, for
four small filters (a diagnosis's whole simulation of a 60 s trial is about 2 s).
"""
from __future__ import annotations

import math

import numpy as np


def _fit(window: int, polyorder: int) -> np.ndarray:
    """(polyorder + 1, window): row j gives the fitted polynomial's coefficient of x^j
    (least squares over x = 0 .. window - 1, the window's own sample positions)."""
    x = np.arange(window, dtype=float)
    return np.linalg.pinv(np.vander(x, polyorder + 1, increasing=True))


def _derivative_at(coef_rows: np.ndarray, x: np.ndarray, deriv: int) -> np.ndarray:
    """(len(x), window): the deriv-th derivative of the fitted polynomial at positions x, as
    weights on the window's samples."""
    p = coef_rows.shape[0] - 1
    out = np.zeros((len(x), coef_rows.shape[1]))
    for j in range(deriv, p + 1):
        out += (math.factorial(j) / math.factorial(j - deriv)) * \
            np.outer(x ** (j - deriv), coef_rows[j])
    return out


def savgol_filter(y, window_length: int, polyorder: int, deriv: int = 0,
                  delta: float = 1.0) -> np.ndarray:
    """The polynomial of order `polyorder` fitted by least squares to each window of
    `window_length` (odd) samples, or its deriv-th derivative (per unit of `delta`, the
    sample spacing), at the window's centre; the first and last half windows from the fit
    to the first and last whole window (scipy's mode='interp')."""
    y = np.asarray(y, dtype=float)
    if y.ndim != 1:
        raise ValueError(f'y must be 1-D, got shape {y.shape}')
    w = int(window_length)
    if w % 2 != 1 or w < 1:
        raise ValueError(f'window_length must be a positive odd integer, got {window_length}')
    if not 0 <= polyorder < w:
        raise ValueError(f'polyorder must be in [0, window_length), got {polyorder}')
    if deriv < 0:
        raise ValueError(f'deriv must be >= 0, got {deriv}')
    if w > len(y):
        raise ValueError(f'window_length {w} is longer than the {len(y)} samples')
    if not delta > 0:
        raise ValueError(f'delta must be > 0, got {delta}')
    m = w // 2
    rows = _fit(w, polyorder)
    scale = 1.0 / delta ** deriv
    out = np.empty_like(y)
    centre = _derivative_at(rows, np.array([float(m)]), deriv)[0]
    out[m:len(y) - m] = np.correlate(y, centre, mode='valid') * scale
    edge = _derivative_at(rows, np.arange(m, dtype=float), deriv)
    out[:m] = edge @ y[:w] * scale
    tail = _derivative_at(rows, np.arange(w - m, w, dtype=float), deriv)
    out[len(y) - m:] = tail @ y[len(y) - w:] * scale
    return out
