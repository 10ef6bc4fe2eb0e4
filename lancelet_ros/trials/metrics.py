"""Run metrics from a recording's arrays (`recording.recorded_arrays`): the estimator against
the truth, and the control loop's own tracking errors, for `lancelet sim`'s summary.json."""
from __future__ import annotations

import math

import numpy as np

from lancelet_ros.model import quaternion as Q


def attitude_errors(q_true: np.ndarray, q_est: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw errors (rad): wrapped ZYX differences where |pitch| < 60 deg,
    the body-axes error rotation's components near vertical (Euler angles are singular
    there)."""
    e_true, e_est = Q.to_euler(q_true), Q.to_euler(q_est)
    d = (e_est - e_true + np.pi) % (2 * np.pi) - np.pi
    body = Q.to_rotvec(Q.multiply(Q.conjugate(q_true), q_est))
    vertical = np.abs(e_true[:, 1]) >= math.radians(60.0)
    return np.where(vertical[:, None], body, d)


def _rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return round(float(np.sqrt(np.mean(x ** 2))), 6) if x.size else None


def _max_abs(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return round(float(np.max(np.abs(x))), 6) if x.size else None


def estimator_errors(a: dict, settle: float = 2.0) -> dict:
    """Estimate against truth at the same stamps (both carry the truth sample's stamp)."""
    out: dict = {'settle_s': settle}
    idx = {int(n): i for i, n in enumerate(a['truth_ns'])}
    pairs = [(i, idx[int(n)]) for i, n in enumerate(a['att_ns']) if int(n) in idx]
    pairs = [(i, j) for i, j in pairs if a['att_t'][i] >= settle]
    if pairs:
        ie, it = np.array(pairs).T
        e = np.degrees(attitude_errors(a['truth_q'][it], a['att_q'][ie]))
        out.update({'samples': len(pairs), 'rms_roll_deg': _rms(e[:, 0]),
                    'rms_pitch_deg': _rms(e[:, 1]), 'rms_yaw_deg': _rms(e[:, 2]),
                    'max_abs_roll_deg': _max_abs(e[:, 0]),
                    'max_abs_pitch_deg': _max_abs(e[:, 1]),
                    'max_abs_yaw_deg': _max_abs(e[:, 2])})
    pairs = [(i, idx[int(n)]) for i, n in enumerate(a['est_ns'])
             if int(n) in idx and a['est_t'][i] >= settle]
    if pairs:
        ie, it = np.array(pairs).T
        d = a['est_depth'][ie] + a['truth_pos'][it, 2]
        out['rms_depth_m'] = _rms(d)
        out['max_abs_depth_m'] = _max_abs(d)
        widx = {int(n): i for i, n in enumerate(a['water_ns'])}
        wp = [(i, widx[int(a['est_ns'][i])]) for i in ie if int(a['est_ns'][i]) in widx]
        if wp:
            i2, w2 = np.array(wp).T
            out['rms_speed_m_s'] = _rms(a['est_speed'][i2] - a['water_u'][w2])
    return out


def tracking_errors(a: dict, segments: list[dict]) -> dict:
    """RMS and max |error| of each controlled quantity (the loop's own errors, setpoint minus
    estimate, sampled from its /diagnostics), overall and per mission segment; for depth also
    the true depth against the setpoint."""
    from lancelet_ros.sensors.channels import hold
    units = {'depth': ('m', 1.0), 'pitch': ('deg', 180 / math.pi),
             'heading': ('deg', 180 / math.pi), 'speed': ('m/s', 1.0)}
    rows = a['control']
    if not rows:
        return {}

    def table(items):
        res = {}
        for q, (unit, scale) in units.items():
            e = [float(kv[f'error_{q}']) * scale for _, kv in items if f'error_{q}' in kv]
            if e:
                res[q] = {f'rms_{unit}': _rms(np.array(e)),
                          f'max_abs_{unit}': _max_abs(np.array(e)), 'samples': len(e)}
        dep = [(t, float(kv['setpoint_depth'])) for t, kv in items if 'setpoint_depth' in kv]
        if dep and len(a['truth_t']) and 'depth' in res:
            tt = np.array([t for t, _ in dep])
            true_depth = -hold(tt, a['truth_t'], a['truth_pos'][:, 2])
            err = np.array([d for _, d in dep]) - true_depth
            res['depth']['rms_true_m'] = _rms(err)
            res['depth']['max_abs_true_m'] = _max_abs(err)
        return res

    source = 'main_control_node /diagnostics error_* values'
    if len(rows) > 1:
        # the status period as recorded (the run's diagnostics_period)
        source += f', every {float(np.median(np.diff([t for t, _ in rows]))):.3g} s'
    out = {'source': source, 'all': table(rows), 'segments': {}}
    starts = [(s['t'], s['segment']) for s in segments if s['segment']]
    for k, (t_start, name) in enumerate(starts):
        t_end = starts[k + 1][0] if k + 1 < len(starts) else math.inf
        items = [(t, kv) for t, kv in rows if t_start <= t < t_end and kv.get('segment') == name]
        tab = table(items)
        if tab:
            out['segments'][name] = tab
    return out
