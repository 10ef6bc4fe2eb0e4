"""Missions: a list of segments, each ended by time or by a condition (config/missions/*.yaml).

    name: default
    description: ...
    segments:
      - name: dive
        setpoint: {depth: 1.0, heading_deg: 0.0, speed: 0.3}   # closed loop
        until: {depth_within: 0.05, for: 5.0}                  # ... for 5 s on end
        timeout: 90                                            # s, then on_timeout
      - name: turn
        setpoint: {pitch_deg: 0.0, heading_change_deg: 180, speed: 0.0}
        until: {heading_within_deg: 5.0, for: 2.0}
        timeout: 40
        on_timeout: abort                                      # next (default) | abort
      - name: surge
        maneuver: {name: surge, duration: 15}                  # open loop, control/maneuvers.py
      - name: wait
        hold: true                                             # the last setpoint, again
        duration: 5

Setpoint keys (SI, angles in degrees in the file): depth (m, down), pitch_deg (positive nose
down: -90 is nose up vertical), heading_deg (ENU yaw, counter-clockwise from east),
heading_change_deg (relative to the heading when the segment starts), speed (m/s). An empty
setpoint `{}` commands nothing: zero duty. `until` conditions all have to hold together:
depth_within (m, of the setpoint depth), depth_above (m: depth <= value), depth_below (m),
pitch_within_deg, heading_within_deg, speed_within (m/s), maneuver_done (true), with `for` the
time they must hold (s, default 0). Errors name the file, the segment and the key.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace

import numpy as np

from lancelet_ros.control.setpoint import (
    Estimate,
    Setpoint,
    SetpointError,
    SetpointLimits,
    heading_pitch,
    validate_setpoint,
    wrap_angle,
)
from lancelet_ros.errors import InputError


class MissionError(InputError):
    """A bad mission file or segment; the message names the file, the segment and the key."""


SEGMENT_KEYS = ('name', 'setpoint', 'maneuver', 'hold', 'duration', 'until', 'timeout',
                'on_timeout')
SETPOINT_KEYS = ('depth', 'pitch_deg', 'heading_deg', 'heading_change_deg', 'speed')
UNTIL_KEYS = ('depth_within', 'depth_above', 'depth_below', 'pitch_within_deg',
              'heading_within_deg', 'speed_within', 'maneuver_done', 'for')
MANEUVER_KEYS = ('name', 'duration')
DEFAULT_TIMEOUT = 120.0    # s, for a condition-ended segment without one


@dataclass(frozen=True)
class Segment:
    name: str
    kind: str                                  # 'setpoint' | 'maneuver' | 'hold'
    setpoint: Setpoint = field(default_factory=Setpoint)
    heading_change: float | None = None        # rad, relative to the heading at the start
    maneuver: str | None = None
    maneuver_duration: float | None = None     # s
    duration: float | None = None              # s: timed segment
    until: dict = field(default_factory=dict)  # condition -> value (SI, rad)
    settle: float = 0.0                        # s the conditions must hold
    timeout: float | None = None               # s, for a condition-ended segment
    on_timeout: str = 'next'


@dataclass(frozen=True)
class Mission:
    name: str
    segments: tuple[Segment, ...]
    description: str = ''
    source: str = '<dict>'


def _num(v, where: str, unit: str, lo: float = -math.inf, hi: float = math.inf,
         lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MissionError(f'{where} must be a number ({unit}), got {v!r}')
    v = float(v)
    if not math.isfinite(v):
        raise MissionError(f'{where} must be finite, got {v!r}')
    if v < lo or (lo_open and v == lo) or v > hi:
        raise MissionError(f'{where} must be in {"(" if lo_open else "["}{lo:g}, {hi:g}] '
                           f'{unit}, got {v!r}')
    return v


def _mapping(v, where: str, keys: tuple[str, ...]) -> dict:
    if not isinstance(v, dict):
        raise MissionError(f'{where} must be a mapping, got {v!r}')
    unknown = sorted(str(k) for k in v if k not in keys)
    if unknown:
        raise MissionError(f'{where}: unknown key `{unknown[0]}` (valid: {", ".join(keys)})')
    return v


def _segment(doc, where: str, limits: SetpointLimits, params) -> Segment:
    if not isinstance(doc, dict):
        raise MissionError(f'{where} must be a mapping, got {doc!r}')
    name = doc.get('name')
    if not isinstance(name, str) or not name:
        raise MissionError(f'{where}.name must be a non-empty string, got {name!r}')
    where = f'{where} ({name})'
    doc = _mapping(doc, where, SEGMENT_KEYS)
    kinds = [k for k in ('setpoint', 'maneuver', 'hold') if k in doc]
    if len(kinds) != 1:
        raise MissionError(f'{where}: give exactly one of setpoint, maneuver, hold '
                           f'(got {", ".join(kinds) or "none"})')
    kind = kinds[0]
    kw: dict = {'name': name, 'kind': kind}
    if kind == 'setpoint':
        sp = _mapping(doc['setpoint'] if doc['setpoint'] is not None else {},
                      f'{where}.setpoint', SETPOINT_KEYS)
        vals = {k: _num(v, f'{where}.setpoint.{k}', 'm, deg or m/s') for k, v in sp.items()}
        if 'heading_deg' in vals and 'heading_change_deg' in vals:
            raise MissionError(f'{where}.setpoint: give heading_deg or heading_change_deg, '
                               'not both')
        fields_ = {'depth': vals.get('depth'), 'speed': vals.get('speed')}
        if 'pitch_deg' in vals:
            fields_['pitch'] = math.radians(vals['pitch_deg'])
        if 'heading_deg' in vals:
            fields_['heading'] = math.radians(vals['heading_deg'])
        try:
            kw['setpoint'] = validate_setpoint(Setpoint(**fields_), limits)
        except SetpointError as e:
            key = {'pitch': 'pitch_deg', 'heading': 'heading_deg'}.get(e.field, e.field)
            raise MissionError(f'{where}.setpoint.{key}: {e}') from None
        if 'heading_change_deg' in vals:
            kw['heading_change'] = math.radians(vals['heading_change_deg'])
    elif kind == 'maneuver':
        m = _mapping(doc['maneuver'], f'{where}.maneuver', MANEUVER_KEYS)
        mname = m.get('name')
        if not isinstance(mname, str) or not mname:
            raise MissionError(f'{where}.maneuver.name must name a manoeuvre, got {mname!r}')
        kw['maneuver'] = mname
        if 'duration' in m:
            kw['maneuver_duration'] = _num(m['duration'], f'{where}.maneuver.duration', 's',
                                           lo=0.0, lo_open=True)
        if params is not None:
            from lancelet_ros.control.maneuvers import make_maneuver
            try:
                make_maneuver(mname, params, kw.get('maneuver_duration'))
            except (ValueError, FileNotFoundError) as e:
                raise MissionError(f'{where}.maneuver.name: {e}') from None
    elif doc['hold'] is not True:
        raise MissionError(f'{where}.hold must be true (it repeats the last setpoint)')
    if 'duration' in doc:
        kw['duration'] = _num(doc['duration'], f'{where}.duration', 's', lo=0.0, lo_open=True)
    if 'until' in doc:
        u = _mapping(doc['until'], f'{where}.until', UNTIL_KEYS)
        until = {}
        for k, v in u.items():
            if k == 'for':
                kw['settle'] = _num(v, f'{where}.until.for', 's', lo=0.0)
            elif k == 'maneuver_done':
                if v is not True:
                    raise MissionError(f'{where}.until.maneuver_done must be true')
                if kind != 'maneuver':
                    raise MissionError(f'{where}.until.maneuver_done needs a maneuver segment')
                until[k] = True
            elif k.endswith('_deg'):
                until[k[:-4]] = math.radians(_num(v, f'{where}.until.{k}', 'deg', lo=0.0,
                                                  lo_open=True))
            else:
                until[k] = _num(v, f'{where}.until.{k}', 'm or m/s', lo=0.0)
        needs = {'depth_within': ('depth', 'depth'), 'pitch_within': ('pitch', 'pitch_deg'),
                 'speed_within': ('speed', 'speed')}
        sp = kw.get('setpoint', Setpoint())
        for cond, (attr, key) in needs.items():
            if cond in until and kind == 'setpoint' and getattr(sp, attr) is None:
                raise MissionError(f'{where}.until.{cond} needs setpoint.{key}')
        if 'heading_within' in until and kind == 'setpoint' and sp.heading is None and \
                kw.get('heading_change') is None:
            raise MissionError(f'{where}.until.heading_within needs setpoint.heading_deg or '
                               'heading_change_deg')
        if not until:
            raise MissionError(f'{where}.until must hold at least one condition')
        kw['until'] = until
        kw['timeout'] = _num(doc.get('timeout', DEFAULT_TIMEOUT), f'{where}.timeout', 's',
                             lo=0.0, lo_open=True)
    elif 'timeout' in doc:
        raise MissionError(f'{where}.timeout only applies with `until`')
    on_timeout = doc.get('on_timeout', 'next')
    if on_timeout not in ('next', 'abort'):
        raise MissionError(f'{where}.on_timeout must be next or abort, got {on_timeout!r}')
    kw['on_timeout'] = on_timeout
    if 'duration' not in kw and 'until' not in kw and kind != 'maneuver':
        raise MissionError(f'{where}: needs a duration or an until condition to end')
    return Segment(**kw)


def mission_from_dict(doc, source: str = '<dict>', limits: SetpointLimits | None = None,
                      params=None) -> Mission:
    """Validate a parsed mission; with params (VehicleParams) manoeuvres are built to check."""
    limits = limits or SetpointLimits()
    doc = _mapping(doc, f'{source}: mission', ('name', 'description', 'segments'))
    name = doc.get('name', os.path.splitext(os.path.basename(source))[0])
    segs = doc.get('segments')
    if not isinstance(segs, list) or not segs:
        raise MissionError(f'{source}: `segments` must be a non-empty list')
    segments = tuple(_segment(s, f'{source}: segments[{i}]', limits, params)
                     for i, s in enumerate(segs))
    names = [s.name for s in segments]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise MissionError(f'{source}: segment names must be unique, repeated: {dup}')
    return Mission(name=str(name), segments=segments,
                   description=str(doc.get('description', '')), source=source)


def mission_path(name_or_path: str) -> str:
    """A mission file as given, or a bare name in config/missions/."""
    if os.path.exists(name_or_path) or os.sep in name_or_path:
        return name_or_path
    from lancelet_ros.paths import config_path
    name = name_or_path if name_or_path.endswith('.yaml') else name_or_path + '.yaml'
    return config_path('missions', name)


def load_mission(name_or_path: str, limits: SetpointLimits | None = None,
                 params=None) -> Mission:
    """Read and validate a mission file (a path, or a bare name in config/missions/)."""
    from lancelet_ros.paths import read_yaml
    path = mission_path(name_or_path)
    doc = read_yaml(path, 'mission file', MissionError)
    return mission_from_dict(doc, source=path, limits=limits, params=params)


# ---- running a mission ----------------------------------------------------------------------

@dataclass(frozen=True)
class MissionStep:
    """What the mission asks for this control step."""
    kind: str                    # 'setpoint' | 'maneuver' | 'done' | 'aborted'
    setpoint: Setpoint | None    # for 'setpoint'
    duty: np.ndarray | None      # actuator commands for 'maneuver'
    segment: str                 # '' when finished
    index: int                   # segment index, len(segments) when finished
    elapsed: float               # s in the segment
    note: str = ''               # why the last segment ended (timeout, done, ...)


class MissionRunner:
    """Steps a Mission against the estimate; `update(now, est) -> MissionStep`."""

    def __init__(self, mission: Mission, params=None):
        self.mission = mission
        self.params = params
        self.reset()

    def reset(self) -> None:
        self.index = -1
        self._t0 = None
        self._since_ok: float | None = None
        self._setpoint = Setpoint()
        self._maneuver = None
        self.finished = ''          # '' running, 'done' or 'aborted'
        self.note = ''

    @property
    def segment(self) -> Segment | None:
        if 0 <= self.index < len(self.mission.segments):
            return self.mission.segments[self.index]
        return None

    def _start(self, i: int, now: float, est: Estimate) -> None:
        self.index = i
        self._t0 = now
        self._since_ok = None
        if i >= len(self.mission.segments):
            self.finished = 'done'
            return
        seg = self.mission.segments[i]
        self._maneuver = None
        if seg.kind == 'setpoint':
            sp = seg.setpoint
            if seg.heading_change is not None:
                heading, _, _ = heading_pitch(est.R)
                sp = Setpoint(depth=sp.depth, pitch=sp.pitch, speed=sp.speed,
                              heading=wrap_angle(heading + seg.heading_change))
            self._setpoint = sp
        elif seg.kind == 'maneuver':
            if self.params is None:
                raise MissionError(f'segment {seg.name}: a manoeuvre needs the vehicle params')
            from lancelet_ros.control.maneuvers import make_maneuver
            self._maneuver = make_maneuver(seg.maneuver, self.params, seg.maneuver_duration)

    def _conditions_hold(self, seg: Segment, est: Estimate) -> bool:
        sp = self._setpoint
        heading, pitch, horizontal = heading_pitch(est.R)
        for k, v in seg.until.items():
            if k == 'depth_within' and not abs(est.depth - sp.depth) <= v:
                return False
            if k == 'depth_above' and not est.depth <= v:
                return False
            if k == 'depth_below' and not est.depth >= v:
                return False
            if k == 'pitch_within' and not abs(pitch - sp.pitch) <= v:
                return False
            if k == 'heading_within' and not (horizontal > 0.3 and
                                              abs(wrap_angle(heading - sp.heading)) <= v):
                return False
            if k == 'speed_within' and not abs(est.speed - sp.speed) <= v:
                return False
            if k == 'maneuver_done' and not (self._maneuver is not None and self._maneuver.done):
                return False
        return True

    def update(self, now: float, est: Estimate, speed: float | None = None) -> MissionStep:
        """The step at `now`; `speed` (m/s, signed, e.g. the autopilot's SurgeObserver) is
        what a manoeuvre sees as u: a pitot's est.speed cannot go negative, so the surge
        trial's brake, which waits for u to reach zero, would reverse for ever on it."""
        segs = self.mission.segments
        if self.index < 0:
            self._start(0, now, est)
        while not self.finished:
            seg = segs[self.index]
            elapsed = now - self._t0
            end = None
            if seg.duration is not None and elapsed >= seg.duration:
                end = 'duration'
            if seg.kind == 'maneuver' and not seg.until and (
                    self._maneuver.done or elapsed >= self._maneuver.duration):
                end = 'maneuver done' if self._maneuver.done else 'maneuver duration'
            if seg.until:
                if self._conditions_hold(seg, est):
                    if self._since_ok is None:
                        self._since_ok = now
                    if now - self._since_ok >= seg.settle:
                        end = 'condition'
                else:
                    self._since_ok = None
                if end is None and elapsed >= seg.timeout:
                    if seg.on_timeout == 'abort':
                        self.finished = 'aborted'
                        self.note = f'segment {seg.name} timed out after {seg.timeout:g} s'
                        break
                    end = 'timeout'
            if end is None:
                break
            self.note = f'segment {seg.name} ended: {end}'
            self._start(self.index + 1, now, est)
        if self.finished:
            return MissionStep(self.finished, None, None, '', len(segs), 0.0, self.note)
        seg = segs[self.index]
        elapsed = now - self._t0
        if seg.kind == 'maneuver':
            if speed is not None and math.isfinite(speed):
                est = replace(est, speed=float(speed))
            duty = np.asarray(self._maneuver(elapsed, est), dtype=float)
            return MissionStep('maneuver', None, duty, seg.name, self.index, elapsed, self.note)
        return MissionStep('setpoint', self._setpoint, None, seg.name, self.index, elapsed,
                           self.note)
