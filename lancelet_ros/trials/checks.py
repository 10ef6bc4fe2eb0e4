"""Checks on a trial log's columns: NaN rows, time, single-sample outliers.

Single-sample outliers (the Haizhe depth spikes: one reading 0.1-0.5 m off between neighbours
that agree to a few cm) are found by a robust test against the neighbours, not by a filter:

    L_i, R_i = median of the `half` samples before i, median of the `half` samples after i
    r_i      = distance of x_i outside the interval [min(L_i, R_i), max(L_i, R_i)]
               (near the ends, the shorter side; the first and the last sample, which have
               one side only: outside the range of their `half` neighbours and of the robust
               (Theil-Sen) line through them, extrapolated, so that neither a slope nor the
               noise of a one-sided guess makes an end sample an outlier)
    sigma    = 1.4826 median|x_{i+1} - x_i| / sqrt(2)   (the channel's noise, robust; at least
               its quantisation step, the smallest non-zero |x_{i+1} - x_i|)
    outlier  : |r_i| > threshold sigma

A step or a ramp stays inside [L_i, R_i] (r = 0), so only a sample that leaves both sides of
its neighbourhood in the same direction counts; the MAD-type scale makes the test immune to the
outliers themselves. The reader reports what it finds (count and times, TrialLog.outliers and
warnings) and leaves the data alone; TrialLog.without_outliers() interpolates over them.
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.sensors.channels import ANGLE_CHANNELS  # wrapped into (-pi, pi]

DEFAULT_THRESHOLD = 6.0       # robust standard deviations (Gaussian noise: ~1e-9 false alarms)
DEFAULT_HALF_WINDOW = 3       # samples each side


def _median_before(x: np.ndarray, half: int) -> np.ndarray:
    """m[i] = median(x[i-half:i]) (fewer at the start; NaN at i = 0)."""
    n = x.size
    out = np.full(n, np.nan)
    if n > half:
        w = np.lib.stride_tricks.sliding_window_view(x, half)     # w[j] = x[j:j+half]
        out[half:] = np.median(w, axis=1)[:n - half]
    for i in range(1, min(half, n)):
        out[i] = np.median(x[:i])
    return out


def noise_scale(x: np.ndarray) -> float:
    """Robust noise standard deviation of a sampled channel (see the module doc)."""
    d = np.abs(np.diff(np.asarray(x, dtype=float)))
    d = d[np.isfinite(d)]
    if d.size == 0:
        return 0.0
    nonzero = d[d > 0.0]
    quantum = float(nonzero.min()) if nonzero.size else 0.0
    return max(1.4826 * float(np.median(d)) / np.sqrt(2.0), quantum)


def outlier_scores(x: np.ndarray, half: int = DEFAULT_HALF_WINDOW) -> np.ndarray:
    """r_i of the module doc: how far each sample lies outside its neighbours' range."""
    x = np.asarray(x, dtype=float)
    left = _median_before(x, half)
    right = _median_before(x[::-1], half)[::-1]
    lo = np.fmin(left, right)        # fmin/fmax: the one side there is at the ends
    hi = np.fmax(left, right)
    r = np.zeros(x.size)
    r = np.where(x > hi, x - hi, r)
    r = np.where(x < lo, x - lo, r)
    if x.size > 2:
        r[0] = _outside(x[0], x[1:1 + half])
        r[-1] = _outside(x[-1], x[-2:-2 - half:-1])
    return np.nan_to_num(r)


def _outside(x0: float, y: np.ndarray) -> float:
    """How far x0 lies outside the range of y and of y's line extrapolated to x0's place."""
    pred = _extrapolated(y)
    lo, hi = min(pred, float(y.min())), max(pred, float(y.max()))
    return x0 - hi if x0 > hi else (x0 - lo if x0 < lo else 0.0)


def _extrapolated(y: np.ndarray) -> float:
    """The Theil-Sen line through y[k] at k = 1, 2, ..., evaluated at k = 0."""
    k = np.arange(1, y.size + 1, dtype=float)
    if y.size < 2:
        return float(y[0])
    i, j = np.triu_indices(y.size, 1)
    slope = float(np.median((y[j] - y[i]) / (k[j] - k[i])))
    return float(np.median(y - slope * k))


def find_outliers(x: np.ndarray, threshold: float = DEFAULT_THRESHOLD,
                  half: int = DEFAULT_HALF_WINDOW) -> np.ndarray:
    """Indices of the single-sample outliers of x (the test of the module doc)."""
    if not threshold > 0:
        raise ValueError(f'outlier threshold must be > 0 robust sigmas, got {threshold}')
    if half < 1:
        raise ValueError(f'outlier half window must be >= 1 sample, got {half}')
    x = np.asarray(x, dtype=float)
    if x.size < 3 or not np.all(np.isfinite(x)):
        return np.zeros(0, dtype=int)
    sigma = noise_scale(x)
    if sigma == 0.0:
        return np.zeros(0, dtype=int)          # a constant channel
    return np.flatnonzero(np.abs(outlier_scores(x, half)) > threshold * sigma)


def channel_outliers(t: np.ndarray, columns: dict[str, np.ndarray],
                     thresholds: dict[str, float], source: str,
                     half: int = DEFAULT_HALF_WINDOW) -> tuple[dict[str, list[float]],
                                                               list[str]]:
    """{channel: outlier times} for the channels of `thresholds` present (and not all NaN) in
    `columns`, and one warning per channel with outliers."""
    found, notes = {}, []
    for name, threshold in thresholds.items():
        if name not in columns or not np.any(np.isfinite(columns[name])):
            continue
        x = columns[name]
        if name in ANGLE_CHANNELS:
            x = np.unwrap(x)
        idx = find_outliers(x, threshold, half)
        if idx.size:
            times = [float(v) for v in t[idx]]
            found[name] = times
            shown = ', '.join(f'{v:.6g}' for v in times[:10])
            more = f' and {len(times) - 10} more' if len(times) > 10 else ''
            notes.append(f'{source}: {len(times)} single-sample outlier(s) in `{name}` '
                         f'(> {threshold:g} robust sigmas from its neighbours) at t = '
                         f'{shown}{more} s; kept in the data (without_outliers() '
                         'interpolates over them)')
    return found, notes


def interpolate_over(t: np.ndarray, x: np.ndarray, bad: np.ndarray, name: str = '') -> np.ndarray:
    """x with the samples where `bad` replaced by linear interpolation in t over the others
    (the nearest good value beyond the ends); roll and yaw are unwrapped and wrapped back."""
    x = np.asarray(x, dtype=float)
    bad = np.asarray(bad, dtype=bool)
    if not bad.any() or bad.all():
        return x.copy()
    angle = name in ANGLE_CHANNELS
    y = np.unwrap(x) if angle else x.copy()
    y[bad] = np.interp(t[bad], t[~bad], y[~bad])
    return (y + np.pi) % (2 * np.pi) - np.pi if angle else y


def drop_nan_rows(columns: dict[str, np.ndarray], lines: np.ndarray, source: str,
                  what: str = 'line') -> tuple[dict[str, np.ndarray], np.ndarray, int, list[str]]:
    """Rows without NaN in any column in use (a column that is NaN throughout is not in use:
    a channel the log does not have), the remaining file lines (or rows: `what`), the count
    skipped, notes."""
    notes = []
    empty = [c for c, v in columns.items() if v.size and not np.any(np.isfinite(v))]
    if empty:
        notes.append(f'{source}: column(s) {", ".join(empty)} hold no value (NaN throughout)')
    used = [c for c in columns if c not in empty]
    if not used:
        return columns, lines, 0, notes
    bad = np.zeros(len(lines), dtype=bool)
    for c in used:
        bad |= np.isnan(columns[c])
    n = int(bad.sum())
    if n:
        cols = [c for c in used if np.isnan(columns[c]).any()]
        shown = ', '.join(str(int(v)) for v in lines[bad][:10])
        more = f' and {n - 10} more' if n > 10 else ''
        notes.append(f'{source}: skipped {n} row(s) with NaN in {", ".join(cols)} '
                     f'({what}(s) {shown}{more})')
        columns = {c: v[~bad] for c, v in columns.items()}
        lines = lines[~bad]
    return columns, lines, n, notes


def check_time(t: np.ndarray, lines: np.ndarray, source: str, error: type[Exception],
               what: str = 'line') -> None:
    """`t` strictly increasing, else `error` naming the file and line (or row: `what`)."""
    if t.size == 0:
        raise error(f'{source}: no data rows')
    bad = np.flatnonzero(~(np.diff(t) > 0.0))
    if bad.size:
        k = bad[0]
        raise error(f'{source}: {what} {int(lines[k + 1])}: `t` must increase, '
                    f'{t[k + 1]!r} follows {t[k]!r} ({what} {int(lines[k])})')
