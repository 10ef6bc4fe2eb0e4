"""Datasheet-style error model shared by every sensor (thesis 3.2.2).

    y_k = clip(quantise((1 + s) x_k + b_0 + b_rw,k + n_k), -range, range)

- n_k: white noise, std sigma = noise_density * sqrt(rate) (density per sqrt(Hz));
- b_0: turn-on bias (the datasheet's `bias`, fixed for one power cycle);
- b_rw: bias random walk, b_rw,0 = 0, b_rw,k+1 = b_rw,k + bias_random_walk sqrt(1/rate) w_k;
- s: scale error; quantisation to `resolution` (0: none); `range` (optional) clips.

Each model owns its numpy Generator. Both APIs draw the same normal numbers in the same order
(white then walk, per sample), so `sample` called N times and `sample_batch` over N samples give
identical readings from the same seed. The model takes its normals from the Generator in blocks
(`_BLOCK` samples' worth) and hands them out in order: a Generator gives the same numbers drawn
one by one or many at once, so the readings are those of per-sample draws, without a Generator
call per reading (the costliest line of the sensor board's path).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from lancelet_ros.errors import InputError

_BLOCK = 64         # samples' worth of normal draws taken from the Generator at once


class SensorSpecError(InputError):
    """A bad `sensors:` entry of a vehicle file; the message names the key and the value."""


def _name(where: str, key: str) -> str:
    return f'{where}.{key}' if where else key


def spec_number(spec: dict, key: str, where: str, default: Any = ..., *, lo: float = 0.0,
                lo_open: bool = False) -> float:
    """A finite number >= lo (or > lo); SensorSpecError naming `where.key` otherwise."""
    if key not in spec or spec[key] is None:
        if default is ...:
            raise SensorSpecError(f'sensor spec {_name(where, key)}: missing key')
        return default
    try:
        v = float(spec[key])
    except (TypeError, ValueError):
        raise SensorSpecError(f'sensor spec {_name(where, key)}: must be a number, '
                              f'got {spec[key]!r}') from None
    if not math.isfinite(v) or v < lo or (lo_open and v == lo):
        rel = '>' if lo_open else '>='
        raise SensorSpecError(f'sensor spec {_name(where, key)}: must be finite and {rel} {lo}, '
                              f'got {spec[key]!r}')
    return v


def spec_vector(spec: dict, key: str, where: str, dim: int, default: Any = ...) -> np.ndarray:
    """A scalar (broadcast) or a list of `dim` finite numbers."""
    if key not in spec or spec[key] is None:
        if default is ...:
            raise SensorSpecError(f'sensor spec {_name(where, key)}: missing key')
        return np.broadcast_to(np.asarray(default, dtype=float), (dim,)).copy()
    try:
        v = np.asarray(spec[key], dtype=float)
    except (TypeError, ValueError):
        raise SensorSpecError(f'sensor spec {_name(where, key)}: must be numbers, '
                              f'got {spec[key]!r}') from None
    if v.ndim == 0:
        v = np.full(dim, float(v))
    if v.shape != (dim,):
        raise SensorSpecError(f'sensor spec {_name(where, key)}: must have {dim} values, '
                              f'got shape {v.shape}')
    if not np.all(np.isfinite(v)):
        raise SensorSpecError(f'sensor spec {_name(where, key)}: must be finite, '
                              f'got {spec[key]!r}')
    return v


def _rint(v: float) -> float:
    """np.round of one float: half to even, a zero keeps the sign, NaN and inf stay."""
    return math.copysign(round(v), v) if math.isfinite(v) else v


class NoiseModel:
    """The error model of one sensor of `dim` axes, sampled at `rate` Hz."""

    def __init__(self, spec: dict, dim: int, rng: np.random.Generator, where: str = ''):
        if not isinstance(spec, dict):
            raise SensorSpecError(f'sensor spec {where or "<sensor>"}: must be a mapping, '
                                  f'got {type(spec).__name__}')
        self.dim = dim
        self.where = where
        self.rate = spec_number(spec, 'rate', where, lo=0.0, lo_open=True)         # Hz
        self.noise_density = spec_number(spec, 'noise_density', where)            # unit/sqrt(Hz)
        self.bias = spec_vector(spec, 'bias', where, dim, 0.0)                    # unit
        self.bias_random_walk = spec_number(spec, 'bias_random_walk', where, 0.0)  # unit/sqrt(s)
        self.scale_error = spec_number(spec, 'scale_error', where, 0.0, lo=-1.0, lo_open=True)
        self.resolution = spec_number(spec, 'resolution', where, 0.0)             # unit per LSB
        self.range = spec_number(spec, 'range', where, math.inf, lo=0.0, lo_open=True)
        self.rng = rng
        self._walk = [0.0] * dim              # b_rw of the next sample, floats (bias_walk)
        self._z: list[float] = []             # normals drawn from rng, not yet used
        self._zi = 0                          # the next of them

    def _normals(self, k: int) -> list[float]:
        """The next k normal draws of the model's stream, as floats."""
        z, i = self._z, self._zi
        if i + k > len(z):
            z = z[i:] + self.rng.standard_normal(max(k, 2 * self.dim * _BLOCK)).tolist()
            self._z, i = z, 0
        self._zi = i + k
        return z[i:i + k]

    def _normals_array(self, k: int) -> np.ndarray:
        """The next k draws as an array: what is left of the block, then from the Generator
        (a batch needs no block of its own)."""
        rest = self._z[self._zi:]
        self._z, self._zi = [], 0
        if len(rest) >= k:
            self._z = rest[k:]
            return np.array(rest[:k])
        return np.concatenate([np.array(rest, dtype=float),
                               self.rng.standard_normal(k - len(rest))])

    @property
    def bias_walk(self) -> np.ndarray:
        """b_rw of the next sample (dim,)."""
        return np.array(self._walk)

    @bias_walk.setter
    def bias_walk(self, value) -> None:
        self._walk = np.asarray(value, dtype=float).reshape(self.dim).tolist()

    @property
    def period(self) -> float:
        return 1.0 / self.rate

    @property
    def sigma(self) -> float:
        """White-noise standard deviation of one sample."""
        return self.noise_density * math.sqrt(self.rate)

    def _finish(self, y: np.ndarray) -> np.ndarray:
        if self.resolution > 0.0:
            y = np.round(y / self.resolution) * self.resolution
        if self.range == math.inf:
            return y
        # np.clip's values, at a third of its per-call cost (every reading of the sensor board)
        return np.minimum(np.maximum(y, -self.range), self.range)

    def sample(self, x: np.ndarray | float) -> np.ndarray:
        """One reading of the true value x (shape (dim,)); advances the bias walk one period."""
        x = np.asarray(x, dtype=float).reshape(self.dim)
        z = self._normals_array(2 * self.dim).reshape(2, self.dim)
        y = (1.0 + self.scale_error) * x + self.bias + self.bias_walk + self.sigma * z[0]
        self.bias_walk = self.bias_walk + self.bias_random_walk * math.sqrt(self.period) * z[1]
        return self._finish(y)

    def sample_floats(self, x: list[float]) -> list[float]:
        """`sample` of a true value given as `dim` floats, in floats: the same draws from the
        stream and the same arithmetic, so the same reading bit for bit (tested), without
        numpy's per-call cost on 3-vectors (the sensor board's every reading)."""
        dim = self.dim
        z = self._normals(2 * dim)                         # the (2, dim) draw, row by row
        a, sigma = 1.0 + self.scale_error, self.noise_density * math.sqrt(self.rate)
        step = self.bias_random_walk * math.sqrt(1.0 / self.rate)
        walk = self._walk
        res, lim = self.resolution, self.range
        if dim == 3:
            # unrolled: the sensor board's IMU and magnetometer readings
            b0, b1, b2 = self.bias.tolist()
            w0, w1, w2 = walk
            y = [a * x[0] + b0 + w0 + sigma * z[0], a * x[1] + b1 + w1 + sigma * z[1],
                 a * x[2] + b2 + w2 + sigma * z[2]]
            self._walk = [w0 + step * z[3], w1 + step * z[4], w2 + step * z[5]]
        elif dim == 1:
            # the pressure ports
            w0 = walk[0]
            y = [a * x[0] + float(self.bias[0]) + w0 + sigma * z[0]]
            self._walk = [w0 + step * z[1]]
        else:
            bias = self.bias.tolist()
            y = [a * x[i] + bias[i] + walk[i] + sigma * z[i] for i in range(dim)]
            self._walk = [walk[i] + step * z[dim + i] for i in range(dim)]
        if res > 0.0:
            # np.round: half to even, and a zero keeps the sign of what was rounded
            y = [_rint(v / res) * res for v in y]
        if lim == math.inf:
            return y
        return [min(max(v, -lim), lim) for v in y]

    def sample_batch(self, x: np.ndarray) -> np.ndarray:
        """Readings (N, dim) of N consecutive true values (N, dim) at the sensor's rate."""
        x = np.asarray(x, dtype=float).reshape(-1, self.dim)
        n = x.shape[0]
        z = self._normals_array(n * 2 * self.dim).reshape(n, 2, self.dim)
        steps = self.bias_random_walk * math.sqrt(self.period) * z[:, 1]
        # cumulative sum from the current walk, in the per-sample order of additions
        walk = np.cumsum(np.vstack([self.bias_walk[None, :], steps]), axis=0)
        self.bias_walk = walk[-1].copy()
        y = (1.0 + self.scale_error) * x + self.bias + walk[:-1] + self.sigma * z[:, 0]
        return self._finish(y)


class Sensor:
    """A sensor: the true quantity from the plant state, read through a NoiseModel.

    Subclasses define `truth(eta, nu_r, nu, nu_dot)`, vectorised over a leading axis
    (eta (N, 7), nu_r, nu, nu_dot (N, 6)) and returning (N, dim).
    """

    dim = 3
    unit = ''

    def __init__(self, name: str, spec: dict, rng: np.random.Generator):
        self.name = name
        self.noise = NoiseModel(spec, self.dim, rng, where=name)

    @property
    def rate(self) -> float:
        return self.noise.rate

    def truth(self, eta: np.ndarray, nu_r: np.ndarray, nu: np.ndarray,
              nu_dot: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def sample(self, eta: np.ndarray, nu_r: np.ndarray, nu: np.ndarray,
               nu_dot: np.ndarray) -> np.ndarray | float:
        """One reading from one state; a float for a one-axis sensor."""
        x = self.truth(np.atleast_2d(eta), np.atleast_2d(nu_r), np.atleast_2d(nu),
                       np.atleast_2d(nu_dot))[0]
        y = self.noise.sample(x)
        return float(y[0]) if self.dim == 1 else y

    def sample_batch(self, eta: np.ndarray, nu_r: np.ndarray, nu: np.ndarray,
                     nu_dot: np.ndarray) -> np.ndarray:
        """Readings (N, dim), or (N,) for a one-axis sensor, of N consecutive samples."""
        y = self.noise.sample_batch(self.truth(eta, nu_r, nu, nu_dot))
        return y[:, 0] if self.dim == 1 else y
