"""Closed-loop depth, pitch, heading and speed control for a finless jet vehicle.

The 4-jet Lancelet's jets all push along +x, so the only way to change depth is to fly: an outer
depth loop commands pitch, an inner pitch loop commands the pitch moment M; heading is held by the
yaw moment N (differential side jets), speed by the surge force X (common thrust). The output
is the desired body wrench tau = [X, Y, Z, K, M, N] (N, N m) for the allocator.

The speed through the water comes from a pitot, V = sqrt(2 dp / rho) >= 0: it cannot tell
forward from backward (a nose port in the wake of a hull going backwards reads about 0), nor a
small speed from its noise. `SurgeObserver` gives the speed loop a signed speed: its sign from a
surge model driven by the commanded force (the speed changes sign only where thrust pushes it
through zero), its magnitude from the pitot where the pitot reads above its noise floor. Speed
0 asks for no surge force: only a braking impulse, bounded by the momentum the model says the
vehicle has, so a speed loop cannot chase its own rectified noise backwards.

Attitude comes as a quaternion. Pitch and heading are measured from the body x axis (see
setpoint.heading_pitch), which is well defined through the pole; the heading loop fades out as
the nose nears vertical (its error is then meaningless and the body z moment no longer turns the
heading) and keeps only rate damping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lancelet_ros.checks import non_negative, time_step
from lancelet_ros.control.setpoint import Estimate, Setpoint, heading_pitch, wrap_angle
from lancelet_ros.estimation.surge import SurgeObserver


class PID:
    """u = kp e + ki int(e) + kd e_dot + feedforward, clipped to [out_min, out_max].

    Anti-windup by conditional integration: the integral does not grow while the output is
    saturated in the direction the error pushes; it is also kept within +-i_limit (in output
    units, i.e. ki * int(e)). e_dot is the caller's (e.g. minus a measured rate, which avoids the
    derivative kick of a setpoint step); without it the error is differenced.
    """

    def __init__(self, kp: float, ki: float = 0.0, kd: float = 0.0,
                 out_min: float = -math.inf, out_max: float = math.inf,
                 i_limit: float = math.inf):
        self.kp = non_negative('kp', kp)
        self.ki = non_negative('ki', ki)
        self.kd = non_negative('kd', kd)
        if not out_min < out_max:
            raise ValueError(f'out_min must be below out_max, got {out_min!r}, {out_max!r}')
        self.out_min, self.out_max = float(out_min), float(out_max)
        if not i_limit >= 0:
            raise ValueError(f'i_limit must be non-negative, got {i_limit!r}')
        self.i_limit = float(i_limit)
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0            # ki * int(e), output units
        self._last_error: float | None = None

    def update(self, error: float, dt: float, error_rate: float | None = None,
               feedforward: float = 0.0, integrate: bool = True) -> float:
        dt = time_step(dt)
        if error_rate is None:
            error_rate = 0.0 if self._last_error is None else (error - self._last_error) / dt
        self._last_error = error
        u_pd = self.kp * error + self.kd * error_rate + feedforward
        u = u_pd + self.integral
        if integrate and self.ki > 0.0:
            trial = self.integral + self.ki * error * dt
            trial = min(max(trial, -self.i_limit), self.i_limit)
            u_trial = u_pd + trial
            pushing_out = (u_trial > self.out_max and trial > self.integral) or (
                u_trial < self.out_min and trial < self.integral)
            if not pushing_out:
                self.integral = trial
                u = u_trial
        return min(max(u, self.out_min), self.out_max)


def second_order_gains(J: float, wn: float, zeta: float = 0.9,
                       integral_ratio: float = 0.2) -> tuple[float, float, float]:
    """(kp, ki, kd) placing J theta_ddot = M on wn (rad/s), damping zeta; ki = ratio * wn * kp."""
    for name, v in (('J', J), ('wn', wn), ('zeta', zeta)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f'{name} must be positive, got {v!r}')
    kp = J * wn * wn
    return kp, integral_ratio * wn * kp, 2.0 * zeta * wn * J


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits; SI units. Defaults suit the 4-jet Lancelet file (see `for_vehicle`)."""
    # inner pitch loop: moment per rad, per rad s, per rad/s
    # (second_order_gains(J=0.0486 kg m^2, the 4-jet's M_qq with added mass, wn=3 rad/s): fast
    # enough to beat the Munk moment at cruise, slow enough for the 0.15 s pump lag)
    pitch_kp: float = 0.437
    pitch_ki: float = 0.262
    pitch_kd: float = 0.262
    pitch_i_limit: float = 0.03          # N m
    gravity_feedforward: bool = True     # cancel the CG-below-CB moment of the actual attitude
    # outer depth loop: pitch per m of depth error
    depth_kp: float = 1.5                # rad/m
    depth_ki: float = 0.3                # rad/(m s): the trim pitch of a heavy or light hull
    depth_kd: float = 2.0                # rad/(m/s)
    depth_pitch_limit: float = math.radians(30.0)
    depth_i_limit: float = math.radians(30.0)
    depth_min_speed: float = 0.05        # m/s: below it the depth integral is frozen
    # low-passes of the derivative terms' measurements (0: none). The depth filter's rate has
    # ~6 mm/s of noise from 2 mm of static-pressure noise: times depth_kd and pitch_kp it was
    # most of the pitch-moment noise (top/bottom duty std 0.15 in a 1 m hold); the gyro's
    # 1e-3 rad/s resolution steps drive the heading D term
    depth_rate_tau: float = 0.5          # s, depth rate in the depth loop
    rate_tau: float = 0.05               # s, body rates in the pitch, heading and roll loops
    # heading loop
    heading_kp: float = 0.437
    heading_ki: float = 0.262
    heading_kd: float = 0.262
    heading_i_limit: float = 0.02        # N m
    heading_fade_start: float = math.radians(60.0)   # |pitch| where the heading loop fades out
    heading_fade_end: float = math.radians(80.0)     # |pitch| beyond which only damping is left
    # speed loop: force per m/s of speed error. Gentle on purpose: the pitot speed has 0.02 m/s
    # of noise at cruise and the 4-jet's drag is 0.09 N at 0.5 m/s, so 4 N/(m/s) made 0.1 N of
    # surge noise that flipped the side jets through their dead band several times a second;
    # the drag feedforward (main_control.surge_config: the model's -X_uu) does the steady part
    speed_kp: float = 1.0
    speed_ki: float = 0.3
    speed_i_limit: float = 2.0           # N
    drag_feedforward: float = 0.0        # N/(m/s)^2: X = c u_ref |u_ref| (0: integral does it)
    # signed speed (SurgeObserver): surge model and where the pitot stops meaning anything
    surge_mass: float = 1.595            # kg, m - X_udot (M[0, 0] of lancelet_4jet)
    surge_drag: float = 0.309            # N/(m/s)^2, -X_uu (lancelet_4jet, the model at 0.5 m/s)
    pitot_floor: float = 0.15            # m/s: below it a pitot reads its noise (and 1 degree of
    #                                      attitude error in the port-height correction is
    #                                      26 Pa, 0.23 m/s), not speed
    speed_correction_tau: float = 0.3    # s: the model follows the pitot's magnitude
    brake_margin: float = 1.2            # braking impulse at speed 0: this times m |u|
    brake_kp: float = 4.0                # N/(m/s): braking force at speed 0
    stop_speed: float = 0.03             # m/s: at speed 0, braking ends below it (the model's
    #                                      speed: the pitot cannot see it)
    # roll damping (used only where the layout makes a roll moment)
    roll_kp: float = 0.01
    roll_kd: float = 0.005
    # reference rate limits (a step of 180 degrees becomes a ramp the loops can follow)
    max_pitch_rate: float = math.radians(30.0)       # rad/s
    max_heading_rate: float = math.radians(30.0)     # rad/s
    max_depth_rate: float = 0.1                      # m/s (0.3 m/s cruise at 20 degrees)
    max_speed_sq_rate: float = 0.06                  # (m/s)^2/s on u_ref |u_ref|: a speed
    #                                                  step ramps so the pitch loop keeps up
    #                                                  with the Munk moment, which grows with
    #                                                  u^2 (0.3 -> 0.65 m/s in 5.5 s; from
    #                                                  rest to 0.3 m/s in 1.5 s)
    # output limits (N, N m); the allocator saturates anyway, these bound the integrators
    max_surge_force: float = 4.6
    min_surge_force: float = -2.76
    max_pitch_moment: float = 0.055
    max_yaw_moment: float = 0.055

    @classmethod
    def for_vehicle(cls, M: np.ndarray, wn: float = 3.0, zeta: float = 0.9,
                    moment_limit: float | None = None, surge_drag: float | None = None,
                    **changes) -> ControllerConfig:
        """Pitch and heading gains placed on wn (rad/s) for the mass matrix M (6, 6) of
        model/vehicle.py (M_RB + M_A), the surge observer's mass from M[0, 0] and its drag
        (N/(m/s)^2, -X_uu) if given; other fields from `changes`."""
        M = np.asarray(M, dtype=float)
        kp, ki, kd = second_order_gains(float(M[4, 4]), wn, zeta)
        kpn, kin, kdn = second_order_gains(float(M[5, 5]), wn, zeta)
        g = {'pitch_kp': kp, 'pitch_ki': ki, 'pitch_kd': kd,
             'heading_kp': kpn, 'heading_ki': kin, 'heading_kd': kdn,
             'surge_mass': float(M[0, 0])}
        if surge_drag is not None:
            g['surge_drag'] = float(surge_drag)
        if moment_limit is not None:
            g.update(max_pitch_moment=moment_limit, max_yaw_moment=moment_limit)
        g.update(changes)
        return cls(**g)


class RateLimiter:
    """Moves a reference toward its target at most `rate` per second (angles: wrap=True)."""

    def __init__(self, rate: float, wrap: bool = False):
        self.rate = non_negative('rate', rate)
        self.wrap = wrap
        self.value: float | None = None

    def reset(self, value: float | None = None) -> None:
        self.value = value

    def update(self, target: float, dt: float) -> float:
        if self.value is None:
            self.value = target
            return target
        diff = wrap_angle(target - self.value) if self.wrap else target - self.value
        step = min(max(diff, -self.rate * dt), self.rate * dt)
        self.value = wrap_angle(self.value + step) if self.wrap else self.value + step
        return self.value


@dataclass
class ControlOutput:
    """One step of the autopilot: the wrench and the intermediate commands, for logging."""
    tau: np.ndarray                      # (6,) N, N m, body
    pitch_command: float | None          # rad, from the depth loop or the setpoint ramp
    heading_command: float | None        # rad
    heading_weight: float                # 1: heading loop fully on, 0: damping only
    errors: dict


class Autopilot:
    """Depth (through pitch), pitch, heading and speed loops -> desired wrench tau (6,).

    restoring: callable q -> g(q) (6,), the model's restoring term (see `restoring_function`),
    for the gravity feedforward of the pitch and roll moments; None disables it.
    """

    def __init__(self, config: ControllerConfig = ControllerConfig(), restoring=None):
        c = config
        self.config = c
        self.restoring = restoring if c.gravity_feedforward else None
        self.pitch_pid = PID(c.pitch_kp, c.pitch_ki, c.pitch_kd, -c.max_pitch_moment,
                             c.max_pitch_moment, c.pitch_i_limit)
        self.depth_pid = PID(c.depth_kp, c.depth_ki, c.depth_kd, -c.depth_pitch_limit,
                             c.depth_pitch_limit, c.depth_i_limit)
        self.heading_pid = PID(c.heading_kp, c.heading_ki, c.heading_kd, -c.max_yaw_moment,
                               c.max_yaw_moment, c.heading_i_limit)
        self.speed_pid = PID(c.speed_kp, c.speed_ki, 0.0, c.min_surge_force, c.max_surge_force,
                             c.speed_i_limit)
        self.pitch_ref = RateLimiter(c.max_pitch_rate)
        self.heading_ref = RateLimiter(c.max_heading_rate, wrap=True)
        self.depth_ref = RateLimiter(c.max_depth_rate)
        self.speed_ref = RateLimiter(c.max_speed_sq_rate)     # on u_ref |u_ref|
        self._heading_memory: float | None = None
        # the signed speed outlives a controller reset (it is the vehicle's, not the loop's)
        self.speed_observer = SurgeObserver(c.surge_mass, c.surge_drag, c.pitot_floor,
                                            c.speed_correction_tau)
        self._X_next = 0.0                 # N, the surge force acting over the coming step
        self._brake: float | None = None   # N s of braking left at speed 0 (None: not braking)
        self._depth_rate: float | None = None   # m/s, low-passed for the depth derivative
        self._rates: tuple | None = None     # rad/s, low-passed body rates (D terms)

    def _pitch_error(self, R: np.ndarray, pitch_cmd: float) -> float:
        """Angle (rad) about body y from the nose to the commanded nose direction.

        The commanded direction lies in the vertical plane of the remembered heading at
        pitch_cmd; expressed in body axes as n, the error is atan2(-n_z, n_x). Near level it is
        pitch_cmd - pitch; unlike that difference it keeps its sign when the nose swings past
        vertical (where the ZYX pitch folds back and the heading flips by 180 degrees).
        """
        psi = self._heading_memory
        cp = math.cos(pitch_cmd)
        n_earth = np.array([cp * math.cos(psi), cp * math.sin(psi), -math.sin(pitch_cmd)])
        n = R.T @ n_earth
        return math.atan2(-n[2], n[0])

    def limit_outputs(self, surge: tuple[float, float] | None = None,
                      pitch: tuple[float, float] | None = None,
                      yaw: tuple[float, float] | None = None) -> None:
        """Narrow the loops' output ranges (N, N m) to what the layout reaches on each DOF
        alone (JetAllocator.pure_capacity), so a saturated loop does not borrow another DOF."""
        for pid, lim in ((self.speed_pid, surge), (self.pitch_pid, pitch),
                         (self.heading_pid, yaw)):
            if lim is None:
                continue
            lo, hi = float(lim[0]), float(lim[1])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= 0.0 <= hi and lo < hi):
                raise ValueError(f'output limits must be finite with lo <= 0 <= hi, got {lim!r}')
            pid.out_min, pid.out_max = max(pid.out_min, lo), min(pid.out_max, hi)

    def reset(self) -> None:
        """Forget the loops' states (integrals, ramps); the speed observer keeps tracking."""
        self._heading_memory = None
        self._brake = None
        self._depth_rate = None
        self._rates = None
        for p in (self.pitch_pid, self.depth_pid, self.heading_pid, self.speed_pid):
            p.reset()
        for r in (self.pitch_ref, self.heading_ref, self.depth_ref, self.speed_ref):
            r.reset()

    @property
    def speed(self) -> float:
        """Signed surge speed through the water (m/s) of the last step (SurgeObserver)."""
        return self.speed_observer.u

    def track_speed(self, measured: float, dt: float) -> float:
        """Advance the speed observer by dt (s) with the noted surge force; for steps in which
        `update` does not run (manoeuvres, stops), so it knows the direction afterwards."""
        return self.speed_observer.update(float(measured), self._X_next, dt)

    def note_surge_force(self, X: float) -> None:
        """The surge force (N) that acts over the next step, if not the commanded tau[0]
        (the allocator's achieved wrench, a manoeuvre's thrust, 0 when stopped)."""
        X = float(X)
        self._X_next = X if math.isfinite(X) else 0.0

    def update(self, setpoint: Setpoint, est: Estimate, dt: float) -> ControlOutput:
        """Wrench for one control step of dt seconds."""
        c = self.config
        dt = time_step(dt)
        u_hat = self.track_speed(est.speed, dt)
        R = est.R
        heading, pitch, horizontal = heading_pitch(R)
        p_rate, q_rate, r_rate = self._filtered_rates(est.omega, dt)
        tau = np.zeros(6)
        errors = {}
        lo, hi = math.cos(c.heading_fade_end), math.cos(c.heading_fade_start)
        if horizontal >= hi or self._heading_memory is None:
            # the last heading that meant something: the vertical plane the nose pitches in
            self._heading_memory = heading
        pitch_cmd = None
        # depth -> pitch (forward flight: depth rate = u sin(pitch), nose down positive)
        if setpoint.depth is not None:
            if self.depth_ref.value is None:
                self.depth_ref.reset(est.depth)
            d_prev = self.depth_ref.value
            d_ref = self.depth_ref.update(setpoint.depth, dt)
            d_ref_rate = (d_ref - d_prev) / dt     # the ramp's rate: damp the tracking error
            e_d = d_ref - est.depth
            errors['depth'] = setpoint.depth - est.depth
            # flying backwards reverses the pitch-to-depth-rate sign
            sign = -1.0 if u_hat < -c.depth_min_speed else 1.0
            pitch_cmd = sign * self.depth_pid.update(
                e_d, dt, error_rate=d_ref_rate - self._filtered_depth_rate(est.depth_rate, dt),
                integrate=abs(u_hat) >= c.depth_min_speed)
            self.pitch_ref.reset(pitch_cmd)
        else:
            self.depth_pid.reset()
            self.depth_ref.reset()
            self._depth_rate = None
            if setpoint.pitch is not None:
                if self.pitch_ref.value is None:
                    self.pitch_ref.reset(pitch)
                pitch_cmd = self.pitch_ref.update(setpoint.pitch, dt)
            else:
                self.pitch_ref.reset()
        # g(q) sits on the left of M nu_dot + ... + g(q) = tau: adding g's moments cancels the
        # CG-below-CB pair at the actual attitude
        if self.restoring is None:
            g_moment = (0.0, 0.0, 0.0)
        elif isinstance(self.restoring, RestoringTerm):
            g_moment = self.restoring.moments(est.q)
        else:
            g_moment = self.restoring(est.q)[3:]
        if pitch_cmd is not None:
            e_p = self._pitch_error(R, pitch_cmd)
            errors['pitch'] = e_p
            # pitch rate = q cos(roll) - r sin(roll) (ZYX); near level roll it is q
            tau[4] = self.pitch_pid.update(e_p, dt, error_rate=-q_rate,
                                           feedforward=float(g_moment[1]))
        else:
            self.pitch_pid.reset()
        # heading: full loop while the nose is well off vertical, then damping only
        weight = min(max((horizontal - lo) / (hi - lo), 0.0), 1.0)
        heading_cmd = None
        if setpoint.heading is not None:
            if self.heading_ref.value is None:
                self.heading_ref.reset(heading if weight > 0 else setpoint.heading)
            heading_cmd = self.heading_ref.update(setpoint.heading, dt)
            e_h = wrap_angle(heading_cmd - heading) if weight > 0 else 0.0
            errors['heading'] = wrap_angle(setpoint.heading - heading) if weight > 0 else 0.0
            # body z moment turns the heading by cos(pitch): scale up, bounded, while it works
            gain = weight / max(horizontal, hi)
            if weight < 1.0:
                self.heading_pid.integral *= weight
            N = self.heading_pid.update(gain * e_h, dt, error_rate=-r_rate,
                                        integrate=weight >= 1.0)
            tau[5] = N
        else:
            self.heading_pid.reset()
            self.heading_ref.reset()
        # speed through the water by common thrust, on the signed speed
        if setpoint.speed is not None and setpoint.speed != 0.0:
            self._brake = None
            if self.speed_ref.value is None:
                u0 = min(max(u_hat, min(setpoint.speed, 0.0)), max(setpoint.speed, 0.0))
                self.speed_ref.reset(u0 * abs(u0))
            q_ref = self.speed_ref.update(setpoint.speed * abs(setpoint.speed), dt)
            u_ref = math.copysign(math.sqrt(abs(q_ref)), q_ref)
            e_u = u_ref - u_hat
            errors['speed'] = setpoint.speed - u_hat
            ff = c.drag_feedforward * u_ref * abs(u_ref)
            tau[0] = self.speed_pid.update(e_u, dt, error_rate=0.0, feedforward=ff)
        else:
            self.speed_pid.reset()
            self.speed_ref.reset()
            if setpoint.speed is not None:
                errors['speed'] = -u_hat
                tau[0] = self._stop(u_hat, dt)
            else:
                self._brake = None
        # roll: hold wings level by damping and the roll angle (only layouts with a K row act)
        if pitch_cmd is not None or heading_cmd is not None:
            roll = math.atan2(R[2, 1], R[2, 2]) if horizontal > lo else 0.0
            tau[3] = -c.roll_kp * roll - c.roll_kd * p_rate + float(g_moment[0])
        self._X_next = float(tau[0])
        return ControlOutput(tau=tau, pitch_command=pitch_cmd, heading_command=heading_cmd,
                             heading_weight=weight, errors=errors)

    def _filtered_rates(self, omega: np.ndarray, dt: float) -> tuple[float, float, float]:
        tau = self.config.rate_tau
        w = [float(c) for c in omega]
        r = self._rates
        if r is None or tau <= 0.0 or not all(map(math.isfinite, r)):
            self._rates = (w[0], w[1], w[2])
        else:
            a = 1.0 - math.exp(-dt / tau)
            self._rates = (r[0] + a * (w[0] - r[0]), r[1] + a * (w[1] - r[1]),
                           r[2] + a * (w[2] - r[2]))
        return self._rates

    def _filtered_depth_rate(self, rate: float, dt: float) -> float:
        tau = self.config.depth_rate_tau
        if self._depth_rate is None or tau <= 0.0:
            self._depth_rate = float(rate)
        else:
            self._depth_rate += (1.0 - math.exp(-dt / tau)) * (float(rate) - self._depth_rate)
        return self._depth_rate

    def _stop(self, u_hat: float, dt: float) -> float:
        """Surge force (N) for speed 0: no demand, except a braking impulse against the
        speed the observer has, at most brake_margin times the momentum m |u| it had when
        the stop began, and only while that speed is above stop_speed."""
        c = self.config
        if self._brake is None:
            self._brake = c.brake_margin * c.surge_mass * abs(u_hat)
        if abs(u_hat) <= c.stop_speed or self._brake <= 0.0:
            self._brake = 0.0          # done: it does not start again until a speed is asked
            return 0.0
        X = -c.brake_kp * u_hat
        X = min(max(X, self.speed_pid.out_min), self.speed_pid.out_max)
        X = math.copysign(min(abs(X), self._brake / dt), X)
        self._brake -= abs(X) * dt
        return X


class RestoringTerm:
    """q -> g(q) (6,), N and N m: the restoring term of the model (model/restoring.py's
    `restoring_force`, submerged: B at the CB), which the pitch and roll loops add to cancel
    the CG-below-CB moment at the actual attitude. `moments(q)` is its moment half in floats,
    the same numbers bit for bit (tested), for the loop's every step."""

    def __init__(self, W: float, B: float, r_G):
        self.W, self.B = W, B
        self.r_G = np.asarray(r_G, dtype=float)
        self._r = tuple(float(c) for c in self.r_G)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        from lancelet_ros.model.restoring import restoring_force
        return restoring_force(q, self.W, self.B, self.r_G)

    def moments(self, q) -> tuple[float, float, float]:
        """g(q)[3:] (K, M, N), N m: -(r_G x f_g + [0, 0, 0] x f_b), numpy's cross term by
        term (signs of zero included)."""
        w, x, y, z = (float(c) for c in q)
        up0, up1, up2 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
        nW, B = -self.W, self.B
        g0, g1, g2 = nW * up0, nW * up1, nW * up2
        b0, b1, b2 = B * up0, B * up1, B * up2
        r0, r1, r2 = self._r
        return (-((r1 * g2 - r2 * g1) + (0.0 * b2 - 0.0 * b1)),
                -((r2 * g0 - r0 * g2) + (0.0 * b0 - 0.0 * b2)),
                -((r0 * g1 - r1 * g0) + (0.0 * b1 - 0.0 * b0)))


def restoring_function(params) -> RestoringTerm:
    """The vehicle's restoring term g(q) for the autopilot's gravity feedforward."""
    from lancelet_ros.model.restoring import weight_and_buoyancy
    W, B = weight_and_buoyancy(params)
    return RestoringTerm(W, B, params.mass.r_G)
