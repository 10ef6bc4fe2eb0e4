"""What the control loop is asked for (Setpoint) and what it knows of the vehicle (Estimate).

Conventions (DESIGN.md 2): earth ENU, body FLU, quaternion scalar-first body -> ENU.
- depth: m, positive down (depth = -z of the CB).
- pitch: rad, ZYX pitch of the project's Euler helpers: positive nose DOWN (REP-103), so
  nose-up vertical is -pi/2. Measured from the body x axis, it is defined through the pole.
- heading: rad, ENU yaw of the body x axis projected on the horizontal: counter-clockwise from
  east (0 east, pi/2 north). Undefined when the nose points straight up or down.
- speed: m/s, surge speed through the water (body u relative to the water).
A field left None is not controlled: that DOF gets no command.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.model import quaternion as quat


class SetpointError(InputError):
    """A setpoint refused by validation; the message names the field and the bad value."""

    def __init__(self, message: str, field: str = ''):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class Setpoint:
    depth: float | None = None      # m, positive down
    pitch: float | None = None      # rad, positive nose down
    heading: float | None = None    # rad, ENU yaw
    speed: float | None = None      # m/s, surge through the water

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class SetpointLimits:
    """The range a setpoint may ask for; beyond it a setpoint is refused, not clipped."""
    max_depth: float = 5.0          # m; the failsafe depth limit sits beyond it
    max_pitch: float = math.pi / 2  # rad, |pitch|
    max_speed: float = 1.5          # m/s forward
    max_reverse_speed: float = 0.3  # m/s backward


def validate_setpoint(sp: Setpoint, limits: SetpointLimits = SetpointLimits()) -> Setpoint:
    """Return sp if every field is None or finite and within limits, else raise SetpointError."""
    if not isinstance(sp, Setpoint):
        raise SetpointError(f'setpoint must be a Setpoint, got {type(sp).__name__}')
    ranges = {'depth': (0.0, limits.max_depth, 'm'),
              'pitch': (-limits.max_pitch, limits.max_pitch, 'rad'),
              'heading': (-math.inf, math.inf, 'rad'),
              'speed': (-limits.max_reverse_speed, limits.max_speed, 'm/s')}
    for name, (lo, hi, unit) in ranges.items():
        v = getattr(sp, name)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise SetpointError(f'setpoint {name} must be a number in {unit}, got {v!r}', name)
        if not math.isfinite(v):
            raise SetpointError(f'setpoint {name} must be finite, got {v!r}', name)
        if not lo <= v <= hi:
            raise SetpointError(f'setpoint {name} must be in [{lo:.4g}, {hi:.4g}] {unit}, '
                                f'got {v!r}', name)
    if sp.depth is not None and sp.pitch is not None:
        raise SetpointError('setpoint sets both depth and pitch: depth is held through pitch, '
                            'give one of them', 'depth')
    return sp


@dataclass(frozen=True)
class Estimate:
    """The state estimate one control step uses (the estimator's Odometry, in SI)."""
    stamp: float                    # s, time of the measurement it comes from
    depth: float                    # m, positive down
    depth_rate: float               # m/s, positive down
    q: np.ndarray                   # (4,) body -> ENU, scalar first
    omega: np.ndarray               # (3,) body rates p, q, r, rad/s
    speed: float                    # m/s, surge through the water
    R: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        q = np.asarray(self.q, dtype=float).reshape(-1)
        w = np.asarray(self.omega, dtype=float).reshape(-1)
        if q.shape != (4,) or w.shape != (3,):
            raise ValueError(f'estimate needs q (4,) and omega (3,), got {q.shape}, {w.shape}')
        n = math.sqrt(q.dot(q))         # np.linalg.norm's own sum, without its call overhead
        # a NaN stays in the record (the failsafe reports it); only a finite q is normalised
        if math.isfinite(n) and n > 0:
            q = q / n
        object.__setattr__(self, 'q', q)
        object.__setattr__(self, 'omega', w)
        # quat.to_rotation_matrix(q) term by term in floats (the same numbers; numpy's
        # per-call cost on a single quaternion is most of a control step's set-up)
        a, b, c, d = q.tolist()
        object.__setattr__(self, 'R', np.array([
            [1 - 2 * (c * c + d * d), 2 * (b * c - a * d), 2 * (b * d + a * c)],
            [2 * (b * c + a * d), 1 - 2 * (b * b + d * d), 2 * (c * d - a * b)],
            [2 * (b * d - a * c), 2 * (c * d + a * b), 1 - 2 * (b * b + c * c)]]))

    def bad_fields(self) -> list[str]:
        """Names of the fields that are not finite (or a quaternion of zero norm)."""
        isfinite = math.isfinite
        bad = [n for n in ('stamp', 'depth', 'depth_rate', 'speed')
               if not isfinite(float(getattr(self, n)))]
        q = self.q.tolist()
        # q is normalised (norm 1) unless zero: the norm test only tells those apart
        if not all(map(isfinite, q)) or not math.sqrt(sum(v * v for v in q)) > 0.5:
            bad.append('q')
        if not all(map(isfinite, self.omega.tolist())):
            bad.append('omega')
        return bad

    @property
    def rpy(self) -> np.ndarray:
        """ZYX Euler angles (roll, pitch, yaw), rad, from R (as model.quaternion.to_euler)."""
        R = self.R
        return np.array([math.atan2(R[2, 1], R[2, 2]),
                         math.asin(max(-1.0, min(1.0, -R[2, 0]))),
                         math.atan2(R[1, 0], R[0, 0])])

    @property
    def yaw(self) -> float:
        """ZYX yaw, rad: the ENU heading of the body x axis (undefined when it is vertical)."""
        return math.atan2(self.R[1, 0], self.R[0, 0])

    @property
    def pitch(self) -> float:
        """ZYX pitch, rad, positive nose down (for |pitch| well below 90 degrees)."""
        return math.asin(max(-1.0, min(1.0, -self.R[2, 0])))

    @property
    def elevation(self) -> float:
        """Angle of the nose above the horizontal, rad (+pi/2: pointing straight up)."""
        return math.asin(max(-1.0, min(1.0, self.R[2, 0])))          # (R e_x)_z

    @classmethod
    def from_state(cls, x: np.ndarray, stamp: float) -> Estimate:
        """Truth as an estimate, from the plant state x of model/vehicle.py (still water)."""
        x = np.asarray(x, dtype=float)
        q = x[3:7]
        v_earth = quat.rotate(q, x[7:10])
        return cls(stamp=float(stamp), depth=float(-x[2]), depth_rate=float(-v_earth[2]),
                   q=q, omega=x[10:13], speed=float(x[7]))


def heading_pitch(R: np.ndarray) -> tuple[float, float, float]:
    """(heading, pitch, horizontal) of the body x axis for R (body -> ENU).

    horizontal = |projection of the body x axis on the horizontal| = cos(pitch); heading is
    meaningful only where it is well above 0.
    """
    xe, xn, xu = R[0, 0], R[1, 0], R[2, 0]
    horizontal = math.hypot(xe, xn)
    return math.atan2(xn, xe), math.atan2(-xu, horizontal), horizontal


def wrap_angle(a: float) -> float:
    """Angle wrapped into [-pi, pi), rad."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
