"""The main control loop's core (DESIGN.md 4): mission or setpoints -> controllers -> bounded
allocation -> duty, under the failsafes. main_control_node calls `MainControl.update` at its
fixed rate; nothing here knows about ROS.

Where the setpoint comes from (`status.mode`):
  'idle'     nothing asked yet: zero duty;
  'mission'  the loaded mission (started by `start_mission`, or at the first update with
             autostart); 'done' / 'aborted' after it: zero duty;
  'external' a setpoint from `set_setpoint` or `update(..., setpoint_override=...)`: it takes
             over from a running mission, and has to keep coming (stale setpoint failsafe);
  'failsafe' tripped: stop, then surface (control/failsafe.py), until `reset_failsafe`.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.control.allocation import JetAllocator, default_weights
from lancelet_ros.control.controllers import Autopilot, ControllerConfig, restoring_function
from lancelet_ros.control.failsafe import (
    Failsafe,
    FailsafeConfig,
    FailsafeState,
    Level,
    hull_top_depth,
)
from lancelet_ros.control.mission import Mission, MissionRunner
from lancelet_ros.control.setpoint import (
    Estimate,
    Setpoint,
    SetpointError,
    SetpointLimits,
    validate_setpoint,
)


@dataclass
class ControlStatus:
    """What one step did, for /diagnostics and logging."""
    now: float
    mode: str                              # idle | mission | external | done | aborted | failsafe
    level: Level
    message: str
    failsafe: FailsafeState
    recovery: str                          # none | stop | surface | surfaced
    setpoint: Setpoint | None
    segment: str = ''
    segment_index: int = -1
    refused: str = ''                      # why the last offered setpoint was refused
    thrust: np.ndarray | None = None       # N per jet
    saturated: np.ndarray | None = None    # bool per jet
    pitch_command: float | None = None     # rad
    errors: dict = field(default_factory=dict)

    def key_values(self) -> dict[str, str]:
        """Flat strings for a DiagnosticStatus's values."""
        kv = {'mode': self.mode, 'recovery': self.recovery, 'segment': self.segment,
              'failsafe': self.failsafe.code or 'none'}
        if self.refused:
            kv['refused_setpoint'] = self.refused
        if self.setpoint is not None:
            for k, v in self.setpoint.as_dict().items():
                if v is not None:
                    kv[f'setpoint_{k}'] = f'{v:.4g}'
        for k, v in self.errors.items():
            kv[f'error_{k}'] = f'{v:.4g}'
        return kv


class MainControl:
    """One `update(now, estimate, setpoint_override=None) -> (duty, wrench_desired, status)`
    per control period. duty (n_actuators,): thruster duty in [-1, 1] in the vehicle file's
    order, then fin inputs (rad); wrench_desired (6,): the controllers' tau (N, N m, body)."""

    def __init__(self, params, mission: Mission | None = None, *,
                 controller: ControllerConfig | None = None,
                 failsafe: FailsafeConfig | None = None,
                 limits: SetpointLimits | None = None, autostart: bool = True,
                 nominal_dt: float = 0.02):
        self.params = params
        self.allocator = JetAllocator(params)
        # in place (speed 0) the surge force is held as firmly as the moments: when pitch and
        # yaw saturate together (a turn that starts with a pitch correction) the moments-first
        # allocator would trade them for forward thrust (0.8 N on lancelet_4jet) and the hull
        # would make way during a turn in place
        w = default_weights(self.allocator.B)
        w[0] = w[3:].max()
        self.allocator_in_place = JetAllocator(params, weights=w)
        self.n_u = len(params.actuators)
        self.n_thr = self.allocator.n
        self.autopilot = Autopilot(controller or surge_config(params),
                                   restoring_function(params))
        cap = self.allocator.pure_capacity()
        self.autopilot.limit_outputs(surge=cap.get(0, (0.0, 0.0)) if 0 in cap else None,
                                     pitch=cap.get(4), yaw=cap.get(5))
        self.capacity = cap
        self.failsafe = Failsafe(failsafe or FailsafeConfig())
        self.limits = limits or SetpointLimits()
        self.mission = mission
        self.runner = MissionRunner(mission, params) if mission is not None else None
        self.autostart = autostart and mission is not None
        if not (math.isfinite(nominal_dt) and nominal_dt > 0):
            raise ValueError(f'nominal_dt must be a positive time step in s, got {nominal_dt!r}')
        self.nominal_dt = nominal_dt
        self.can_pitch = 4 in self.allocator.dofs
        self._hull_extent = params.extent                   # nose x, tail x, radius (m)
        self.mode = 'idle'
        self._started: float | None = None
        self._last_now: float | None = None
        self._estimate: Estimate | None = None
        self._external: Setpoint | None = None
        self._external_stamp: float | None = None
        self._refused = ''
        self._faults: Mapping[str, int] | Sequence[int] = ()
        self._last: tuple | None = None
        self._X_applied: float | None = None

    # ---- inputs between steps ---------------------------------------------------------------

    def start_mission(self, now: float) -> None:
        if self.runner is None:
            raise ValueError('no mission loaded')
        self.runner.reset()
        self.autopilot.reset()
        self._external = None
        self.mode = 'mission'

    def set_setpoint(self, now: float, setpoint: Setpoint) -> str:
        """Offer an external setpoint; '' if taken, else the reason it was refused (the last
        valid setpoint stays in force)."""
        try:
            validate_setpoint(setpoint, self.limits)
        except SetpointError as e:
            self._refused = str(e)
            return self._refused
        if not math.isfinite(now):
            raise ValueError(f'now must be a finite time in s, got {now!r}')
        self._refused = ''
        self._external = setpoint
        self._external_stamp = float(now)
        if self.mode != 'external':
            self.autopilot.reset()
        self.mode = 'external' if self.mode != 'failsafe' else self.mode
        return ''

    def report_motor_faults(self, now: float, faults: Mapping[str, int] | Sequence[int]) -> None:
        """Fault bits per jet from the motor driver's status (name -> bits or in jet order);
        any set bit trips the motor_fault failsafe at the next update."""
        items = faults.values() if isinstance(faults, Mapping) else faults
        for v in items:
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f'motor fault bits must be non-negative integers, got {v!r}')
        self._faults = dict(faults) if isinstance(faults, Mapping) else list(faults)

    def reset_failsafe(self, now: float) -> None:
        """Clear a latched failsafe; the loop goes idle (start the mission or send a setpoint)."""
        self.failsafe.reset()
        self.autopilot.reset()
        self.allocator.reset()
        self.allocator_in_place.reset()
        self._external = None
        self.mode = 'idle'

    # ---- the step ---------------------------------------------------------------------------

    def update(self, now: float, estimate: Estimate | None,
               setpoint_override: Setpoint | None = None
               ) -> tuple[np.ndarray, np.ndarray, ControlStatus]:
        if not (isinstance(now, (int, float)) and math.isfinite(now)):
            raise ValueError(f'now must be a finite time in s, got {now!r}')
        now = float(now)
        if self._last_now is not None and now < self._last_now:
            raise ValueError(f'time went backwards: now {now} s after {self._last_now} s')
        if self._last_now is not None and now == self._last_now and self._last is not None:
            return self._last
        dt = self.nominal_dt if self._last_now is None else now - self._last_now
        self._last_now = now
        if self._started is None:
            self._started = now
            if self.autostart:
                self.start_mission(now)
        if estimate is not None:
            self._estimate = estimate
        if setpoint_override is not None:
            self.set_setpoint(now, setpoint_override)
        est = self._estimate
        fs = self.failsafe
        # failsafe checks, in order of what they make unknowable
        est_ok = fs.check_estimate(now, None if est is None else est.stamp, self._started,
                                   est.bad_fields() if est is not None else ())
        # within the start-up grace there may be no estimate yet: nothing to steer by
        est_ok = est_ok and est is not None
        if est_ok:
            fs.check_depth(now, est.depth)
        fs.check_motor_faults(now, self._faults)
        if self.mode == 'external' and self._external_stamp is not None:
            fs.check_setpoint(now, self._external_stamp)
        tau = np.zeros(6)
        duty = np.zeros(self.n_u)
        self._X_applied = None
        status = ControlStatus(now=now, mode=self.mode, level=Level.OK, message='ok',
                               failsafe=fs.state, recovery='none', setpoint=None,
                               refused=self._refused)
        self._refused = ''             # reported once, in the step that follows the refusal
        if not fs.tripped and not est_ok:
            status.message = 'waiting for the first estimate'
        elif not fs.tripped:
            setpoint, m_duty = self._source(now, est, status)
            if m_duty is not None:
                duty = self._check_duty(m_duty)
                tau = self.allocator.B @ self._static_thrust(duty[:self.n_thr])
            elif setpoint is not None:
                duty, tau = self._closed_loop(setpoint, est, dt, status)
            if not (fs.check_output(now, tau, 'desired wrench') and
                    fs.check_output(now, duty, 'duty')):
                duty = np.zeros(self.n_u)
                tau = np.zeros(6)
        if fs.tripped:
            self.mode = 'failsafe'
            status.mode = 'failsafe'
            status.failsafe = fs.state
            top = hull_top_depth(est.depth, est.R, *self._hull_extent) if est_ok else None
            rec = fs.recovery(now, est_ok, top, self.can_pitch,
                              est.depth_rate if est_ok else 0.0)
            status.recovery = rec
            duty = np.zeros(self.n_u)
            tau = np.zeros(6)
            if rec == 'surface':
                c = fs.config
                sp = Setpoint(pitch=c.surface_pitch, speed=c.surface_speed)
                status.setpoint = sp
                duty, tau = self._closed_loop(sp, est, dt, status)
                if not (np.all(np.isfinite(duty)) and np.all(np.isfinite(tau))):
                    duty, tau = np.zeros(self.n_u), np.zeros(6)
            else:
                self.autopilot.reset()
                self.allocator.reset()
                self.allocator_in_place.reset()
            status.level = Level.ERROR
            status.message = f'{fs.state.reason} ({rec})'
        elif status.refused:
            status.level = Level.WARN
            status.message = f'setpoint refused: {status.refused}'
        # the speed observer follows every step, so after a manoeuvre or a stop it still
        # knows which way the hull is going (the pitot cannot tell)
        if self._X_applied is None:
            if est_ok:
                self.autopilot.track_speed(est.speed, dt)
            self._X_applied = float(tau[0])
        self.autopilot.note_surge_force(self._X_applied)
        self._last = (duty, tau, status)
        return self._last

    # ---- pieces -----------------------------------------------------------------------------

    def _source(self, now: float, est: Estimate, status: ControlStatus):
        """(setpoint, manoeuvre duty) for this step from the mode."""
        if self.mode == 'external':
            status.setpoint = self._external
            return self._external, None
        if self.mode == 'mission':
            step = self.runner.update(now, est, speed=self.autopilot.speed)
            status.segment, status.segment_index = step.segment, step.index
            if step.kind in ('done', 'aborted'):
                self.mode = step.kind
                status.mode = step.kind
                status.message = step.note
                self.autopilot.reset()
                return None, None
            if step.kind == 'maneuver':
                self.autopilot.reset()
                return None, step.duty
            status.setpoint = step.setpoint
            return step.setpoint, None
        return None, None

    def _closed_loop(self, setpoint: Setpoint, est: Estimate, dt: float,
                     status: ControlStatus) -> tuple[np.ndarray, np.ndarray]:
        out = self.autopilot.update(setpoint, est, dt)
        nu_r = np.array([self.autopilot.speed, 0.0, 0.0, *est.omega])
        allocator = self.allocator_in_place if setpoint.speed == 0.0 else self.allocator
        thr_duty, alloc = allocator.allocate(out.tau, nu_r)
        self._X_applied = float(alloc.wrench[0])
        duty = np.zeros(self.n_u)
        duty[:self.n_thr] = thr_duty
        status.thrust = alloc.thrust
        status.saturated = alloc.saturated
        status.pitch_command = out.pitch_command
        status.errors = out.errors
        return duty, out.tau

    def _check_duty(self, duty: np.ndarray) -> np.ndarray:
        duty = np.asarray(duty, dtype=float)
        if duty.shape != (self.n_u,):
            raise ValueError(f'manoeuvre returned {duty.shape} commands, expected {self.n_u}')
        out = duty.copy()
        out[:self.n_thr] = np.clip(out[:self.n_thr], -1.0, 1.0)
        return out

    def _static_thrust(self, duty: np.ndarray) -> np.ndarray:
        thr = self.allocator._thr
        V = self.allocator.thrusters.supply_voltage
        return np.array([thr.static_thrust(t, d, V)
                         for t, d in zip(self.allocator.thrusters.thrusters, duty)])


def surge_config(params, speed: float = 0.5) -> ControllerConfig:
    """ControllerConfig with the surge observer's mass (m - X_udot) and quadratic drag
    (-X(u) / u^2 at `speed`, m/s) from the vehicle's model, the same drag as the speed loop's
    feedforward; the loop gains are the defaults."""
    import dataclasses

    from lancelet_ros.model.hydrodynamics import surge_mass_and_drag
    mass, drag = surge_mass_and_drag(params, speed)
    return dataclasses.replace(ControllerConfig(), surge_mass=mass, surge_drag=drag,
                               drag_feedforward=drag)
