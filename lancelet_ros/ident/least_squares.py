"""Equation-error least squares of the vertical-plane derivatives (thesis 4.4).

From measured vertical-plane motion (depth, pitch, pitch rate q, and the pitot speed u when
the log has it), the heave velocity and the accelerations are obtained by numerical
differentiation (Savitzky-Golay fits over `smooth` seconds):

    w = (-depth' + u sin(theta)) / (cos(theta) cos(phi))     (depth' = -(R nu)_z, v = 0)
    q' from the smoothed q; u', w' from the accelerometer where the log has it
    (f = v' + omega x v + g up_body), else by differentiating u and w

Everything the model already knows (rigid body, added mass, restoring, thrust through the
lag and curves, its own damping) is moved to the other side by the model itself: the force
the model misses is r = M (nu'_measured - nu'_model(x, u)), with M = M_RB + M_A. Its heave
(Z) and pitch (M) rows are regressed on the basis functions of the terms (linear w, q;
quadratic w|w|, q|q|; speed |u| w, |u| q, when the trials move forward), so a term's
identified value is the model's current value plus its regression coefficient, which is the
value a `coefficients:` override sets (lancelet_ros.model.overrides). Standard errors are
those of ordinary least squares, sigma^2 (X^T X)^-1 with sigma^2 the residual variance.

The regressors (w from the depth rate above all) are measured, not known: their noise
biases the estimates toward zero (errors in variables), by more than the standard errors
say, unless the smoothing window spans the noise but not the motion (`smooth`, about the
shortest period of the manoeuvre). Output error (the default method) has no such bias.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.ident.parameters import get_value, set_values
from lancelet_ros.ident.replay import Trial, prepare_trial, thruster_levels
from lancelet_ros.ident.savgol import savgol_filter
from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import VehicleParams, vehicle_from_dict

HEAVE_TERMS = ('Z_w', 'Z_q', 'Z_ww', 'Z_qq', 'Z_uw', 'Z_uq')
PITCH_TERMS = ('M_w', 'M_q', 'M_ww', 'M_qq', 'M_uw', 'M_uq')
DEFAULT_SMOOTH = 0.8          # s, Savitzky-Golay window (about the motion's shortest period)


class RegressionError(InputError):
    """A regression the trials cannot support (names the trial or the term, and why)."""


@dataclass
class Regression:
    """One equation's least squares: term names, estimates (current + correction), errors."""
    equation: str                     # 'heave' or 'pitch'
    names: list[str]
    current: np.ndarray               # the model's values before
    estimate: np.ndarray
    stderr: np.ndarray
    correlation: np.ndarray
    nrms: float                       # residual RMS / RMS of the regressed force
    n_samples: int
    dropped: list[str] = field(default_factory=list)   # terms the motion does not excite


def vertical_plane_signals(trial: Trial, params: VehicleParams, smooth: float = DEFAULT_SMOOTH
                           ) -> dict[str, np.ndarray]:
    """Smoothed states and accelerations of a trial's vertical-plane motion (see module)."""
    need = [c for c in ('depth', 'pitch', 'q') if c not in trial.y]
    if need:
        raise RegressionError(f'{trial.name}: the vertical-plane regression needs the '
                              f'{", ".join(need)} channel(s)')
    dt = trial.dt
    n = len(trial.t)
    win = max(5, round(smooth / dt) | 1)
    if win >= n:
        raise RegressionError(f'{trial.name}: {n} samples, shorter than the {smooth} s '
                              'smoothing window')

    def sg(y, d=0):
        return savgol_filter(np.asarray(y, float), win, 3, deriv=d, delta=dt)
    from lancelet_ros.ident.observe import Observer, pitot_speed_from_reading
    obs = Observer.from_params(params)
    theta = sg(trial.y['pitch'])
    phi = sg(trial.y['roll']) if 'roll' in trial.y else np.zeros(n)
    q_true = (trial.y['q'] - obs.gyro_bias[1]) / (1.0 + obs.gyro_scale)   # the gyro's error
    q = sg(q_true)
    q_dot = sg(q_true, 1)
    # the pitot's reading is its speed through the rectified pressure noise (the observer's)
    u = (pitot_speed_from_reading(sg(trial.y['u']), obs.rho, obs.pitot_noise)
         if 'u' in trial.y else np.zeros(n))
    depth_dot = sg(trial.y['depth'], 1)
    c = np.cos(theta) * np.cos(phi)
    w = (-depth_dot + u * np.sin(theta)) / np.where(np.abs(c) > 0.2, c, np.nan)
    if 'ax' in trial.y and 'az' in trial.y:
        # the accelerometer reads the accelerations without a second differentiation:
        # f = v' + omega x v + g up_body (sensors.imu.specific_force), in the plane v = p = r = 0
        fx = (sg(trial.y['ax']) - obs.accel_bias[0]) / (1.0 + obs.accel_scale)
        fz = (sg(trial.y['az']) - obs.accel_bias[2]) / (1.0 + obs.accel_scale)
        rx, _ry, rz = obs.r_imu          # an IMU off the CB: alpha x r + omega x (omega x r)
        fx = fx - (q_dot * rz - q * q * rx)
        fz = fz - (-q_dot * rx - q * q * rz)
        g = params.fluid.gravity
        u_dot = fx - q * w + g * np.sin(theta)          # up_body = (-sin th, ., cos th cos ph)
        w_dot = fz + q * u - g * np.cos(theta) * np.cos(phi)
    else:
        w_dot = np.gradient(w, dt)
        u_dot = np.gradient(u, dt)
    yaw = trial.y['yaw'] if 'yaw' in trial.y else np.zeros(n)
    return {'t': trial.t, 'depth': sg(trial.y['depth']), 'theta': theta, 'phi': phi,
            'yaw': np.unwrap(yaw), 'u': u, 'w': w, 'q': q, 'u_dot': u_dot, 'w_dot': w_dot,
            'q_dot': q_dot, 'edge': np.arange(n) < win // 2 + 1}


def _missing_force(trial: Trial, params: VehicleParams, sig: dict) -> np.ndarray:
    """r = M (nu'_measured - nu'_model) (N, 6), N and N m."""
    from lancelet_ros.model.vehicle import Vehicle
    v = Vehicle(params)
    taus = np.array([t.time_constant for t in params.thrusters])
    levels = thruster_levels(trial.U, taus, trial.dt, 1)
    n = len(trial.t)
    r = np.full((n, 6), np.nan)
    quat = Q.from_euler(sig['phi'], sig['theta'], sig['yaw'])
    for k in range(n):
        if not np.isfinite(sig['w'][k]):
            continue
        x = np.zeros(v.n_state)
        x[2] = -sig['depth'][k]
        x[3:7] = quat[k]
        x[7], x[9], x[11] = sig['u'][k], sig['w'][k], sig['q'][k]
        x[13:] = levels[k]
        nu_dot_model, _T = v.accelerations(x, trial.U[k])
        meas = np.array([sig['u_dot'][k], 0.0, sig['w_dot'][k], 0.0, sig['q_dot'][k], 0.0])
        # the plane's own rows only: sway, roll and yaw are not measured here
        d = meas - nu_dot_model
        d[[1, 3, 5]] = 0.0
        r[k] = v.M @ d
    return r


def regress_vertical_plane(doc: dict, logs: Sequence, source: str = '<dict>',
                           smooth: float = DEFAULT_SMOOTH, terms: Sequence[str] | None = None
                           ) -> list[Regression]:
    """Heave and pitch regressions over all `logs` (TrialLog or Trial) jointly."""
    from lancelet_ros.model.terms import DAMPING, basis
    params = vehicle_from_dict(doc, source)
    trials = [lg if isinstance(lg, Trial) else prepare_trial(lg, list(params.actuators))
              for lg in logs]
    if not trials:
        raise RegressionError('no trials to regress on')
    rows = {name: (i, j, kind) for name, i, j, kind in DAMPING}
    chosen = list(terms) if terms is not None else list(HEAVE_TERMS + PITCH_TERMS)
    bad = [t for t in chosen if t not in rows]
    if bad:
        raise RegressionError(f'unknown term(s) {", ".join(bad)}')
    R, PHI = [], {t: [] for t in chosen}
    for tr in trials:
        sig = vertical_plane_signals(tr, params, smooth)
        r = _missing_force(tr, params, sig)
        ok = np.all(np.isfinite(r), axis=1) & ~sig['edge'] & ~sig['edge'][::-1]
        nu = {0: sig['u'], 2: sig['w'], 4: sig['q']}
        R.append(r[ok])
        for t in chosen:
            _i, j, kind = rows[t]
            PHI[t].append(basis(kind, sig['u'][ok], nu[j][ok]) if j in nu else
                          np.zeros(ok.sum()))
    R = np.concatenate(R)
    out = []
    for eq, row, names in (('heave', 2, HEAVE_TERMS), ('pitch', 4, PITCH_TERMS)):
        names = [t for t in names if t in chosen]
        if not names:
            continue
        X = np.column_stack([np.concatenate(PHI[t]) for t in names])
        y = R[:, row]
        # a term the motion does not excite (e.g. |u| w with no forward speed) is left out
        scale = np.sqrt(np.mean(X * X, axis=0))
        keep = scale > 1e-6 * max(float(np.max(scale)), 1e-300)
        dropped = [t for t, k in zip(names, keep) if not k]
        names = [t for t, k in zip(names, keep) if k]
        X = X[:, keep]
        if len(y) <= len(names) + 2:
            raise RegressionError(f'{eq}: {len(y)} usable samples for {len(names)} terms')
        Xs = X / scale[keep]
        coef_s, *_ = np.linalg.lstsq(Xs, y, rcond=None)
        res = y - Xs @ coef_s
        dof = len(y) - len(names)
        s2 = float(res @ res) / dof
        cov_s = s2 * np.linalg.inv(Xs.T @ Xs)
        coef = coef_s / scale[keep]
        cov = cov_s / np.outer(scale[keep], scale[keep])
        se = np.sqrt(np.diag(cov))
        current = np.array([get_value(doc, f'coefficients.{t}', source) for t in names])
        corr = cov / np.outer(se, se)
        den = math.sqrt(float(np.mean(y * y)))
        out.append(Regression(equation=eq, names=names, current=current,
                              estimate=current + coef, stderr=se, correlation=corr,
                              nrms=math.sqrt(float(np.mean(res * res))) / den if den else
                              math.inf, n_samples=len(y), dropped=dropped))
    return out


def identified_document(doc: dict, regressions: Sequence[Regression], source: str = '<dict>'
                        ) -> tuple[dict, dict[str, float]]:
    """(the document with the regressed terms in `coefficients:`, {path: value})."""
    from lancelet_ros.model.params import VehicleFileError
    values = {f'coefficients.{n}': float(v) for r in regressions
              for n, v in zip(r.names, r.estimate)}
    out = set_values(doc, values, source)
    try:
        vehicle_from_dict(out, source)
    except VehicleFileError as e:
        se = {f'coefficients.{n}': s for r in regressions for n, s in zip(r.names, r.stderr)}
        bad = [n for n in values if f'`{n}`' in str(e)]
        why = '; '.join(f'{n} = {values[n]:.4g} +- {se[n]:.2g}' for n in bad)
        raise RegressionError(f'the regression gives {why or "values"} that a vehicle file '
                              f'cannot hold ({e}); leave the term out or give trials that '
                              'excite it better') from None
    return out, values

