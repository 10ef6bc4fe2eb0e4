"""MCAP recordings of `lancelet sim` -> arrays, and the trial and truth columns on a grid.

No rclpy: the messages are decoded by `mcap_ros2` from the ros2msg schemas stored in the file,
so a recording reads on a machine without ROS. The decoded objects have the fields of the ROS
messages (`msg.header.stamp.sec`, `msg.pose.pose.position.z`, ...), and `decode_estimate` and
`water_speed` work on them and on rclpy messages alike (main_control_node uses them on the live
topics).

    a = recorded_arrays('run/trial.mcap', t0_ns, jets)     # topics as arrays, t in s from t0
    trial, truth, notes = trial_and_truth(a, params, seed, period)

`build_stack` writes a `lancelet_sim` metadata record into the recording (the vehicle file's
text, the seed, the run's t0), so `trial_from_recording(path)` needs nothing but the file.
"""
from __future__ import annotations

import math
import os
import struct
from collections.abc import Iterable
from typing import Any

import numpy as np

from lancelet_ros.trials.trial_csv import TrialFileError

# the topics the trial and truth columns, the metrics and the plot are built from
TOPICS = ('truth/odom', 'truth/jets', 'truth/water_velocity', 'imu/data_raw', 'imu/mag',
          'pressure/static', 'pressure/pitot', 'imu/data', 'estimate/odom',
          'estimate/water_velocity', 'motor/duty', '/diagnostics')
METADATA_NAME = 'lancelet_sim'
CSV_PERIOD = 1.0 / 50.0      # s: `lancelet sim` writes trial.csv on main control's 50 Hz grid
_NS = 1_000_000_000
_SIM_TIME_LIMIT_NS = 10 ** 15     # stamps below ~11 days are sim time (starts at 0)


# ---- reading the file -----------------------------------------------------------------------

def read_recording(path: str, topics: Iterable[str]) -> dict[str, list[tuple[int, Any]]]:
    """{topic: [(log_time_ns, message), ...]} of the given topics ('/name' or 'name') in an MCAP
    file, in log-time order, decoded by mcap_ros2. A topic absent from the file maps to [].

    Raises FileNotFoundError, or TrialFileError naming the file when it is not a complete MCAP
    file (cut off, or not MCAP at all)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    want = {t if t.startswith('/') else '/' + t for t in topics}
    out: dict[str, list] = {t: [] for t in want}
    try:
        with open(path, 'rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _schema, channel, message, decoded in reader.iter_decoded_messages(
                    topics=sorted(want)):
                out[channel.topic].append((message.log_time, decoded))
    except FileNotFoundError:
        raise FileNotFoundError(f'recording not found: {path}') from None
    except (McapError, EOFError, ValueError, KeyError, IndexError) as e:
        raise TrialFileError(f'{path}: not a complete MCAP recording '
                             f'({type(e).__name__}: {e})') from None
    return out


def read_metadata(path: str) -> dict[str, str] | None:
    """The `lancelet_sim` metadata record of a recording (None when it has none)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    try:
        with open(path, 'rb') as f:
            for record in make_reader(f).iter_metadata():
                if record.name == METADATA_NAME:
                    return dict(record.metadata)
    except FileNotFoundError:
        raise FileNotFoundError(f'recording not found: {path}') from None
    except (McapError, EOFError, ValueError) as e:
        raise TrialFileError(f'{path}: not a complete MCAP recording '
                             f'({type(e).__name__}: {e})') from None
    return None


def sim_metadata(vehicle_path: str, vehicle_text: str, seed: int, mission: str,
                 t0_ns: int) -> dict[str, str]:
    """The `lancelet_sim` metadata record (MCAP metadata values are strings)."""
    return {'vehicle': str(vehicle_path), 'vehicle_yaml': vehicle_text, 'seed': str(int(seed)),
            'mission': str(mission), 't0_ns': str(int(t0_ns)), 'version': '1'}


# ---- message helpers ------------------------------------------------------------------------

def _stamp(msg) -> int:
    return msg.header.stamp.sec * _NS + msg.header.stamp.nanosec


def _vec(v) -> list[float]:
    return [v.x, v.y, v.z]


def _quat(o) -> list[float]:
    return [o.w, o.x, o.y, o.z]


def up_in_body(q: np.ndarray) -> np.ndarray:
    """Body components of the earth up axis: the third row of R(q), q = [w, x, y, z]."""
    w, x, y, z = (float(c) for c in q)
    return np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])


def decode_estimate(msg, speed: float = math.nan) -> dict:
    """estimate/odom (nav_msgs/Odometry, rclpy or decoded from a recording) -> {stamp (s),
    depth (m, down), depth_rate (m/s, down), q [w, x, y, z], omega (rad/s), speed (m/s)}: the
    fields of lancelet_ros.control.setpoint.Estimate. The encoding is estimator_node's:
    position.z = -depth, twist.linear = the velocity over ground in body axes, whose earth
    vertical is -depth_rate. The odometry has no speed through the water: `speed` is that of
    estimate/water_velocity (`water_speed`), NaN where there is none."""
    o = msg.pose.pose.orientation
    q = np.array([o.w, o.x, o.y, o.z], dtype=float)
    lin = msg.twist.twist.linear
    v = np.array([lin.x, lin.y, lin.z], dtype=float)
    ang = msg.twist.twist.angular
    return {'stamp': (int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec)) * 1e-9,
            'depth': -msg.pose.pose.position.z,
            'depth_rate': -float(up_in_body(q) @ v),
            'q': q, 'omega': np.array([ang.x, ang.y, ang.z], dtype=float),
            'speed': float(speed)}


def water_speed(msg) -> float:
    """estimate/water_velocity (geometry_msgs/TwistWithCovarianceStamped) -> the surge speed
    through the water (m/s), twist.linear.x: what the control loop takes as Estimate.speed."""
    return float(msg.twist.twist.linear.x)


def _aligned(ns: np.ndarray, at_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (stamped ns) at the stamps at_ns, NaN where a stamp has none."""
    out = np.full(at_ns.size, math.nan)
    if ns.size:
        order = np.argsort(ns, kind='stable')
        ns, values = ns[order], values[order]
        i = np.clip(np.searchsorted(ns, at_ns), 0, ns.size - 1)
        hit = ns[i] == at_ns
        out[hit] = values[i[hit]]
    return out


# ---- arrays ---------------------------------------------------------------------------------

def recorded_arrays(mcap_path: str, t0_ns: int, jets: list[str]) -> dict:
    """The recorded topics as arrays; times in s from t0_ns (header stamps, log time for
    motor/duty, which has no header).

    Read by field through the file's indexes (trials.mcap_columns: no message is decoded but
    the /diagnostics ones); a file without them is decoded message by message by mcap_ros2
    (`read_recording`), with the same arrays."""
    from lancelet_ros.trials.mcap_columns import RecordingColumns, Unindexed
    if not os.path.exists(mcap_path):
        raise FileNotFoundError(f'recording not found: {mcap_path}')
    try:
        columns = RecordingColumns(mcap_path, TOPICS)
        return _arrays_from_columns(columns, t0_ns, jets)
    except Unindexed:
        return _arrays_from_messages(read_recording(mcap_path, TOPICS), t0_ns, jets)


def _arrays_from_columns(c, t0_ns: int, jets: list[str]) -> dict:
    """`recorded_arrays` from a RecordingColumns: the same numbers as decoding each message
    (the same float operations on the same values)."""
    def ts(topic):
        return (c.stamps(topic) - t0_ns) * 1e-9

    def vec(topic, path):
        return np.stack([c.field(topic, f'{path}.{k}') for k in 'xyz'], axis=1).reshape(-1, 3)

    def quat(topic, path):
        return np.stack([c.field(topic, f'{path}.{k}') for k in 'wxyz'],
                        axis=1).reshape(-1, 4)

    def seq(topic, path, n):
        return (c.field(topic, path) if c.count(topic) else np.zeros((0, n))).reshape(-1, n)

    a: dict = {}
    a['truth_ns'] = c.stamps('/truth/odom')
    a['truth_t'] = ts('/truth/odom')
    a['truth_pos'] = vec('/truth/odom', 'pose.pose.position')
    a['truth_q'] = quat('/truth/odom', 'pose.pose.orientation')
    a['truth_nu'] = np.concatenate([vec('/truth/odom', 'twist.twist.linear'),
                                    vec('/truth/odom', 'twist.twist.angular')], axis=1)
    a['water_ns'] = c.stamps('/truth/water_velocity')
    a['water_u'] = c.field('/truth/water_velocity', 'twist.linear.x').astype(float)
    a['jets_t'] = ts('/truth/jets')
    a['jets_thrust'] = seq('/truth/jets', 'effort', len(jets))
    a['imu_t'] = ts('/imu/data_raw')
    a['gyro'] = vec('/imu/data_raw', 'angular_velocity')
    a['accel'] = vec('/imu/data_raw', 'linear_acceleration')
    a['mag_t'] = ts('/imu/mag')
    a['mag'] = vec('/imu/mag', 'magnetic_field')
    for name in ('static', 'pitot'):
        a[f'{name}_t'] = ts(f'/pressure/{name}')
        a[name] = c.field(f'/pressure/{name}', 'fluid_pressure').astype(float)
    a['att_ns'] = c.stamps('/imu/data')
    a['att_t'] = ts('/imu/data')
    a['att_q'] = quat('/imu/data', 'orientation')
    a['est_ns'] = c.stamps('/estimate/odom')
    a['est_t'] = (a['est_ns'] - t0_ns) * 1e-9
    # decode_estimate's numbers: depth = -z, depth_rate = -(up . v) per message
    q = quat('/estimate/odom', 'pose.pose.orientation')
    v = vec('/estimate/odom', 'twist.twist.linear')
    a['est_depth'] = -c.field('/estimate/odom', 'pose.pose.position.z').astype(float)
    a['est_depth_rate'] = np.array([-float(up_in_body(q[i]) @ v[i]) for i in range(len(q))])
    if c.count('/estimate/water_velocity'):
        a['est_speed'] = _aligned(
            c.stamps('/estimate/water_velocity'), a['est_ns'],
            c.field('/estimate/water_velocity', 'twist.twist.linear.x').astype(float))
    else:
        a['est_speed'] = v[:, 0].copy()     # a recording from before the topic: odom's u
    a['duty_t'] = (c.log_times('/motor/duty') - t0_ns) * 1e-9
    a['duty'] = seq('/motor/duty', 'data', len(jets))
    ctrl, volt = [], []
    for i in range(c.count('/diagnostics')):
        stamp, statuses = _diagnostic_statuses(c.message('/diagnostics', i))
        _control_and_voltage((stamp - t0_ns) * 1e-9, statuses, ctrl, volt)
    a['control'] = ctrl
    a['voltage_t'] = np.array([t for t, _ in volt])
    a['voltage'] = np.array([x for _, x in volt])
    return a


def _diagnostic_statuses(data: bytes) -> tuple[int, list[tuple[str, list[tuple[str, str]]]]]:
    """(stamp ns, [(status name, [(key, value)])]) of one diagnostic_msgs/DiagnosticArray in
    CDR (trials.mcap_columns: its layout), the fields `recorded_arrays` reads."""
    unpack = struct.unpack_from
    pos = 4                                              # encapsulation header

    def string(pos: int) -> tuple[str, int]:
        pos += (-(pos - 4)) % 4
        (n,) = unpack('<I', data, pos)
        return data[pos + 4:pos + 3 + n].decode(), pos + 4 + n

    def count(pos: int) -> tuple[int, int]:
        pos += (-(pos - 4)) % 4
        return unpack('<I', data, pos)[0], pos + 4

    sec, nanosec = unpack('<iI', data, pos)
    _, pos = string(pos + 8)                             # frame_id
    n, pos = count(pos)
    statuses = []
    for _ in range(n):
        pos += 1                                         # level (byte)
        name, pos = string(pos)
        _, pos = string(pos)                             # message
        _, pos = string(pos)                             # hardware_id
        k, pos = count(pos)
        values = []
        for _ in range(k):
            key, pos = string(pos)
            value, pos = string(pos)
            values.append((key, value))
        statuses.append((name, values))
    return sec * _NS + nanosec, statuses


def _control_and_voltage(t: float, statuses, ctrl: list, volt: list) -> None:
    """main control's status (segment, setpoints, errors) and the board's supply voltage, from
    one DiagnosticArray's (name, [(key, value)]) at time t."""
    for name, values in statuses:
        # a vehicle's prefix may stand before the node name ('auv1/main_control_node: ...')
        if name.endswith('main_control_node: control'):
            ctrl.append((t, dict(values)))
        elif name.endswith('motor_driver_node: motors'):
            v = [float(value) for key, value in values if key.endswith('voltage (V)')]
            v = [x for x in v if math.isfinite(x) and x > 0]
            if v:
                volt.append((t, float(np.mean(v))))


def _arrays_from_messages(rec: dict, t0_ns: int, jets: list[str]) -> dict:
    """`recorded_arrays` from decoded messages ({topic: [(log_time, message)]})."""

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
    for k in ('depth', 'depth_rate'):
        a[f'est_{k}'] = np.array([e[k] for e in est])
    water = rec['/estimate/water_velocity']
    if water:
        a['est_speed'] = _aligned(np.array([_stamp(m) for _, m in water], dtype=np.int64),
                                  a['est_ns'],
                                  np.array([m.twist.twist.linear.x for _, m in water]))
    else:     # a recording from before the topic: odom's u
        a['est_speed'] = np.array([m.twist.twist.linear.x for _, m in rec['/estimate/odom']])
    duty = rec['/motor/duty']
    a['duty_t'] = np.array([(lt - t0_ns) * 1e-9 for lt, _ in duty])
    a['duty'] = np.array([list(m.data) for _, m in duty]).reshape(-1, len(jets))
    ctrl, volt = [], []
    for _, arr in rec['/diagnostics']:
        _control_and_voltage((_stamp(arr) - t0_ns) * 1e-9,
                             [(s.name, [(kv.key, kv.value) for kv in s.values])
                              for s in arr.status], ctrl, volt)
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


# ---- a recording as a trial log -------------------------------------------------------------

def trial_from_recording(path: str, vehicle=None, period: float = CSV_PERIOD):
    """(trial, truth) TrialLogs of a `lancelet sim` recording: the columns trial.csv and
    truth.csv of that run hold (same grid, same channels).

    The vehicle (its sensor ports and actuators) and the run's start come from the file's
    `lancelet_sim` metadata; `vehicle` (a VehicleParams, a name or a path) overrides it and is
    needed for a recording without that record (t then counts from 0 on sim time, or from the
    first truth sample on the wall clock, with a warning)."""
    from lancelet_ros.trials.trial_csv import TrialLog

    params, seed, t0_ns, notes = _recording_context(path, vehicle)
    jets = [th.name for th in params.thrusters]
    a = recorded_arrays(path, t0_ns if t0_ns is not None else 0, jets)
    if t0_ns is None:
        first = int(a['truth_ns'][0]) if len(a['truth_ns']) else 0
        if first >= _SIM_TIME_LIMIT_NS:
            notes.append(f'{path}: no {METADATA_NAME} metadata: t counts from the first '
                         'truth sample')
            a = recorded_arrays(path, first, jets)
    trial, truth, csv_notes = trial_and_truth(a, params, seed, period)
    if not trial:
        raise TrialFileError(f'{path}: {csv_notes["csv"]}')
    notes += [f'{path}: {c}: {n}' for c, n in csv_notes.items() if n.endswith('NaN')]
    return (TrialLog(trial, source=path, warnings=list(notes)),
            TrialLog(truth, source=path, warnings=list(notes)))


def _recording_context(path: str, vehicle):
    from lancelet_ros.model.params import VehicleParams, load_vehicle, vehicle_from_dict

    meta = read_metadata(path) or {}
    notes: list[str] = []
    seed = int(meta.get('seed', 0))
    t0_ns = int(meta['t0_ns']) if 't0_ns' in meta else None
    if isinstance(vehicle, VehicleParams):
        return vehicle, seed, t0_ns, notes
    if vehicle is not None:
        return load_vehicle(vehicle), seed, t0_ns, notes
    if 'vehicle_yaml' not in meta:
        raise TrialFileError(f'{path}: no {METADATA_NAME} metadata naming the vehicle (a '
                             'recording made before it, or not by lancelet sim): give the '
                             'vehicle file')
    import yaml
    doc = yaml.safe_load(meta['vehicle_yaml'])
    return vehicle_from_dict(doc, source=meta.get('vehicle', path)), seed, t0_ns, notes

