"""Where the simulation departs from a trial: channels, time segments and degrees of freedom
ranked by their share of the normalised residual (step 2 of the diagnosis).

Each channel's residual (measured minus replayed) is divided by the channel's scale: the RMS
of its measured deviation from the trial's start (the NRMS denominator) combined with its noise
level, so a channel that hardly moves is not ranked by its noise. A channel's share is its part
of the summed squared normalised residual; a segment's share the same over its samples.

Segments follow the manoeuvre's phases when the trial has them, else its input regimes: the
stretches over which the commands stay within `tolerance` of a level (a step, a hold).

The degrees of freedom are ranked by the force and moment the nominal model misses at the
measured motion: tau_res = M (nu_dot_measured - nu_dot_model(x, u)), one value per equation of
motion and sample (lancelet_ros.gap.diagnose builds it), each normalised by its own noise so
newtons and newton metres compare.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

DOFS = ('surge', 'sway', 'heave', 'roll', 'pitch', 'yaw')


def noise_level(y: np.ndarray) -> float:
    """Robust white-noise standard deviation of a sampled signal: the median absolute second
    difference (a smooth signal's second difference is ~0, white noise's has variance 6
    sigma^2), 1.4826 MAD per sigma."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    if len(y) < 4:
        return 0.0
    d2 = np.diff(y, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


def channel_scale(y: np.ndarray, noise: float | None = None) -> float:
    """The scale a channel's residual is divided by: RMS of the measured deviation from the
    start (the NRMS denominator) and the noise level, in quadrature; never 0."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    if not len(y):
        return 1.0
    dev = float(np.sqrt(np.mean((y - y[0]) ** 2)))
    sigma = noise_level(y) if noise is None else float(noise)
    scale = float(np.hypot(dev, sigma))
    return scale if scale > 0.0 else 1.0


def _shares(energy: Mapping[str, float]) -> list[dict]:
    total = sum(energy.values())
    out = [{'name': k, 'share': (v / total if total > 0 else 0.0)} for k, v in energy.items()]
    return sorted(out, key=lambda d: -d['share'])


def channel_shares(residual: Mapping[str, np.ndarray],
                   scale: Mapping[str, float]) -> list[dict]:
    """[{'channel', 'share'}] best first: each channel's part of sum((r / scale)^2)."""
    energy = {c: float(np.nansum((np.asarray(r) / scale[c]) ** 2)) for c, r in residual.items()}
    return [{'channel': d['name'], 'share': d['share']} for d in _shares(energy)]


def regimes(t: np.ndarray, U: np.ndarray, phases: Sequence[tuple[float, str]] | None = None,
            tolerance: float = 0.02, min_length: float = 0.5) -> list[tuple[float, float, str]]:
    """(t_start, t_end, label) segments covering t: the trial's phases [(t, name)] if given,
    else the input regimes (a new segment where any command moves by more than `tolerance`
    from the segment's first command; segments shorter than `min_length` s join the next)."""
    t = np.asarray(t, dtype=float)
    if len(t) == 0:
        return []
    t_end = float(t[-1])
    if phases:
        starts = [(float(p[0]), str(p[1])) for p in phases if p[0] < t_end]
        if not starts or starts[0][0] > t[0]:
            starts.insert(0, (float(t[0]), 'start'))
        return [(s, starts[i + 1][0] if i + 1 < len(starts) else t_end, name)
                for i, (s, name) in enumerate(starts)]
    U = np.atleast_2d(np.asarray(U, dtype=float))
    if U.shape[0] != len(t):
        U = U.T
    bounds = [0]
    ref = U[0]
    for k in range(1, len(t)):
        if np.max(np.abs(U[k] - ref)) > tolerance:
            bounds.append(k)
            ref = U[k]
    # merge short regimes into the following one (a ramp is one regime, not fifty)
    merged = [bounds[0]]
    for k in bounds[1:]:
        if t[k] - t[merged[-1]] < min_length and len(merged) > 1:
            merged[-1] = k
        elif t[k] - t[merged[-1]] >= min_length:
            merged.append(k)
    out = []
    for i, k in enumerate(merged):
        t1 = float(t[merged[i + 1]]) if i + 1 < len(merged) else t_end
        level = ', '.join(f'{v:.2f}' for v in U[k])
        out.append((float(t[k]), t1, f'commands {level}'))
    return out


def segment_shares(residual: Mapping[str, tuple[np.ndarray, np.ndarray]],
                   scale: Mapping[str, float], segs: Sequence[tuple[float, float, str]],
                   top: int = 10) -> list[dict]:
    """[{'t_start', 't_end', 'phase', 'channel', 'share'}] of the `top` (segment, channel)
    cells by their part of the whole normalised residual, best first; `residual` maps a
    channel to (t, r), its sample times and residuals."""
    cells = []
    total = 0.0
    for c, (t, r) in residual.items():
        t = np.asarray(t, dtype=float)
        e = (np.asarray(r, dtype=float) / scale[c]) ** 2
        for i, (t0, t1, name) in enumerate(segs):
            last = i == len(segs) - 1
            m = (t >= t0) & ((t <= t1) if last else (t < t1))
            v = float(np.nansum(e[m]))
            total += v
            cells.append({'t_start': t0, 't_end': t1, 'phase': name, 'channel': c, 'share': v})
    for cell in cells:
        cell['share'] = cell['share'] / total if total > 0 else 0.0
    return sorted(cells, key=lambda d: -d['share'])[:top]


def dof_shares(tau_res: np.ndarray) -> list[dict]:
    """[{'dof', 'share'}] best first from the missed generalised force (N, 6) in body axes,
    each degree of freedom normalised by its own noise level (newtons and newton metres
    compare as signal-to-noise) and counted above the noise floor. The noise is estimated
    from the residual itself (`noise_level`)."""
    tau_res = np.asarray(tau_res, dtype=float)
    energy = {}
    for j, name in enumerate(DOFS):
        r = tau_res[:, j]
        ok = np.isfinite(r)
        if ok.sum() < 4:
            continue
        sigma = noise_level(r[ok])
        if not sigma > 0.0:
            sigma = float(np.std(r[ok])) or 1.0
        # the excess over what white noise alone gives (1 per sample)
        energy[name] = max(0.0, float(np.mean((r[ok] / sigma) ** 2)) - 1.0)
    return [{'dof': d['name'], 'share': d['share']} for d in _shares(energy)]
