"""Sensor effects by the consistency of channels that measure the same thing (step 3 of the
diagnosis, its sensor half).

A sensor effect makes channels disagree with each other; a plant effect moves them together
(DESIGN.md 7). Three checks, each a relation that holds whatever the vehicle does:

    depth   against the static pressure it is made from: depth = (p - p_atm) / (rho g) for a
            trial CSV's `p_static` (Pa), or depth = a press + b for a raw pressure column
            whose a and b come from the reference trials (`PressureRelation.fit`)
    roll, pitch   against the tilt of the accelerometer's gravity at quiet moments (specific
            force within 3% of g and rates under 0.1 rad/s): roll = atan2(ay, az),
            pitch = atan2(-ax, hypot(ay, az)) (ZYX angles, FLU body, z up)
    pitch, roll, yaw  against the gyro: the angle's rate (a local linear fit) and the Euler
            rates the body rates make (ZYX kinematics at the logged roll and pitch) agree at
            the lag of a late channel, up to the gyro's constant bias. Rates, not the
            integrated gyro: the integral drifts with the bias and its error grows with
            time, which a latency fit then trades against

The relation's residual is fitted with the candidate effect (bias, gain or latency of the
channel) on the training part and scored on the held-out part, as the plant effects are.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lancelet_ros.gap.effects import Effect
from lancelet_ros.ident.savgol import savgol_filter

QUIET_FORCE = 0.03          # |f| within this fraction of g
QUIET_RATE = 0.1            # rad/s
MAX_LATENCY = 1.0           # s searched
SURGE_WINDOW = 1.0          # s, the pitot speed's slope taken off the accelerometer's x


TARE_SAMPLES = 3            # samples at a trial's start whose median is its pressure tare


def tare(press: np.ndarray) -> float:
    """A raw pressure column's value at the trial's start (where the logger tares depth)."""
    p = np.asarray(press, float)
    p = p[np.isfinite(p)][:TARE_SAMPLES]
    return float(np.median(p)) if len(p) else 0.0


@dataclass(frozen=True)
class PressureRelation:
    """depth = a (press - press_0) + b between a trial's depth channel and a raw pressure
    column, press_0 the column at the trial's start (a logger that tares its depth at the
    start of each trial; the raw column drifts from trial to trial with the air pressure)."""
    column: str
    a: float
    b: float

    @classmethod
    def fit(cls, logs, column: str) -> PressureRelation:
        """Least squares over reference trials (which have no sensor fault)."""
        P = np.concatenate([np.asarray(log[column], float) - tare(log[column])
                            for log in logs])
        D = np.concatenate([np.asarray(log['depth'], float) for log in logs])
        ok = np.isfinite(P) & np.isfinite(D)
        a, b = np.polyfit(P[ok], D[ok], 1)
        return cls(column, float(a), float(b))

    def depth(self, press: np.ndarray) -> np.ndarray:
        press = np.asarray(press, float)
        return self.a * (press - tare(press)) + self.b


def depth_reference(log, params, relation: PressureRelation | None) -> np.ndarray | None:
    """The depth of the CB (m) that another channel implies, or None where the log has no
    such channel: a raw pressure column through `relation`, or `p_static` through the static
    port's model (its bias and scale error as the vehicle file gives them, the port's height
    above the CB from the logged attitude)."""
    if relation is not None and relation.column in log:
        return relation.depth(log[relation.column])
    if 'p_static' not in log:
        return None
    from lancelet_ros.ident.observe import Observer
    obs = Observer.from_params(params)
    rg = params.fluid.density * params.fluid.gravity
    p = (np.asarray(log['p_static'], float) - obs.static_bias) / (1.0 + obs.static_scale)
    d_port = (p - params.environment.atmospheric_pressure) / rg
    if all(c in log for c in ('roll', 'pitch')):
        phi, th = np.asarray(log['roll'], float), np.asarray(log['pitch'], float)
        rx, ry, rz = obs.r_static
        d_port = d_port + (-np.sin(th) * rx + np.sin(phi) * np.cos(th) * ry
                           + np.cos(phi) * np.cos(th) * rz)
    return d_port


def tilt_reference(log, params) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{'roll': (mask, angle), 'pitch': (mask, angle)} of the accelerometer's tilt at the
    quiet samples (mask; the accelerometer's file bias and scale error removed), or {}
    without accelerometer channels."""
    if not all(c in log for c in ('ax', 'ay', 'az')):
        return {}
    from lancelet_ros.ident.observe import Observer
    obs = Observer.from_params(params)
    f = np.column_stack([np.asarray(log[c], float) for c in ('ax', 'ay', 'az')])
    f = (f - obs.accel_bias) / (1.0 + obs.accel_scale)
    ax, ay, az = f.T
    if 'u' in log and 't' in log:
        # the surge acceleration the pitot sees is not gravity: its slope over SURGE_WINDOW
        # (over 7 samples the pitot's noise, 0.1 m/s at low speed, made it 1 m/s^2 of
        # noise, 0.1 rad of pitch, far more than what it removed)
        dt = float(np.median(np.diff(np.asarray(log['t'], float))))
        n = min(2 * round(SURGE_WINDOW / dt / 2) + 1, len(f) - (1 - len(f) % 2))
        if n >= 5:
            ax = ax - savgol_filter(np.asarray(log['u'], float), n, 1, deriv=1, delta=dt)
    norm = np.sqrt(ax * ax + ay * ay + az * az)
    quiet = np.abs(norm / params.fluid.gravity - 1.0) < QUIET_FORCE
    for c in ('p', 'q', 'r'):
        if c in log:
            quiet &= np.abs(np.asarray(log[c], float)) < QUIET_RATE
    return {'roll': (quiet, np.arctan2(ay, az)),
            'pitch': (quiet, np.arctan2(-ax, np.hypot(ay, az)))}


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _score(n_eff: float, after: float, before: float, k: int) -> float:
    if before <= 0:
        return 0.0
    return n_eff * math.log(max(after, 1e-300) / before) + k * math.log(max(n_eff, 2.0))


def _n_eff(r: np.ndarray) -> float:
    """Samples over the residual's correlation length (1/e of its autocorrelation)."""
    r = r[np.isfinite(r)]
    if len(r) < 4:
        return 1.0
    r = r - r.mean()
    den = float(r @ r)
    if den <= 0:
        return float(len(r))
    for k in range(1, len(r) // 2):
        if float(r[:-k] @ r[k:]) / den < math.exp(-1.0):
            return len(r) / k
    return 2.0


def _candidate(effect: Effect, before: np.ndarray, after: np.ndarray, held: np.ndarray,
               scale: float, k: int = 1) -> dict:
    b = float(np.sqrt(np.nanmean(before[held] ** 2))) / scale
    a = float(np.sqrt(np.nanmean(after[held] ** 2))) / scale
    return {'effects': [effect], 'gap_before': b, 'gap_after': a,
            'shrink': 1.0 - a / b if b > 0 else 0.0,
            'score': _score(_n_eff(before[held]), a * a, b * b, k), 'k': k,
            'check': 'consistency'}


def _fit_linear(c: str, measured: np.ndarray, reference: np.ndarray, train: np.ndarray,
                held: np.ndarray, scale: float, wrapped: bool = False) -> list[dict]:
    """Bias and gain candidates of channel c against a reference of the same quantity."""
    r0 = measured - reference
    if wrapped:
        r0 = _wrap(r0)
    ok = train & np.isfinite(r0)
    out = []
    if ok.sum() < 3:
        return out
    bias = float(np.mean(r0[ok]))
    out.append(_candidate(Effect('sensor_bias', c, {'bias': bias}), r0, r0 - bias, held, scale))
    if not wrapped:
        ref = reference[ok]
        den = float(ref @ ref)
        if den > 0:
            gain = float(measured[ok] @ ref) / den
            if -100.0 <= gain <= 100.0 and gain != 0.0:
                out.append(_candidate(Effect('sensor_gain', c, {'gain': gain}), r0,
                                      measured - gain * reference, held, scale))
    return out


def _latency(c: str, t: np.ndarray, measured: np.ndarray, reference: np.ndarray,
             train: np.ndarray, held: np.ndarray, scale: float,
             offset: bool = False) -> dict | None:
    """The delay of channel c behind its reference that fits the training part best;
    offset: a constant difference (a rate's bias) is fitted on the training part with it,
    and taken off before as after (the latency is scored, not the bias)."""
    if len(t) < 10:
        return None
    dt = float(np.median(np.diff(t)))

    def residual(lag: float) -> np.ndarray:
        r = measured - (np.interp(t - lag, t, reference) if lag > 0 else reference)
        if offset:
            r = r - np.nanmean(r[train])
        return r

    best, best_lag = math.inf, 0.0
    for lag in np.arange(dt, MAX_LATENCY + 1e-9, dt):
        cost = float(np.nanmean(residual(lag)[train] ** 2))
        if cost < best:
            best, best_lag = cost, float(lag)
    if not math.isfinite(best):
        return None
    return _candidate(Effect('sensor_latency', c, {'latency': best_lag}), residual(0.0),
                      residual(best_lag), held, scale)


def sensor_candidates(log, params, t: np.ndarray, train: np.ndarray, held: np.ndarray,
                      scale: dict[str, float], relation: PressureRelation | None = None,
                      floor: dict[str, float] | None = None,
                      limits: dict[str, float] | None = None) -> list[dict]:
    """Every sensor candidate a consistency check can fit on this log (ranked later). Each
    is marked `visible` when its size is beyond what a healthy sensor shows: a bias above
    the channel's `floor`, a gain that moves the channel's range by more than the floor, a
    latency of two samples or more, and beyond its `limits` entry ('sensor_bias:depth': the
    size healthy sensors reach on the reference trials) where there is one."""
    out = _candidates(log, params, t, train, held, scale, relation)
    floor = floor or {}
    limits = limits or {}
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    for r in out:
        e = r['effects'][0]
        f = floor.get(e.target, 0.0)
        v = next(iter(e.params.values()))
        if e.effect == 'sensor_bias':
            r['visible'] = abs(v) > f
        elif e.effect == 'sensor_gain':
            r['visible'] = abs(v - 1.0) * scale.get(e.target, 0.0) > f
        else:
            r['visible'] = v >= 2.0 * dt
        neutral = 1.0 if e.effect == 'sensor_gain' else 0.0
        limit = limits.get(f'{e.effect}:{e.target}')
        if limit is not None and abs(v - neutral) <= limit:
            r['visible'] = False
    return out


def _candidates(log, params, t, train, held, scale, relation) -> list[dict]:
    out = []
    if 'depth' in log:
        ref = depth_reference(log, params, relation)
        if ref is not None:
            d = np.asarray(log['depth'], float)
            s = scale.get('depth', 0.02)
            out += _fit_linear('depth', d, ref, train, held, s)
            lat = _latency('depth', t, d, ref, train, held, s)
            if lat is not None:
                out.append(lat)
    for c, (quiet, angle) in tilt_reference(log, params).items():
        if c not in log or quiet.sum() < 10:
            continue
        m = np.asarray(log[c], float)
        out += [r for r in _fit_linear(c, m, angle, train & quiet, held & quiet,
                                       scale.get(c, 0.0175), wrapped=True)]
    for c, (measured, reference) in euler_rates(log, t).items():
        # an angle's rate is scaled as its body rate is (floored as the diagnosis floors it)
        s = max(scale.get(RATE_OF[c], 0.0), RATE_FLOOR)
        lat = _latency(c, t, measured, reference, train, held, s, offset=True)
        if lat is not None:
            out.append(lat)
    return out


RATE_OF = {'roll': 'p', 'pitch': 'q', 'yaw': 'r'}
RATE_FLOOR = 0.0087         # rad/s


def euler_rates(log, t: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{angle: (its measured rate, the rate the gyro's body rates make)} for the angles a
    log has with all three rates, roll and pitch (ZYX: phi' = p + (q s_phi + r c_phi)
    tan theta, theta' = q c_phi - r s_phi, psi' = (q s_phi + r c_phi) / c_theta)."""
    if len(t) < 10 or not all(c in log for c in ('p', 'q', 'r', 'roll', 'pitch')):
        return {}
    dt = float(np.median(np.diff(t)))
    p, q, r = (np.asarray(log[c], float) for c in ('p', 'q', 'r'))
    phi, th = np.asarray(log['roll'], float), np.asarray(log['pitch'], float)
    sp, cp = np.sin(phi), np.cos(phi)
    ct = np.maximum(np.cos(th), 0.1)
    gyro = {'roll': p + (q * sp + r * cp) * np.tan(th), 'pitch': q * cp - r * sp,
            'yaw': (q * sp + r * cp) / ct}
    window = max(5, 2 * round(0.05 / dt) + 1)
    out = {}
    for c, ref in gyro.items():
        if c in log:
            angle = np.unwrap(np.asarray(log[c], float))
            out[c] = (savgol_filter(angle, window, 1, deriv=1, delta=dt), ref)
    return out
