"""Run the whole node stack on a mission: trial.mcap, trial.csv, summary.json, plots.png.

    lancelet sim [--vehicle FILE] [--mission NAME] [--duration S] [--realtime] [--seed N] --out DIR

The five nodes (plant, sensor board, estimator, main control, motor driver; CAN over a private
python-can virtual bus) and the MCAP recorder run in one process (`nodes/stack.py`), on sim time
as fast as the CPU allows, or on the wall clock with --realtime. The run ends when the mission
is done or aborted (plus 1 s), when a failsafe has held the vehicle surfaced for 3 s, after
--duration, or on SIGINT/SIGTERM: the MCAP file then keeps everything up to the signal and the
other files are written from what was recorded.

Outputs in DIR:
  trial.mcap    every topic (ROS 2 MCAP: ros2 bag, Foxglove, mcap_ros2, rosbags)
  trial.csv     the trial CSV (trials/trial_csv.py) on the control-period grid: t (s from the
                start), cmd_<jet> (motor/duty), and the measured channels built from the
                recorded sensor topics only: depth (static port), roll/pitch/yaw (estimator
                imu/data), p/q/r and ax/ay/az (imu/data_raw), u (pitot), mx/my/mz, p_static,
                p_pitot, voltage (motor board status on /diagnostics)
  truth.csv     the true state on the same grid (truth/odom, truth/jets)
  summary.json  mission result and segments, real-time factor, tracking errors, estimator
                errors against truth, CAN frame counts and errors, messages per topic
  plots.png     depth, attitude, speed, jet thrust and duty: truth against estimate
"""
from __future__ import annotations

import json
import math
import os
import signal
import sys
import time

import numpy as np

CONTROL_DIAG_PERIOD = 0.1     # s: main_control_node's /diagnostics in a sim (tracking errors)
DONE_TAIL = 1.0               # s recorded after the mission ends
SURFACED_HOLD = 3.0           # s surfaced under a failsafe before the run ends
PROGRESS_EVERY = 2.0          # s of wall time between progress lines


def add_arguments(parser) -> None:
    parser.add_argument('--vehicle', default='lancelet_4jet',
                        help='vehicle file: a name in config/vehicles or a path '
                             '(default lancelet_4jet)')
    parser.add_argument('--mission', default='default',
                        help='mission: a name in config/missions or a path (default default)')
    parser.add_argument('--duration', type=float, default=None,
                        help="longest run in s (default: the mission's length)")
    parser.add_argument('--realtime', action='store_true',
                        help='run on the wall clock instead of sim time as fast as possible')
    parser.add_argument('--seed', type=int, default=0, help='sensor noise seed (default 0)')
    parser.add_argument('--out', required=True, metavar='DIR', help='output folder')
    parser.add_argument('--domain-id', type=int, default=None, metavar='N',
                        help='ROS domain of the run (default: ROS_DOMAIN_ID); two runs at once '
                             'on one machine need different domains, or their topics mix')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')


# ---- the mission's length -------------------------------------------------------------------

def mission_length(mission, params) -> float:
    """Upper bound of a mission's duration (s): each segment's duration, timeout or manoeuvre
    length, whichever ends it first at the latest."""
    from lancelet_ros.control.maneuvers import make_maneuver
    total = 0.0
    for s in mission.segments:
        ends = []
        if s.duration is not None:
            ends.append(s.duration)
        if s.until:
            ends.append(s.timeout)
        if s.kind == 'maneuver' and not s.until:
            ends.append(make_maneuver(s.maneuver, params, s.maneuver_duration).duration)
        total += min(ends) if ends else 0.0
    return total


# ---- running --------------------------------------------------------------------------------

class _Watch:
    """Per-tick bookkeeping: segment transitions, mission end, progress lines (cheap)."""

    def __init__(self, graph, stack, t0_ns: int, duration: float, quiet: bool):
        self.graph, self.stack, self.t0_ns = graph, stack, t0_ns
        self.duration, self.quiet = duration, quiet
        self.segments: list[dict] = []
        self.failsafe: dict | None = None
        self.end: dict | None = None
        self._surfaced_since: float | None = None
        self._wall0 = self._wall_last = time.perf_counter()
        self._last_key = None
        self.t = 0.0

    def __call__(self, t_ns: int) -> None:
        t = (t_ns - self.t0_ns) * 1e-9
        self.t = t
        st = self.stack.main_control.control_status
        if st is not None:
            key = (st.mode, st.segment)
            if key != self._last_key:
                self._last_key = key
                self.segments.append({'t': round(t, 4), 'mode': st.mode,
                                      'segment': st.segment or None})
            if st.failsafe.tripped and self.failsafe is None:
                self.failsafe = {'t': round(t, 4), 'code': st.failsafe.code,
                                 'reason': st.failsafe.reason}
            if self.end is None and st.mode in ('done', 'aborted'):
                self.end = {'t': t, 'result': st.mode, 'note': st.message}
            if st.recovery == 'surfaced':
                if self._surfaced_since is None:
                    self._surfaced_since = t
                if self.end is None and t - self._surfaced_since >= SURFACED_HOLD:
                    self.end = {'t': t, 'result': 'failsafe', 'note': st.message}
            else:
                self._surfaced_since = None
            if self.end is not None and t - self.end['t'] >= DONE_TAIL:
                self.graph.stop('mission ' + self.end['result'])
        wall = time.perf_counter()
        if not self.quiet and wall - self._wall_last >= PROGRESS_EVERY:
            self._wall_last = wall
            self.progress(t, wall)

    def progress(self, t: float, wall: float) -> None:
        st = self.stack.main_control.control_status
        est = self.stack.main_control.estimate
        rtf = t / (wall - self._wall0) if wall > self._wall0 else float('nan')
        what = f'{st.mode} {st.segment}'.strip() if st is not None else 'waiting'
        depth = f'  depth {est.depth:5.2f} m' if est is not None else ''
        late = ''
        if not self.graph.sim_time:
            timing = self.graph.timing_summary()
            if timing['late_ticks']:
                late = (f'  LATE {timing["late_ticks"]} ticks ({timing["overruns"]} skipped, '
                        f'worst {timing["worst_lateness_ms"]:.0f} ms)')
        print(f'sim {t:7.1f} / {self.duration:.0f} s  RTF {rtf:5.1f}  {what}{depth}{late}',
              file=sys.stderr, flush=True)


def _check_inputs(args):
    from lancelet_ros.control.mission import load_mission
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.paths import vehicle_path

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f'--duration must be a positive number of seconds, got {args.duration}')
    if args.seed < 0:
        raise ValueError(f'--seed must be >= 0, got {args.seed}')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise ValueError(f'--domain-id must be in [0, 232], got {args.domain_id}')
    try:
        vpath = vehicle_path(args.vehicle)
        params = load_vehicle(vpath)
    except (OSError, ValueError) as e:
        raise ValueError(f'--vehicle {args.vehicle}: {e}') from None
    try:
        mission = load_mission(args.mission, params=params)
    except (OSError, ValueError) as e:
        raise ValueError(f'--mission {args.mission}: {e}') from None
    return vpath, params, mission


def run(args) -> int:
    # SIGTERM outside Graph.run (set-up, read-back) must still end in closed files
    def _terminate(*_):
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, _terminate) if _is_main_thread() else None
    try:
        return _run(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _is_main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _run(args) -> int:
    vpath, params, mission = _check_inputs(args)
    from lancelet_ros.nodes.graph import Graph, GraphRunError
    from lancelet_ros.nodes.stack import build_stack

    out = args.out
    os.makedirs(out, exist_ok=True)
    mcap_path = os.path.join(out, 'trial.mcap')
    length = mission_length(mission, params)
    duration = args.duration if args.duration is not None else length + 2.0 * DONE_TAIL
    graph = Graph(sim_time=not args.realtime, fast_clock=True, domain_id=args.domain_id)
    stack = None
    stopped = None      # what ended the run when Graph.run did not return its stats
    error = None
    try:
        stack = build_stack(graph, vehicle=vpath, mission=mission.source, seed=args.seed,
                            record=mcap_path, overrides={'main_control_node': {
                                'diagnostics_period': CONTROL_DIAG_PERIOD}})
        t0_ns = stack.plant.now_ns
        watch = _Watch(graph, stack, t0_ns, duration, args.quiet)
        if not args.quiet:
            print(f'lancelet sim: {params.name}, mission {mission.name} (up to {length:.0f} s), '
                  f'{"wall clock" if args.realtime else "sim time"}, seed {args.seed} -> {out}',
                  file=sys.stderr, flush=True)
        try:
            stats = graph.run(duration, on_tick=watch)
        except KeyboardInterrupt:
            stopped, stats = 'SIGINT', None
        except GraphRunError as e:
            # the recording up to the error is still turned into the run's files
            stopped, stats, error = 'error', e.stats, str(e)
            print(f'lancelet sim: the run stopped on an error: {e}', file=sys.stderr,
                  flush=True)
        if not args.quiet:
            watch.progress(watch.t, time.perf_counter())
        can_stats = _can_stats(stack)
        stack.close()                      # the MCAP file is complete from here on
    finally:
        if stack is not None:
            stack.close()
        graph.shutdown()
    summary = write_outputs(out, mcap_path, params, mission, args, stats, watch, can_stats,
                            t0_ns, stopped, error)
    if not args.quiet:
        m = summary['mission']
        print(f'lancelet sim: mission {m["result"]} at {summary["sim_s"]:.1f} s, RTF '
              f'{summary["rtf"]:.1f}, stopped by {summary["stopped_by"]}; files in {out}',
              file=sys.stderr, flush=True)
    return 1 if error else 0


def _can_stats(stack) -> dict:
    from lancelet_ros.canbus.protocol import FRAME_ERROR_KINDS
    d = dict(stack.motor_driver.driver.stats)
    b = dict(stack.plant.board.stats)
    for s in (d, b):
        s['rx_malformed'] = sum(s.get(f'rx_{k}', 0) for k in FRAME_ERROR_KINDS)
    return {'motor_driver': d, 'motor_board': b}


# ---- outputs --------------------------------------------------------------------------------

_TOPICS = ('truth/odom', 'truth/jets', 'truth/water_velocity', 'imu/data_raw', 'imu/mag',
           'pressure/static', 'pressure/pitot', 'imu/data', 'estimate/odom', 'motor/duty',
           '/diagnostics')


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _vec(v) -> list[float]:
    return [v.x, v.y, v.z]


def _quat(o) -> list[float]:
    return [o.w, o.x, o.y, o.z]


def recorded_arrays(mcap_path: str, t0_ns: int, jets: list[str]) -> dict:
    """The recorded topics as arrays; times in s from t0_ns (header stamps, log time for
    motor/duty, which has no header)."""
    from lancelet_ros.nodes.estimator_node import decode_estimate
    from lancelet_ros.nodes.stack import read_recording

    rec = read_recording(mcap_path, _TOPICS)

    def ts(items, key=_stamp):
        return np.array([(key(m) - t0_ns) * 1e-9 for _, m in items])

    a: dict = {}
    odom = rec['/truth/odom']
    a['truth_ns'] = np.array([_stamp(m) for _, m in odom], dtype=np.int64)
    a['truth_t'] = ts(odom)
    a['truth_pos'] = np.array([_vec(m.pose.pose.position) for _, m in odom]).reshape(-1, 3)
    a['truth_q'] = np.array([_quat(m.pose.pose.orientation) for _, m in odom]).reshape(-1, 4)
    a['truth_nu'] = np.array([_vec(m.twist.twist.linear) + _vec(m.twist.twist.angular)
                              for _, m in odom]).reshape(-1, 6)
    water = rec['/truth/water_velocity']
    a['water_ns'] = np.array([_stamp(m) for _, m in water], dtype=np.int64)
    a['water_u'] = np.array([m.twist.linear.x for _, m in water])
    jets_msgs = rec['/truth/jets']
    a['jets_t'] = ts(jets_msgs)
    a['jets_thrust'] = np.array([list(m.effort) for _, m in jets_msgs]).reshape(-1, len(jets))
    raw = rec['/imu/data_raw']
    a['imu_t'] = ts(raw)
    a['gyro'] = np.array([_vec(m.angular_velocity) for _, m in raw]).reshape(-1, 3)
    a['accel'] = np.array([_vec(m.linear_acceleration) for _, m in raw]).reshape(-1, 3)
    mag = rec['/imu/mag']
    a['mag_t'] = ts(mag)
    a['mag'] = np.array([_vec(m.magnetic_field) for _, m in mag]).reshape(-1, 3)
    for name in ('static', 'pitot'):
        items = rec[f'/pressure/{name}']
        a[f'{name}_t'] = ts(items)
        a[name] = np.array([m.fluid_pressure for _, m in items])
    imu = rec['/imu/data']
    a['att_ns'] = np.array([_stamp(m) for _, m in imu], dtype=np.int64)
    a['att_t'] = ts(imu)
    a['att_q'] = np.array([_quat(m.orientation) for _, m in imu]).reshape(-1, 4)
    est = [decode_estimate(m) for _, m in rec['/estimate/odom']]
    a['est_ns'] = np.array([_stamp(m) for _, m in rec['/estimate/odom']], dtype=np.int64)
    a['est_t'] = (a['est_ns'] - t0_ns) * 1e-9
    for k in ('depth', 'depth_rate', 'speed'):
        a[f'est_{k}'] = np.array([e[k] for e in est])
    duty = rec['/motor/duty']
    a['duty_t'] = np.array([(lt - t0_ns) * 1e-9 for lt, _ in duty])
    a['duty'] = np.array([list(m.data) for _, m in duty]).reshape(-1, len(jets))
    # main control's status (segment, setpoints, errors) and the board's supply voltage
    ctrl, volt = [], []
    for _, arr in rec['/diagnostics']:
        t = (_stamp(arr) - t0_ns) * 1e-9
        for s in arr.status:
            if s.name == 'main_control_node: control':
                ctrl.append((t, {kv.key: kv.value for kv in s.values}))
            elif s.name == 'motor_driver_node: motors':
                v = [float(kv.value) for kv in s.values if kv.key.endswith('voltage (V)')]
                v = [x for x in v if math.isfinite(x) and x > 0]
                if v:
                    volt.append((t, float(np.mean(v))))
    a['control'] = ctrl
    a['voltage_t'] = np.array([t for t, _ in volt])
    a['voltage'] = np.array([v for _, v in volt])
    return a


def _grid(a: dict, period: float) -> np.ndarray:
    """The CSV grid: multiples of the control period where every sensor has spoken."""
    starts = [a[k][0] for k in ('imu_t', 'att_t', 'static_t', 'pitot_t', 'duty_t') if len(a[k])]
    ends = [a[k][-1] for k in ('imu_t', 'truth_t') if len(a[k])]
    if len(starts) < 5 or not ends:
        return np.zeros(0)
    k0, k1 = math.ceil(max(starts) / period - 1e-9), math.floor(min(ends) / period + 1e-9)
    return np.arange(k0, k1 + 1) * period


def trial_and_truth(a: dict, params, seed: int, period: float) -> tuple[dict, dict, dict]:
    """trial.csv and truth.csv columns on the grid, and notes on where values came from."""
    from lancelet_ros.model import quaternion as Q
    from lancelet_ros.sensors.channels import hold, trial_channels
    from lancelet_ros.sensors.suite import SensorSuite
    from lancelet_ros.trials.trial_csv import (
        CMD_PREFIX,
        MEASURED_CHANNELS,
        THRUST_PREFIX,
        trial_columns,
        truth_columns,
    )

    t = _grid(a, period)
    jets = [th.name for th in params.thrusters]
    notes = {}
    if t.size == 0:
        return {}, {}, {'csv': 'too short: no grid point where every sensor had a reading'}
    suite = SensorSuite.from_vehicle(params, seed)     # port positions and constants only
    readings = {'gyro': (a['imu_t'], a['gyro']), 'accelerometer': (a['imu_t'], a['accel']),
                'static_port': (a['static_t'], a['static']),
                'pitot_port': (a['pitot_t'], a['pitot'])}
    if len(a['mag_t']):
        readings['magnetometer'] = (a['mag_t'], a['mag'])
    q_att = hold(t, a['att_t'], a['att_q'])
    ch = trial_channels(t, readings, suite, q_attitude=q_att)
    if len(a['voltage_t']):
        ch['voltage'] = hold(t, a['voltage_t'], a['voltage'])
        notes['voltage'] = 'motor board status (motor_driver_node /diagnostics), held'
    else:
        ch['voltage'] = np.full(t.size, params.environment.supply_voltage)
        notes['voltage'] = 'no motor status recorded: the vehicle file supply voltage'
    for c in MEASURED_CHANNELS:
        if c not in ch:
            ch[c] = np.full(t.size, math.nan)
            notes[c] = 'no sensor for it on this vehicle: NaN'
    trial = {'t': t}
    duty = hold(t, a['duty_t'], a['duty'])
    for j, name in enumerate(params.actuators):
        trial[CMD_PREFIX + name] = duty[:, j] if j < len(jets) else np.zeros(t.size)
    trial.update({c: ch[c] for c in MEASURED_CHANNELS})
    trial = {c: trial[c] for c in trial_columns(params.actuators)}

    pos = hold(t, a['truth_t'], a['truth_pos'])
    q = hold(t, a['truth_t'], a['truth_q'])
    nu = hold(t, a['truth_t'], a['truth_nu'])
    rpy = Q.to_euler(q)
    truth = {'t': t, 'x': pos[:, 0], 'y': pos[:, 1], 'z': pos[:, 2], 'depth': -pos[:, 2],
             'qw': q[:, 0], 'qx': q[:, 1], 'qy': q[:, 2], 'qz': q[:, 3],
             'roll': rpy[:, 0], 'pitch': rpy[:, 1], 'yaw': rpy[:, 2]}
    for j, c in enumerate(('u', 'v', 'w', 'p', 'q', 'r')):
        truth[c] = nu[:, j]
    thrust = hold(t, a['jets_t'], a['jets_thrust'])
    for j, name in enumerate(jets):
        truth[THRUST_PREFIX + name] = thrust[:, j]
    truth = {c: truth[c] for c in truth_columns(jets)}
    return trial, truth, notes


def attitude_errors(q_true: np.ndarray, q_est: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw errors (rad), the method of bench/estimator.py: wrapped ZYX
    differences where |pitch| < 60 deg, the body-axes error rotation's components near
    vertical (Euler angles are singular there)."""
    from lancelet_ros.model import quaternion as Q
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

    out = {'source': 'main_control_node /diagnostics error_* values, every '
                     f'{CONTROL_DIAG_PERIOD} s', 'all': table(rows), 'segments': {}}
    starts = [(s['t'], s['segment']) for s in segments if s['segment']]
    for k, (t_start, name) in enumerate(starts):
        t_end = starts[k + 1][0] if k + 1 < len(starts) else math.inf
        items = [(t, kv) for t, kv in rows if t_start <= t < t_end and kv.get('segment') == name]
        tab = table(items)
        if tab:
            out['segments'][name] = tab
    return out


def _topic_counts(mcap_path: str) -> dict:
    from mcap.reader import make_reader
    with open(mcap_path, 'rb') as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        return {}
    topics = {c.id: c.topic for c in summary.channels.values()}
    return {topics[k]: int(v) for k, v in
            sorted(summary.statistics.channel_message_counts.items(), key=lambda kv: topics[kv[0]])}


def write_outputs(out: str, mcap_path: str, params, mission, args, stats, watch, can_stats,
                  t0_ns: int, stopped: str | None = None, error: str | None = None) -> dict:
    """trial.csv, truth.csv, summary.json and plots.png from the finished recording.

    `stopped` overrides `stats.stopped_by` (a SIGINT outside the run, an error); `error` is
    the message of the error that ended the run."""
    from lancelet_ros.trials.trial_csv import write_csv
    period = 1.0 / 50.0
    jets = [th.name for th in params.thrusters]
    a = recorded_arrays(mcap_path, t0_ns, jets)
    trial, truth, notes = trial_and_truth(a, params, args.seed, period)
    files = {'mcap': mcap_path}
    if trial:
        files['csv'] = write_csv(os.path.join(out, 'trial.csv'), trial)
        files['truth_csv'] = write_csv(os.path.join(out, 'truth.csv'), truth)
    stopped = stopped or (stats.stopped_by if stats else 'SIGINT')
    if watch.end is not None:
        result = watch.end['result']
    elif stopped == 'error':
        result = 'error'
    elif stopped in ('SIGINT', 'SIGTERM'):
        result = 'interrupted'
    elif watch.failsafe is not None:
        result = 'failsafe'
    else:
        result = 'incomplete'
    sim_s = stats.sim_s if stats is not None else watch.t
    wall_s = stats.wall_s if stats is not None else float('nan')
    summary = {
        'vehicle': params.name, 'vehicle_file': params.source,
        'mission': {'name': mission.name, 'file': mission.source, 'result': result,
                    'note': watch.end['note'] if watch.end else '',
                    'segments_planned': [s.name for s in mission.segments],
                    'segments': watch.segments, 'failsafe': watch.failsafe},
        'seed': args.seed, 'clock': 'wall' if args.realtime else 'sim',
        'stopped_by': stopped, 'sim_s': round(sim_s, 4), 'wall_s': round(wall_s, 3),
        'rtf': round(sim_s / wall_s, 3) if wall_s and wall_s > 0 else None,
        'tracking': tracking_errors(a, watch.segments),
        'estimator': estimator_errors(a),
        'can': can_stats,
        'messages': _topic_counts(mcap_path),
        'csv_notes': notes, 'files': files,
    }
    if error:
        summary['error'] = error
    if stats is not None and stats.timing is not None:
        # wall clock: achieved timer rates, late and skipped ticks, worst lateness, per node
        summary['timing'] = stats.timing
        summary['overruns'] = stats.timing['overruns']
        summary['worst_lateness_ms'] = round(stats.timing['worst_lateness_ms'], 3)
    if stats is not None:
        summary['ticks_after_stop'] = stats.ticks_after_stop
    if args.realtime:
        summary['t0_epoch_s'] = t0_ns * 1e-9
    if trial:
        files['plots'] = plot_run(os.path.join(out, 'plots.png'), a, trial, truth, watch.segments,
                                  f'{params.name}, mission {mission.name}, seed {args.seed}: '
                                  f'{result} at {sim_s:.1f} s')
    files['summary'] = os.path.join(out, 'summary.json')
    with open(files['summary'], 'w') as f:
        json.dump(summary, f, indent=2, default=_json_default)
        f.write('\n')
    return summary


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)


def plot_run(path: str, a: dict, trial: dict, truth: dict, segments: list[dict],
             title: str) -> str:
    """plots.png: depth, attitude, speed, thrust and duty; truth solid, estimate dashed."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from lancelet_ros.model import quaternion as Q
    fig, ax = plt.subplots(5, 1, figsize=(11, 14), sharex=True)
    tt = a['truth_t']
    ax[0].plot(tt, -a['truth_pos'][:, 2], 'k-', lw=1.2, label='true')
    ax[0].plot(a['est_t'], a['est_depth'], '--', color='tab:blue', lw=1, label='estimate')
    sp = [(t, float(kv['setpoint_depth'])) for t, kv in a['control'] if 'setpoint_depth' in kv]
    if sp:
        ax[0].plot(*zip(*sp), '.', color='tab:orange', ms=2, label='setpoint')
    ax[0].invert_yaxis()
    ax[0].set_ylabel('depth (m)')

    e_true = Q.to_euler(a['truth_q']) if len(tt) else np.zeros((0, 3))
    e_est = Q.to_euler(a['att_q']) if len(a['att_t']) else np.zeros((0, 3))
    for j, (name, c) in enumerate(zip(('roll', 'pitch', 'yaw'),
                                      ('tab:red', 'tab:green', 'tab:blue'))):
        ax[1].plot(tt, np.degrees(np.unwrap(e_true[:, j])), '-', color=c, lw=1.2,
                   label=f'{name} true')
        ax[1].plot(a['att_t'], np.degrees(np.unwrap(e_est[:, j])), '--', color=c, lw=1,
                   label=f'{name} estimate')
    ax[1].set_ylabel('attitude (deg, ZYX, unwrapped)')

    ax[2].plot(truth['t'], truth['u'], 'k-', lw=1.2, label='u true (ground)')
    ax[2].plot(a['est_t'], a['est_speed'], '--', color='tab:blue', lw=1,
               label='speed estimate (pitot)')
    ax[2].plot(a['est_t'], a['est_depth_rate'], ':', color='tab:purple', lw=1,
               label='depth rate estimate')
    ax[2].set_ylabel('speed (m/s)')

    for j, name in enumerate(n for n in truth if n.startswith('thrust_')):
        ax[3].plot(a['jets_t'], a['jets_thrust'][:, j], lw=1, label=f'{name[7:]} true')
    ax[3].set_ylabel('jet thrust (N)')
    for name, values in trial.items():
        if name.startswith('cmd_'):
            ax[4].step(trial['t'], values, where='post', lw=1, label=name[4:])
    ax[4].set_ylabel('duty (motor/duty)')
    ax[4].set_xlabel('t (s)')
    names = [(s['t'], s['segment'] or s['mode']) for s in segments]
    for a_ in ax:
        for t, _ in names:
            a_.axvline(t, color='0.7', lw=0.6)
        a_.grid(True, alpha=0.3)
        h, _ = a_.get_legend_handles_labels()
        if h:
            a_.legend(loc='upper right', fontsize=7, ncol=min(3, len(h)))
    for t, n in names:
        ax[0].text(t, ax[0].get_ylim()[1], n, fontsize=6, rotation=90, va='top', ha='right')
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
