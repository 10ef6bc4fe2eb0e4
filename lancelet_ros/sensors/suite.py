"""The sensor board: every sensor of a vehicle file's `sensors:` section, each at its own rate.

Two APIs over the same models and random streams:
- `sample(t, eta, nu_r, nu, nu_dot)`: called at each plant step, returns the readings due at t;
- `sample_batch(t, eta, nu_r, nu, nu_dot)`: a whole trajectory at once (offline trials),
  vectorised, with readings identical to calling `sample` at each t of the same trajectory.
A sensor is due at plant time t when floor((t - t0) rate) has moved on since its last reading
(t0 the first time seen); a reading is taken at the plant time, so plant steps should divide the
sensor periods. Readings carry their sample time; the board-to-main-board `link_latency` is
applied by whoever transports them (the sensor board node delays publication by it).

`sample` computes the true quantities of the IMU and the ports of one state in plain floats
with one rotation matrix for all of them (`_truth_one`): numpy's per-call cost dominates on
3-vectors. Same formulas, in the same order of operations, as imu.py and pressure.py, so the
readings are those of `sample_batch` (tests: test_sensors_models, test_nodes_sensor_board).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from lancelet_ros.sensors.attitude import AttitudeSensor
from lancelet_ros.sensors.imu import Accelerometer, Gyro, Magnetometer
from lancelet_ros.sensors.noise import SensorSpecError, spec_number, spec_vector
from lancelet_ros.sensors.pressure import PitotPort, StaticPort

# fixed order: each name owns one child stream of the suite's Generator whatever else is present
SENSOR_NAMES = ('gyro', 'accelerometer', 'magnetometer', 'static_port', 'pitot_port', 'attitude')
_EPS = 1e-6     # of a sample period, so float time stamps on the period grid count as due


def _rotation_rows(q: list[float]) -> tuple[tuple[float, float, float], ...]:
    """Rows of R(q), body -> ENU: quaternion.to_rotation_matrix term by term."""
    w, x, y, z = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _rotate_inverse(R, v) -> list[float]:
    """R^T v (an ENU vector in body axes), summed over j in order as numpy's einsum does."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = R
    return [a0 * v[0] + b0 * v[1] + c0 * v[2], a1 * v[0] + b1 * v[1] + c1 * v[2],
            a2 * v[0] + b2 * v[1] + c2 * v[2]]


def _rotate_z(R, v) -> float:
    """(R v)_z: the ENU up component of a body vector."""
    c0, c1, c2 = R[2]
    return c0 * v[0] + c1 * v[1] + c2 * v[2]


def _cross(a, b) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _truth_one(s: Any, eta: list, nu_r: list, nu: list, nu_dot: list, rot: list) -> Any:
    """The true quantity of sensor `s` for one state, as the sensor's own `truth` gives it
    (floats; None for a sensor type without a per-sample form). `rot` caches R(q)."""
    kind = type(s)
    if kind is Gyro:
        return nu[3:6]
    if kind is Magnetometer or kind is Accelerometer or kind is StaticPort \
            or kind is PitotPort:
        if not rot:
            rot.append(_rotation_rows(eta[3:7]))
        R = rot[0]
    else:
        return None
    if kind is Magnetometer:
        return _rotate_inverse(R, s.B_enu.tolist())
    if kind is Accelerometer:               # imu.specific_force
        v, omega = nu[0:3], nu[3:6]
        c = _cross(omega, v)
        a = [nu_dot[i] + c[i] for i in range(3)]
        r = s.position.tolist()
        if any(r):
            c1 = _cross(nu_dot[3:6], r)
            c2 = _cross(omega, _cross(omega, r))
            a = [a[i] + c1[i] + c2[i] for i in range(3)]
        up = _rotate_inverse(R, (0.0, 0.0, 1.0))
        g = s.gravity
        return [a[i] + g * up[i] for i in range(3)]
    r = s.position.tolist()                 # pressure.port_depth, hydrostatic_pressure
    d = -(eta[2] + _rotate_z(R, r))
    p = s.p_atm + s.rho * s.gravity * max(d, 0.0)
    if kind is StaticPort:
        return [p]
    w = nu_r[3:6]                           # pressure.port_forward_flow
    V = max(nu_r[0] + (w[1] * r[2] - w[2] * r[1]), 0.0)
    return [p + (0.5 * s.rho * V * V if d > 0.0 else 0.0)]


def _section(obj: Any, name: str) -> dict:
    """A plain dict from a YAML section or a loader dataclass (lancelet_ros.model.params)."""
    if isinstance(obj, dict):
        return obj
    if hasattr(obj, '__dataclass_fields__'):
        return {k: getattr(obj, k) for k in obj.__dataclass_fields__}
    raise SensorSpecError(f'{name}: must be a mapping, got {type(obj).__name__}')


def as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


class SensorSuite:
    """The sensors of one vehicle; `sensors` maps a name in SENSOR_NAMES to its model."""

    def __init__(self, sensors: dict[str, Any], link_latency: float = 0.0):
        self.sensors = sensors
        self.link_latency = link_latency       # s, board -> main board
        self._t0: float | None = None
        self._next = {name: 0 for name in sensors}

    @classmethod
    def from_spec(cls, sensors: dict, environment: Any, fluid: Any,
                  rng: np.random.Generator | int | None = None) -> SensorSuite:
        """Build from the `sensors:`, `environment:` and `fluid:` sections of a vehicle file."""
        sensors = _section(sensors, 'sensors')
        env = _section(environment, 'environment')
        fl = _section(fluid, 'fluid')
        rho = spec_number(fl, 'density', 'fluid', lo=0.0, lo_open=True)
        g = spec_number(fl, 'gravity', 'fluid', lo=0.0, lo_open=True)
        p_atm = spec_number(env, 'atmospheric_pressure', 'environment')
        B = spec_vector(env, 'magnetic_field', 'environment', 3)
        unknown = sorted(set(sensors) - set(SENSOR_NAMES) - {'link_latency'})
        if unknown:
            raise SensorSpecError(f'sensor spec sensors.{unknown[0]}: unknown sensor '
                                  f'(known: {", ".join(SENSOR_NAMES)}, link_latency)')
        latency = spec_number(sensors, 'link_latency', 'sensors', 0.0)
        streams = dict(zip(SENSOR_NAMES, as_generator(rng).spawn(len(SENSOR_NAMES))))
        build = {
            'gyro': lambda s, r: Gyro('gyro', s, r),
            'accelerometer': lambda s, r: Accelerometer('accelerometer', s, r, g),
            'magnetometer': lambda s, r: Magnetometer('magnetometer', s, r, B),
            'static_port': lambda s, r: StaticPort('static_port', s, r, p_atm, rho, g),
            'pitot_port': lambda s, r: PitotPort('pitot_port', s, r, p_atm, rho, g),
            'attitude': lambda s, r: AttitudeSensor('attitude', s, r),
        }
        models = {name: build[name](sensors[name], streams[name])
                  for name in SENSOR_NAMES if name in sensors}
        suite = cls(models, latency)
        suite.p_atm, suite.rho, suite.gravity, suite.B_enu = p_atm, rho, g, B
        return suite

    @classmethod
    def from_vehicle(cls, params: Any, rng: np.random.Generator | int | None = None
                     ) -> SensorSuite:
        """From a loaded VehicleParams (lancelet_ros.model.params)."""
        return cls.from_spec(params.sensors, params.environment, params.fluid, rng)

    def __getitem__(self, name: str):
        return self.sensors[name]

    def __contains__(self, name: str) -> bool:
        return name in self.sensors

    def sample(self, t: float, eta: np.ndarray, nu_r: np.ndarray, nu: np.ndarray,
               nu_dot: np.ndarray) -> dict[str, Any]:
        """Readings due at plant time t (s): {sensor name: reading}; empty when none is due."""
        return {name: y if isinstance(y, float) else np.asarray(y, dtype=float)
                for name, y in self.sample_floats(t, eta, nu_r, nu, nu_dot).items()}

    def sample_floats(self, t: float, eta, nu_r, nu, nu_dot) -> dict[str, Any]:
        """`sample` with each reading as floats (a float for a one-axis sensor, else a list):
        the same readings, for the sensor board node that puts them into messages."""
        if self._t0 is None:
            self._t0 = float(t)
        out = {}
        state = None
        rot: list = []
        for name, s in self.sensors.items():
            m = math.floor((t - self._t0) * s.rate + _EPS)
            if m >= self._next[name]:
                self._next[name] = m + 1
                if state is None:
                    state = [a if type(a) is list else np.asarray(a, dtype=float).tolist()
                             for a in (eta, nu_r, nu, nu_dot)]
                x = _truth_one(s, *state, rot)
                if x is None:
                    y = s.sample(np.asarray(eta, dtype=float), np.asarray(nu_r, dtype=float),
                                 np.asarray(nu, dtype=float), np.asarray(nu_dot, dtype=float))
                    out[name] = y if isinstance(y, float) else np.asarray(y).tolist()
                    continue
                y = s.noise.sample_floats(x)
                out[name] = y[0] if s.dim == 1 else y
        return out

    def sample_batch(self, t: np.ndarray, eta: np.ndarray, nu_r: np.ndarray, nu: np.ndarray,
                     nu_dot: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """A trajectory (t (N,), eta (N, 7), nu_r, nu, nu_dot (N, 6)) -> {name: (t_k, y_k)}."""
        t = np.asarray(t, dtype=float)
        arrays = [np.asarray(a, dtype=float) for a in (eta, nu_r, nu, nu_dot)]
        if t.ndim != 1 or np.any(np.diff(t) <= 0.0):
            raise ValueError('t: must be a 1-D, strictly increasing array of times (s)')
        for key, a, w in zip(('eta', 'nu_r', 'nu', 'nu_dot'), arrays, (7, 6, 6, 6)):
            if a.shape != (t.size, w):
                raise ValueError(f'{key}: must have shape ({t.size}, {w}), got {a.shape}')
        if self._t0 is None and t.size:
            self._t0 = float(t[0])
        out = {}
        for name, s in self.sensors.items():
            m = np.floor((t - self._t0) * s.rate + _EPS)
            idx = self._due_indices(m, self._next[name])
            out[name] = (t[idx], s.sample_batch(*(a[idx] for a in arrays)))
            if idx.size:
                self._next[name] = int(m[idx[-1]]) + 1
        return out

    @staticmethod
    def _due_indices(m: np.ndarray, first: int) -> np.ndarray:
        """Indices where the period count m (non-decreasing) first reaches `first`, then steps."""
        if m.size == 0:
            return np.array([], dtype=int)
        prev = np.concatenate([[first - 1], m[:-1]])
        return np.flatnonzero((m >= first) & (m > np.maximum(prev, first - 1)))
