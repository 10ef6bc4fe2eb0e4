"""Failsafes of the main control loop (DESIGN.md 4): stale estimate, stale setpoint, depth limit,
motor fault, NaN: all stop, then surface.

A trip is latched with a code, a reason string and a diagnostic level (the values of
diagnostic_msgs/DiagnosticStatus, so a node publishes them on /diagnostics as they are) until
`reset`. What the vehicle does while tripped (`recovery`):
  1. 'stop': zero duty for `stop_time` seconds (the pumps spin down, a stuck command ends);
  2. 'surface': where the estimate is still trustworthy (fresh and finite, no motor fault, the
     trip was not the estimate's) and the layout can pitch, nose up and thrust to the surface
     (a jet vehicle cannot push straight up; a hull that is heavy in water would not rise on
     its own); otherwise stay stopped and let buoyancy act;
  3. 'surfaced': zero duty once the hull's highest point (`hull_top_depth`: a pitched hull
     breaks the surface nose first, its CB still under water) is at or above `surface_depth`,
     until a hull that is heavy in water sinks again: faster than `resurface_sink_rate`, or
     below `resurface_depth` (hysteresis, no chatter).
"""
from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass


class Level(enum.IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""
    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class FailsafeConfig:
    estimate_timeout: float = 0.5        # s without a new estimate
    setpoint_timeout: float = 2.0        # s without a new external setpoint
    max_depth: float = 6.0               # m; beyond it: trip
    stop_time: float = 1.0               # s of all stop before a powered surfacing
    powered_surface: bool = True
    surface_pitch: float = math.radians(-40.0)   # rad (nose up is negative) while surfacing
    surface_speed: float = 0.3           # m/s while surfacing
    surface_depth: float = 0.1           # m: surfaced when the hull's top is at or above this
    resurface_depth: float = 0.5         # m: once surfaced, power up again below this
    resurface_sink_rate: float = 0.03    # m/s: ... or when sinking faster than this

    def __post_init__(self):
        for name in ('estimate_timeout', 'setpoint_timeout', 'max_depth', 'surface_speed'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'failsafe {name} must be a positive number, got {v!r}')
        for name in ('stop_time', 'surface_depth', 'resurface_depth', 'resurface_sink_rate'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f'failsafe {name} must be a non-negative number, got {v!r}')
        if self.resurface_depth < self.surface_depth:
            raise ValueError('failsafe resurface_depth must not be above surface_depth, got '
                             f'{self.resurface_depth!r} < {self.surface_depth!r}')
        if not (math.isfinite(self.surface_pitch) and -math.pi / 2 <= self.surface_pitch < 0):
            raise ValueError('failsafe surface_pitch must be nose up, in [-pi/2, 0) rad, got '
                             f'{self.surface_pitch!r}')


def hull_top_depth(depth: float, R, nose_x: float, tail_x: float, radius: float) -> float:
    """Depth (m, down) of the highest point of a hull of revolution whose CB is at `depth`.

    R is the body-to-ENU rotation; the hull spans body x in [tail_x, nose_x] with the given
    largest radius, so its highest point is an end of the axis lifted by the radius across it.
    """
    up_x = float(R[2][0])                       # ENU up component of the body x axis
    axis_top = max(nose_x * up_x, tail_x * up_x)
    return depth - axis_top - radius * math.sqrt(max(0.0, 1.0 - up_x * up_x))


# trips after which the estimate cannot steer a powered surfacing
_BLIND = {'stale_estimate', 'nan_estimate', 'motor_fault', 'nan_output'}


@dataclass(frozen=True)
class FailsafeState:
    tripped: bool
    code: str                 # '' | stale_estimate | stale_setpoint | depth_limit | motor_fault
    #                           | nan_estimate | nan_output
    reason: str               # human-readable, names the value and the limit
    level: Level
    since: float | None       # s, when it tripped

    @property
    def message(self) -> str:
        return self.reason if self.tripped else 'ok'


def fault_names(bits: int) -> str:
    """Fault bits of a motor status frame as names (canbus.protocol.Fault), else hex."""
    try:
        from lancelet_ros.canbus.protocol import Fault
        names = [f.name for f in Fault if f and bits & f]
        rest = bits & ~sum(int(f) for f in Fault)
    except ImportError:             # the CAN stack is optional for the control core
        names, rest = [], bits
    if rest:
        names.append(hex(rest))
    return '|'.join(n.lower() for n in names)


class Failsafe:
    """The latch. `check_*` trip it; `state` reads it; `reset` clears it."""

    def __init__(self, config: FailsafeConfig = FailsafeConfig()):
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Clear the latch; a condition that still holds trips it again at the next check."""
        self._state = FailsafeState(False, '', 'ok', Level.OK, None)
        self._surfaced = False

    @property
    def state(self) -> FailsafeState:
        return self._state

    @property
    def tripped(self) -> bool:
        return self._state.tripped

    def trip(self, now: float, code: str, reason: str) -> FailsafeState:
        """Latch a trip; the first reason is kept (it is the cause, later ones are effects)."""
        if not self._state.tripped:
            self._state = FailsafeState(True, code, reason, Level.ERROR, float(now))
        return self._state

    # ---- checks -----------------------------------------------------------------------------

    def check_estimate(self, now: float, stamp: float | None, started: float,
                       bad_fields: Sequence[str] = ()) -> bool:
        """Trip on a NaN field or on no estimate for more than estimate_timeout; True if fine."""
        if bad_fields:
            self.trip(now, 'nan_estimate',
                      f'estimate not finite in {", ".join(bad_fields)}: all stop')
            return False
        age = now - (started if stamp is None else stamp)
        if age > self.config.estimate_timeout:
            what = 'no estimate received' if stamp is None else 'estimate stale'
            self.trip(now, 'stale_estimate', f'{what}: {age:.3f} s old, timeout '
                      f'{self.config.estimate_timeout:.3f} s: all stop')
            return False
        return True

    def check_setpoint(self, now: float, stamp: float) -> bool:
        age = now - stamp
        if age > self.config.setpoint_timeout:
            self.trip(now, 'stale_setpoint', f'setpoint stale: {age:.3f} s old, timeout '
                      f'{self.config.setpoint_timeout:.3f} s: stop and surface')
            return False
        return True

    def check_depth(self, now: float, depth: float) -> bool:
        if depth > self.config.max_depth:
            self.trip(now, 'depth_limit', f'depth {depth:.3f} m beyond the limit '
                      f'{self.config.max_depth:.3f} m: stop and surface')
            return False
        return True

    def check_motor_faults(self, now: float, faults: Mapping[str, int] | Sequence[int]) -> bool:
        """faults: fault bits per jet (name -> bits, or in thruster order); any set bit trips."""
        items = faults.items() if isinstance(faults, Mapping) else enumerate(faults, start=1)
        bad = [(k, int(v)) for k, v in items if int(v)]
        if bad:
            what = ', '.join(f'{k if isinstance(k, str) else f"jet{k}"}: {fault_names(b)}'
                             for k, b in bad)
            self.trip(now, 'motor_fault', f'motor fault ({what}): all stop')
            return False
        return True

    def check_output(self, now: float, values: Sequence[float], what: str) -> bool:
        tolist = getattr(values, 'tolist', None)        # an array's floats in one call
        if not all(map(math.isfinite, map(float, values if tolist is None else tolist()))):
            self.trip(now, 'nan_output', f'{what} not finite: all stop')
            return False
        return True

    # ---- what to do -------------------------------------------------------------------------

    def recovery(self, now: float, estimate_ok: bool, depth: float | None,
                 can_pitch: bool, depth_rate: float = 0.0) -> str:
        """'none' (not tripped), 'stop', 'surface' or 'surfaced' for this step; `depth` is
        the depth of the hull's highest point (`hull_top_depth`), `depth_rate` its rate (m/s,
        positive sinking)."""
        s = self._state
        if not s.tripped:
            return 'none'
        if depth is not None and estimate_ok:
            c = self.config
            if depth <= c.surface_depth:
                self._surfaced = True
            elif depth > c.resurface_depth or depth_rate > c.resurface_sink_rate:
                self._surfaced = False
            if self._surfaced:
                return 'surfaced'
        if now - s.since < self.config.stop_time:
            return 'stop'
        if (self.config.powered_surface and can_pitch and estimate_ok
                and s.code not in _BLIND and depth is not None):
            return 'surface'
        return 'stop'
