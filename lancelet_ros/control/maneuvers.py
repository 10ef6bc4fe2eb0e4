"""Manoeuvres: actuator commands u(t, estimate) for the field trials of thesis 3.5 and beyond.

Built-ins (`BUILTIN`): `surge` (all jets forward, then reverse to brake, then off), `turn_in_place`
(differential side-jet thrust, no forward speed, stop at 180 degrees on the measured yaw),
`pitch_in_place` (differential top/bottom thrust to nose-up vertical, then all jets forward to
surface vertically), `dive` (pitch down under thrust to a depth, then hold it) and `zigzag`
(identification: surge level steps, a 20/20 yaw zigzag and a multisine pitch reference).
A user manoeuvre is a YAML file of timed commands (`UserManeuver`, config/maneuvers/).

Jet roles come from the thruster layout, never from names: `Allocator` takes the allocation
matrix B = [d_i; r_i x d_i] of the nominal vehicle and finds the thrust pattern that makes a
pure surge force X, pitch moment M or yaw moment N (least squares, then scaled to the curves'
limits), so the 3-jet, the 4-jet and REMUS (propeller for X, elevator and rudder fins for M and
N) run the same scripts. Scripts speak in fractions of authority in [-1, 1] per axis; the
inverse thruster curve turns thrust into duty.

Sign conventions (FLU body, ENU earth, ZYX Euler): positive M pitches the nose DOWN and
positive pitch is nose down; positive N and positive yaw turn the nose to port (left).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.model.thrusters import ThrusterSet, allocation_matrix

AXES = {'X': 0, 'M': 4, 'N': 5}     # rows of tau = [X, Y, Z, K, M, N]


class ManeuverError(InputError):
    """A manoeuvre that cannot run on this vehicle or a bad manoeuvre file (names the key)."""


# ---- what a manoeuvre sees ------------------------------------------------------------------

@dataclass(frozen=True)
class Estimate:
    """The state a manoeuvre may look at: depth (m, down), q body->ENU, rpy (rad, ZYX),
    nu = [u, v, w, p, q, r] (m/s, rad/s, body)."""
    t: float
    depth: float
    q: np.ndarray
    rpy: np.ndarray
    nu: np.ndarray

    @classmethod
    def from_state(cls, t: float, x: np.ndarray) -> Estimate:
        """From a plant state x (model API layout); used as the stand-in measured state."""
        x = np.asarray(x, dtype=float)
        q = x[3:7] / math.sqrt(float(x[3:7] @ x[3:7]))
        w, qx, qy, qz = (float(c) for c in q)
        # ZYX Euler as in model.quaternion.to_euler, in scalar maths (called every tick)
        rpy = np.array([math.atan2(2 * (w * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy)),
                        math.asin(max(-1.0, min(1.0, 2 * (w * qy - qx * qz)))),
                        math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))])
        return cls(t=float(t), depth=float(-x[2]), q=q, rpy=rpy, nu=x[7:13].copy())

    @property
    def yaw(self) -> float:
        return float(self.rpy[2])

    @property
    def pitch(self) -> float:
        return float(self.rpy[1])

    @property
    def depth_rate(self) -> float:
        """d(depth)/dt, m/s, positive going down: -(R v_body)_z."""
        return -float(Q.rotate(self.q, self.nu[:3])[2])

    @property
    def elevation(self) -> float:
        """Angle of the nose above the horizontal, rad (+pi/2: pointing straight up)."""
        w, x, y, z = (float(c) for c in self.q)
        return math.asin(max(-1.0, min(1.0, 2 * (x * z - w * y))))   # (R e_x)_z


# ---- allocation from the layout -------------------------------------------------------------

class Allocator:
    """Fractions of authority (X, M, N in [-1, 1]) -> actuator commands, from the geometry.

    Thrusters: for each axis the least-squares thrust pattern pinv(B_XMN) e_axis, scaled until
    one thruster reaches its curve's end (forward or reverse, whichever binds); moments take
    priority, and X is added only as far as the thrusters stay within their limits.
    Fins: a deflection about the span axis turns the lift toward (sign * span) x e_x at the
    fin's position; each fin actuator serves the moment axis it acts on most, with full
    authority at its max deflection.
    """

    def __init__(self, params: VehicleParams):
        self.params = params
        self.actuators = list(params.actuators)
        self.n_thr = len(params.thrusters)
        self.thrusters = ThrusterSet(params)
        B = allocation_matrix(params.thrusters)
        self.B = B
        rows = [AXES[a] for a in ('X', 'M', 'N')]
        self._pinv = np.linalg.pinv(B[rows]) if self.n_thr else np.zeros((0, 3))
        v2 = [(params.environment.supply_voltage / t.nominal_voltage) ** 2
              for t in params.thrusters]
        self.T_max = np.array([t.curve_forward[-1, 1] * t.gain * s
                               for t, s in zip(params.thrusters, v2)])
        self.T_min = -np.array([t.curve_reverse[-1, 1] * t.gain * s
                                for t, s in zip(params.thrusters, v2)])
        # unit patterns and what each axis can reach with thrust alone
        self.pattern, self.capacity = {}, {}
        for j, axis in enumerate(('X', 'M', 'N')):
            e = np.zeros(3)
            e[j] = 1.0
            T = self._pinv @ e
            T[np.abs(T) < 1e-9 * max(np.max(np.abs(T), initial=0.0), 1e-300)] = 0.0
            achieved = (B[rows] @ T)[j] if self.n_thr else 0.0
            if abs(achieved) < 1e-9 or np.max(np.abs(T), initial=0.0) < 1e-12:
                self.pattern[axis], self.capacity[axis] = np.zeros(self.n_thr), (0.0, 0.0)
                continue
            self.pattern[axis] = T
            self.capacity[axis] = (self._reach(T), self._reach(-T))   # (+, -) in N or N m
        # fins: moment per rad of input (direction only), and the axis each serves
        self.fins = []
        for k, name in enumerate(self.actuators[self.n_thr:]):
            m = np.zeros(3)
            max_def = math.inf
            for a in params.appendages:
                if a.actuator != name:
                    continue
                f = np.cross(a.deflection_sign * np.asarray(a.span_axis), [1.0, 0.0, 0.0])
                m += np.cross(a.position, f)
                max_def = min(max_def, a.max_deflection)
            axis = 'M' if abs(m[1]) >= abs(m[2]) else 'N'
            sign = math.copysign(1.0, m[1] if axis == 'M' else m[2])
            if abs(m[1 if axis == 'M' else 2]) < 1e-12 or not max_def > 0.0:
                continue
            self.fins.append((self.n_thr + k, axis, sign, max_def))

    def _reach(self, T: np.ndarray) -> float:
        """Largest s >= 0 with T_min <= s T <= T_max."""
        s = math.inf
        for Ti, lo, hi in zip(T, self.T_min, self.T_max):
            if Ti > 1e-12:
                s = min(s, hi / Ti)
            elif Ti < -1e-12:
                s = min(s, lo / Ti)
        return 0.0 if s is math.inf else s

    def can(self, axis: str) -> bool:
        """Whether the vehicle has authority on this axis at zero forward speed (thrust)."""
        return max(self.capacity[axis]) > 0.0

    def has_fins(self, axis: str) -> bool:
        return any(f[1] == axis for f in self.fins)

    def command(self, X: float = 0.0, M: float = 0.0, N: float = 0.0,
                free_X: bool = False) -> np.ndarray:
        """Actuator commands (duty for thrusters, rad for fins) for fractions of authority.

        `free_X`: the moments may make a net surge force, so each thruster of the moment
        pattern may run to its own limit (forward thrust is stronger than reverse); used where
        the largest moment matters more than standing still (pitching up against the CG).
        """
        X, M, N = (max(-1.0, min(1.0, float(v))) for v in (X, M, N))
        u = np.zeros(len(self.actuators))
        if self.n_thr:
            T = np.zeros(self.n_thr)
            for axis, frac in (('M', M), ('N', N)):
                P = frac * self.pattern[axis]
                if free_X and np.any(P):
                    big = np.max(np.abs(P))
                    T += np.where(P > 0, self.T_max, -self.T_min) * P / big * abs(frac)
                else:
                    T += P * self.capacity[axis][0 if frac >= 0 else 1]
            # moments first: if both together exceed a limit, scale them down together
            s = self._headroom(np.zeros(self.n_thr), T)
            T = T * min(1.0, s)
            if X != 0.0:
                cap = self.capacity['X'][0 if X > 0 else 1]
                dT = X * cap * self.pattern['X'] if X > 0 else -X * cap * -self.pattern['X']
                T = T + min(1.0, self._headroom(T, dT)) * dT
            u[:self.n_thr] = self.thrusters.duty_for_thrust(T, u_in=0.0)
        for idx, axis, sign, max_def in self.fins:
            u[idx] = sign * max_def * (M if axis == 'M' else N)
        return u

    def _headroom(self, T0: np.ndarray, dT: np.ndarray) -> float:
        """Largest a >= 0 with T_min <= T0 + a dT <= T_max (T0 assumed within)."""
        a = math.inf
        for t0, d, lo, hi in zip(T0, dT, self.T_min, self.T_max):
            if d > 1e-12:
                a = min(a, (hi - t0) / d)
            elif d < -1e-12:
                a = min(a, (lo - t0) / d)
        return max(a, 0.0)


# ---- manoeuvres -----------------------------------------------------------------------------

class Maneuver:
    """A script: `__call__(t, estimate) -> u` (len(actuators)); `phase` names what it is
    doing, `done` turns True when it has finished (e.g. surfaced) and the trial may stop."""
    name = 'maneuver'
    default_duration = 30.0
    initial_depth = 2.0        # m, where the trial starts (below the surface)

    def __init__(self, params: VehicleParams, duration: float | None = None):
        self.params = params
        self.actuators = list(params.actuators)
        self.duration = float(duration if duration is not None else self.default_duration)
        if not (self.duration > 0.0 and math.isfinite(self.duration)):
            raise ManeuverError(f'{self.name}: duration must be a positive number of seconds, '
                                f'got {duration!r}')
        self.reset()

    def reset(self) -> None:
        self.phase = 'start'
        self.done = False
        self.phases: list[tuple[float, str]] = []

    def _enter(self, t: float, phase: str) -> None:
        if phase != self.phase:
            self.phase = phase
            self.phases.append((float(t), phase))

    def __call__(self, t: float, est: Estimate) -> np.ndarray:
        raise NotImplementedError


class _Scripted(Maneuver):
    """A manoeuvre written in fractions of authority on X, M, N through an Allocator."""
    needs: tuple[str, ...] = ()        # axes that need thrust authority at zero speed

    def __init__(self, params: VehicleParams, duration: float | None = None):
        self.alloc = Allocator(params)
        for axis in self.needs:
            if not self.alloc.can(axis):
                raise ManeuverError(
                    f'{self.name} needs differential thrust on the {axis} axis at zero speed; '
                    f'{params.name} has no thruster layout for it (thrusters: '
                    f'{", ".join(t.name for t in params.thrusters)})')
        # finless: pitch and yaw authority from the jets alone, which the Munk moment (growing
        # with u^2) beats above about 0.7 m/s on lancelet_4jet; finned hulls are stable
        self.finless = not (self.alloc.has_fins('M') and self.alloc.has_fins('N'))
        super().__init__(params, duration)

    def _level(self, finless: float, finned: float) -> float:
        return finless if self.finless else finned

    def _u(self, X=0.0, M=0.0, N=0.0, free_X=False) -> np.ndarray:
        return self.alloc.command(X, M, N, free_X=free_X)

    def _hold_attitude(self, est: Estimate, yaw_ref: float, pitch_ref: float = 0.0,
                       ) -> tuple[float, float]:
        """(M, N) fractions of PDs holding pitch and heading (a finless hull is directionally
        unstable under way, so even the open-loop trials keep the attitude)."""
        e_yaw = (yaw_ref - est.yaw + math.pi) % (2 * math.pi) - math.pi
        return (self._pitch_to(est, pitch_ref), 2.0 * e_yaw - 2.0 * est.nu[5])

    def _pitch_to(self, est: Estimate, pitch_ref: float, kp: float = 3.0,
                  kd: float = 1.5) -> float:
        """M fraction of a PD on ZYX pitch (for |pitch| well below 90 degrees)."""
        return kp * (pitch_ref - est.pitch) - kd * est.nu[4]


class Surge(_Scripted):
    """Thesis 3.5 surge trial: accelerate on all jets, brake with reverse thrust until the
    speed is gone, coast; pitch and heading held by PDs throughout."""
    name = 'surge'
    default_duration = 20.0
    # fraction of the forward (and of the reverse) thrust, (finless, finned). Low for a finless
    # hull on purpose: its Munk moment grows with u^2 and the jets' pitch/yaw authority is
    # fixed (0.03 m arms on lancelet_4jet), so above about 0.7 m/s the attitude hold loses.
    levels = (0.1, 0.8)
    accelerate = 0.45  # fraction of the duration spent accelerating
    needs = ('X',)

    def reset(self) -> None:
        super().reset()
        self._yaw0 = None

    def __call__(self, t: float, est: Estimate) -> np.ndarray:
        if self._yaw0 is None:
            self._yaw0 = est.yaw
        M, N = self._hold_attitude(est, self._yaw0)
        t_brake = self.accelerate * self.duration
        if t < min(1.0, 0.05 * self.duration):
            self._enter(t, 'rest')
            return self._u(M=M, N=N)
        if t < t_brake:
            self._enter(t, 'accelerate')
            return self._u(X=self._level(*self.levels), M=M, N=N)
        if self.phase in ('accelerate', 'decelerate') and est.nu[0] > 0.03:
            self._enter(t, 'decelerate')
            return self._u(X=-self._level(*self.levels), M=M, N=N)
        self._enter(t, 'coast')
        return self._u(M=M, N=N)


class TurnInPlace(_Scripted):
    """Thesis 3.5 turn in place: differential side-jet thrust (pure yaw moment, no net surge
    force) until the measured yaw has turned 180 degrees, then a PD holds the new heading."""
    name = 'turn_in_place'
    default_duration = 12.0    # the turn takes about 7 s on lancelet_4jet, then 5 s of hold
    needs = ('N',)
    angle = math.pi
    kp, kd = 2.0, 2.5      # fraction per rad, fraction per rad/s

    def reset(self) -> None:
        super().reset()
        self._yaw0 = None
        self._turned = 0.0
        self._last = None

    def __call__(self, t: float, est: Estimate) -> np.ndarray:
        if self._yaw0 is None:
            self._yaw0 = self._last = est.yaw
        # unwrap the measured yaw as it comes (it crosses +-pi on the way)
        self._turned += (est.yaw - self._last + math.pi) % (2 * math.pi) - math.pi
        self._last = est.yaw
        err = self.angle - self._turned
        r = est.nu[5]
        if self.phase != 'hold' and abs(err) < math.radians(3.0) and abs(r) < 0.05:
            self._enter(t, 'hold')
        elif self.phase not in ('turn', 'hold'):
            self._enter(t, 'turn')
        return self._u(N=self.kp * err - self.kd * r)


class PitchInPlace(_Scripted):
    """Thesis 3.5 pitch in place and vertical surfacing: differential top/bottom thrust points
    the nose up (a PD on the nose's tilt from vertical, free of the Euler singularity), then
    all jets forward climb vertically; thrust off once the measured depth reaches the surface.
    """
    name = 'pitch_in_place'
    default_duration = 40.0
    needs = ('M',)
    kp, kd = 3.0, 1.5
    climb = 0.6           # X fraction while climbing
    vertical = math.radians(80.0)
    surface_depth = 0.05  # m

    def _tilt(self, est: Estimate) -> tuple[float, float]:
        """(M, N) fractions that turn the body x axis toward ENU up: tau = kp e_x x up_b - kd w.
        """
        up_b = Q.rotate_inverse(est.q, [0.0, 0.0, 1.0])
        err = np.cross([1.0, 0.0, 0.0], up_b)          # body axis of the needed rotation
        return (self.kp * err[1] - self.kd * est.nu[4],
                self.kp * err[2] - self.kd * est.nu[5])

    def reset(self) -> None:
        super().reset()
        self._best = (-math.inf, 0.0)     # (highest elevation, when)

    def __call__(self, t: float, est: Estimate) -> np.ndarray:
        if self.phase == 'surfaced' or (self.phase == 'climb'
                                        and est.depth <= self.surface_depth):
            self._enter(t, 'surfaced')
            self.done = True
            return self._u()
        M, N = self._tilt(est)
        el = est.elevation
        if el > self._best[0] + math.radians(1.0):
            self._best = (el, t)
        # the nose is up, or it has stopped rising for 3 s (the CG wins): climb from there
        stalled = t - self._best[1] > 3.0 and el > math.radians(30.0)
        if self.phase == 'climb' or el >= self.vertical or stalled:
            self._enter(t, 'climb')
            return self._u(X=self.climb, M=M, N=N, free_X=True)
        self._enter(t, 'pitch_up')
        return self._u(M=M, N=N, free_X=True)


class Dive(_Scripted):
    """Dive under thrust: pitch nose down (reference <= 25 degrees) on a depth error, reach the
    target depth and hold it (depth PD -> pitch reference -> pitch PD); thrust off for the last
    20%. On the finless Lancelet the Munk moment carries the pitch past the reference (40-60
    degrees) before the jets catch it: the hold is a slow oscillation about the target."""
    name = 'dive'
    default_duration = 30.0
    needs = ('X',)
    depth_change = 1.5     # m below the start
    levels = (0.06, 0.9)   # X fraction, (finless, finned): see Surge.levels
    max_pitch = math.radians(25.0)
    kz, kw = 0.8, 1.5      # rad per m of depth error, rad per m/s of depth rate

    def reset(self) -> None:
        super().reset()
        self._target = None

    def __call__(self, t: float, est: Estimate) -> np.ndarray:
        if self._target is None:
            self._target = est.depth + self.depth_change
        if t >= 0.8 * self.duration:
            self._enter(t, 'stop')
            return self._u()
        err = self._target - est.depth
        self._enter(t, 'descend' if err > 0.1 and self.phase != 'hold' else 'hold')
        # depth PD -> pitch reference (nose down, positive, to go deeper)
        pitch_ref = float(np.clip(self.kz * err - self.kw * est.depth_rate, -self.max_pitch,
                                  self.max_pitch))
        return self._u(X=self._level(*self.levels), M=self._pitch_to(est, pitch_ref))


class Zigzag(_Scripted):
    """Identification run: surge level steps, a 20/20 yaw zigzag (full yaw authority reversed
    each time the heading passes +-20 degrees from the start) and a three-tone multisine pitch
    reference (+-12 degrees) tracked by a PD, plus a small pitch-moment dither."""
    name = 'zigzag'
    default_duration = 60.0
    needs = ('X',)
    levels = ((0.03, 0.06, 0.02, 0.05),     # X fractions, a quarter of the run each,
              (0.4, 0.8, 0.25, 0.6))        # (finless, finned): see Surge.levels
    yaw_level = 0.5
    switch = math.radians(20.0)

    def reset(self) -> None:
        super().reset()
        self._yaw0 = None
        self._last = None
        self._turned = 0.0
        self._sign = 1.0

    def __call__(self, t: float, est: Estimate) -> np.ndarray:
        if self._yaw0 is None:
            self._yaw0 = self._last = est.yaw
        self._turned += (est.yaw - self._last + math.pi) % (2 * math.pi) - math.pi
        self._last = est.yaw
        if self._sign > 0 and self._turned > self.switch:
            self._sign = -1.0
        elif self._sign < 0 and self._turned < -self.switch:
            self._sign = 1.0
        if t < 1.0:
            self._enter(t, 'rest')
            return self._u()
        k = min(int(4 * t / self.duration), 3)
        self._enter(t, f'level_{k}')
        w = 2 * math.pi
        pitch_ref = math.radians(12.0) / 1.8 * (math.sin(w * 0.05 * t)
                                                + 0.5 * math.sin(w * 0.13 * t + 1.0)
                                                + 0.3 * math.sin(w * 0.31 * t + 2.0))
        dither = 0.1 * math.sin(w * 0.7 * t) + 0.1 * math.sin(w * 1.3 * t + 0.5)
        return self._u(X=self._level(*self.levels)[k],
                       M=self._pitch_to(est, pitch_ref) + dither,
                       N=self._sign * self.yaw_level)


BUILTIN: dict[str, type[Maneuver]] = {m.name: m for m in
                                      (Surge, TurnInPlace, PitchInPlace, Dive, Zigzag)}


# ---- user manoeuvres from YAML --------------------------------------------------------------

class UserManeuver(Maneuver):
    """Timed commands from a YAML file:

        name: my_trial          # optional
        duration: 12            # s, optional (default: last step + 2 s)
        initial_depth: 2.0      # m, optional
        steps:
          - {t: 0, cmd: {jet1: 0.3, jet2: 0.3}}         # hold from t on
          - {t: 4, cmd: {jet2: -0.3}, ramp: true}       # linear from the previous step to t

    Unlisted actuators keep their last value (0 at first). Duties in [-1, 1]; fin inputs in
    rad within the fin's max deflection.
    """

    def __init__(self, params: VehicleParams, doc: dict, source: str = '<dict>',
                 duration: float | None = None):
        self.source = source
        if not isinstance(doc, dict):
            raise ManeuverError(f'{source}: a manoeuvre file is a mapping with `steps`')
        self.name = str(doc.get('name', os.path.splitext(os.path.basename(source))[0]))
        actuators = list(params.actuators)
        limits = [1.0] * len(params.thrusters) + [
            min(a.max_deflection for a in params.appendages if a.actuator == n)
            for n in actuators[len(params.thrusters):]]
        steps = doc.get('steps')
        if not isinstance(steps, list) or not steps:
            raise ManeuverError(f'{source}: `steps` must be a non-empty list of '
                                f'{{t: seconds, cmd: {{actuator: value}}}}')
        times, values, ramps = [], [], []
        current = np.zeros(len(actuators))
        for i, st in enumerate(steps):
            where = f'{source}: steps[{i}]'
            if not isinstance(st, dict):
                raise ManeuverError(f'{where}: must be a mapping with t and cmd')
            extra = sorted(set(st) - {'t', 'cmd', 'ramp'})
            if extra:
                raise ManeuverError(f'{where}: unknown key `{extra[0]}` (t, cmd, ramp)')
            t = _finite(st.get('t'), f'{where}.t', 's')
            if t < 0.0 or (times and t < times[-1]):
                raise ManeuverError(f'{where}.t: must be >= 0 and not before the previous '
                                    f'step, got {t}')
            cmd = st.get('cmd', {})
            if not isinstance(cmd, dict):
                raise ManeuverError(f'{where}.cmd: must be a mapping actuator -> value')
            ramp = st.get('ramp', False)
            if not isinstance(ramp, bool):
                raise ManeuverError(f'{where}.ramp: must be true or false, got {ramp!r}')
            current = current.copy()
            for key, v in cmd.items():
                if key not in actuators:
                    raise ManeuverError(f'{where}.cmd.{key}: unknown actuator for '
                                        f'{params.name} (valid: {", ".join(actuators)})')
                j = actuators.index(key)
                v = _finite(v, f'{where}.cmd.{key}', 'duty' if j < len(params.thrusters)
                            else 'rad')
                if abs(v) > limits[j]:
                    unit = 'duty fraction' if j < len(params.thrusters) else 'rad'
                    raise ManeuverError(f'{where}.cmd.{key}: |{v}| exceeds {limits[j]:.4g} '
                                        f'({unit})')
                current[j] = v
            times.append(t)
            values.append(current)
            ramps.append(ramp)
        self._t = np.array(times)
        self._v = np.array(values)
        self._ramp = ramps
        if 'initial_depth' in doc:
            self.initial_depth = _finite(doc['initial_depth'], f'{source}: initial_depth', 'm')
        if duration is None and 'duration' in doc:
            duration = _finite(doc['duration'], f'{source}: duration', 's')
        super().__init__(params, duration if duration is not None else times[-1] + 2.0)

    @classmethod
    def from_file(cls, params: VehicleParams, path: str,
                  duration: float | None = None) -> UserManeuver:
        from lancelet_ros.paths import read_yaml
        doc = read_yaml(path, 'manoeuvre file', ManeuverError)
        return cls(params, doc, source=path, duration=duration)

    def __call__(self, t: float, est: Estimate | None = None) -> np.ndarray:
        k = int(np.searchsorted(self._t, t, side='right'))    # steps started at or before t
        if k < len(self._t) and self._ramp[k] and k > 0:
            t0, t1 = self._t[k - 1], self._t[k]
            f = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
            self._enter(t, f'ramp_to_step_{k}')
            return (1.0 - f) * self._v[k - 1] + f * self._v[k]
        if k == 0:
            self._enter(t, 'before_first_step')
            return np.zeros(len(self.actuators))
        self._enter(t, f'step_{k - 1}')
        return self._v[k - 1].copy()


def _finite(v, where: str, unit: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ManeuverError(f'{where}: must be a number ({unit}), got {v!r}')
    v = float(v)
    if not math.isfinite(v):
        raise ManeuverError(f'{where}: must be finite, got {v}')
    return v


def make_maneuver(name_or_path: str, params: VehicleParams,
                  duration: float | None = None) -> Maneuver:
    """A built-in by name (BUILTIN) or a user manoeuvre YAML (a path, or a bare name in
    config/maneuvers/), for the nominal vehicle `params`."""
    if name_or_path in BUILTIN:
        return BUILTIN[name_or_path](params, duration)
    path = name_or_path
    if not os.path.exists(path) and os.sep not in path:
        from lancelet_ros.paths import config_path
        cand = config_path('maneuvers', path if path.endswith('.yaml') else path + '.yaml')
        if os.path.exists(cand):
            path = cand
        else:
            raise ManeuverError(f'unknown manoeuvre `{name_or_path}`: built-ins are '
                                f'{", ".join(BUILTIN)}, or give a YAML file')
    return UserManeuver.from_file(params, path, duration)
