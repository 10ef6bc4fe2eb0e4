"""Manoeuvres: actuator commands u(t, estimate) for the field trials of thesis 3.5 and beyond.

Built-ins (`BUILTIN`): `surge` (all jets forward, then reverse to brake, then off), `turn_in_place`
(differential side-jet thrust, no forward speed, stop at 180 degrees on the measured yaw),
`pitch_in_place` (differential top/bottom thrust to nose-up vertical, then all jets forward to
surface vertically), `dive` (pitch down under thrust to a depth, then hold it) and `zigzag`
(identification: surge level steps, a 20/20 yaw zigzag and a multisine pitch reference).
A user manoeuvre is a YAML file of timed commands (`UserManeuver`, config/maneuvers/).

Jet roles come from the thruster layout, never from names: `Authority` turns fractions of
authority in [-1, 1] on the surge force X, pitch moment M and yaw moment N into a wrench
(each fraction times what that axis reaches on its own, `JetAllocator.pure_capacity`) and
hands it to the main loop's bounded allocator (control/allocation.py: moments first, thrust
within each jet's curve, duty through the inverse curve), so the 3-jet, the 4-jet and REMUS
(propeller for X, elevator and rudder fins for M and N) run the same scripts.
The scripts see the state through `control.setpoint.Estimate`, as the main loop does.

Sign conventions (FLU body, ENU earth, ZYX Euler): positive M pitches the nose DOWN and
positive pitch is nose down; positive N and positive yaw turn the nose to port (left).
"""
from __future__ import annotations

import math
import os

import numpy as np

from lancelet_ros.control.allocation import JetAllocator, default_weights
from lancelet_ros.control.setpoint import Estimate
from lancelet_ros.errors import InputError
from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import VehicleParams

AXES = {'X': 0, 'M': 4, 'N': 5}     # rows of tau = [X, Y, Z, K, M, N]


class ManeuverError(InputError):
    """A manoeuvre that cannot run on this vehicle or a bad manoeuvre file (names the key)."""


# ---- allocation from the layout -------------------------------------------------------------

class Authority:
    """Fractions of authority (X, M, N in [-1, 1]) -> actuator commands (duty, fin rad).

    Thrusters: the fraction of an axis times its reach makes the wrench, which the bounded
    allocator of control/allocation.py turns into thrust and duty (zero inflow). An axis's
    reach is the largest pure value the allocator makes before a jet reaches the end of its
    curve (its least-squares thrust pattern scaled up: what the scripts' gains were tuned on);
    past it, with several axes at once, the allocator gives up what it must. With no surge
    asked for, the surge force is held as firmly as the moments (a turn in place stays in
    place, as in MainControl); otherwise the moments come first and X gets what is left.
    `free_X` scales the moments to what they reach when the surge force is let go
    (`JetAllocator.pure_capacity` with X free: each jet at its own curve's end, forward thrust
    being stronger than reverse) and lets them make one.
    Fins: a deflection about the span axis turns the lift toward (sign * span) x e_x at the
    fin's position; each fin actuator serves the moment axis it acts on most, with full
    authority at its max deflection.
    """

    def __init__(self, params: VehicleParams):
        self.params = params
        self.actuators = list(params.actuators)
        self.n_thr = len(params.thrusters)
        zero = {axis: (0.0, 0.0) for axis in AXES}
        self.capacity, self.capacity_free_X = dict(zero), dict(zero)   # (+, -) in N or N m
        if self.n_thr:
            # the scripts steer X, M and N: Y, Z and K (a propeller's reaction torque) weigh
            # nothing, so they neither cost thrust nor hold the capacities at zero
            w = default_weights(JetAllocator(params).B)
            w[1:4] = 0.0
            self.jets = JetAllocator(params, weights=w)              # moments first
            w_in_place, w_free = w.copy(), w.copy()
            w_in_place[0] = w[4:].max()
            self.jets_in_place = JetAllocator(params, weights=w_in_place)   # surge held too
            w_free[0] = 0.0
            free = JetAllocator(params, weights=w_free).pure_capacity()     # surge let go
            for axis, dof in AXES.items():
                self.capacity[axis] = self._linear_reach(dof)
                lo, hi = free.get(dof, (0.0, 0.0))
                self.capacity_free_X[axis] = (hi, -lo)
            self.B = self.jets.B
            self.thrusters = self.jets.thrusters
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

    def _linear_reach(self, dof: int) -> tuple[float, float]:
        """(+, -) reach of a DOF before a jet is on a bound: the allocator's thrust for a small
        pure request (inside the box, so its unconstrained least-squares answer), scaled."""
        if dof not in self.jets.dofs:
            return (0.0, 0.0)
        lo, hi = self.jets.thrust_bounds(0.0)
        tau = np.zeros(6)
        tau[dof] = 1e-6
        T = self.jets.allocator.allocate(tau, lo, hi).thrust / 1e-6
        self.jets.reset()
        T[np.abs(T) < 1e-9 * max(float(np.max(np.abs(T))), 1e-300)] = 0.0
        reach = []
        for P in (T, -T):
            with np.errstate(divide='ignore'):
                s = np.where(P > 0, hi / P, np.where(P < 0, lo / P, np.inf))
            reach.append(float(np.min(s)) if np.any(P != 0) else 0.0)
        return reach[0], reach[1]

    def can(self, axis: str) -> bool:
        """Whether the vehicle has authority on this axis at zero forward speed (thrust)."""
        return max(self.capacity[axis]) > 1e-9

    def has_fins(self, axis: str) -> bool:
        return any(f[1] == axis for f in self.fins)

    def command(self, X: float = 0.0, M: float = 0.0, N: float = 0.0,
                free_X: bool = False) -> np.ndarray:
        """Actuator commands (duty for thrusters, rad for fins) for fractions of authority.

        `free_X`: the moments may make a net surge force, so they reach further (used where
        the largest moment matters more than standing still: pitching up against the CG).
        """
        X, M, N = (max(-1.0, min(1.0, float(v))) for v in (X, M, N))
        u = np.zeros(len(self.actuators))
        if self.n_thr:
            moments = self.capacity_free_X if free_X else self.capacity
            tau = np.zeros(6)
            tau[0] = X * self.capacity['X'][0 if X >= 0 else 1]
            tau[4] = M * moments['M'][0 if M >= 0 else 1]
            tau[5] = N * moments['N'][0 if N >= 0 else 1]
            jets = self.jets_in_place if X == 0.0 and not free_X else self.jets
            u[:self.n_thr], _ = jets.allocate(tau)
        for idx, axis, sign, max_def in self.fins:
            u[idx] = sign * max_def * (M if axis == 'M' else N)
        return u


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
    """A manoeuvre written in fractions of authority on X, M, N through an Authority."""
    needs: tuple[str, ...] = ()        # axes that need thrust authority at zero speed

    def __init__(self, params: VehicleParams, duration: float | None = None):
        self.alloc = Authority(params)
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
        return (self._pitch_to(est, pitch_ref), 2.0 * e_yaw - 2.0 * est.omega[2])

    def _pitch_to(self, est: Estimate, pitch_ref: float, kp: float = 3.0,
                  kd: float = 1.5) -> float:
        """M fraction of a PD on ZYX pitch (for |pitch| well below 90 degrees)."""
        return kp * (pitch_ref - est.pitch) - kd * est.omega[1]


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
        if self.phase in ('accelerate', 'decelerate') and est.speed > 0.03:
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
        r = est.omega[2]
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
        return (self.kp * err[1] - self.kd * est.omega[1],
                self.kp * err[2] - self.kd * est.omega[2])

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
    """Identification run: surge level steps, a 20/20 yaw zigzag (a fixed yaw moment reversed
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
