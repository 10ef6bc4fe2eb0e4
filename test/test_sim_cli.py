"""`lancelet sim`: the four files of a short run, readable by the tools users have (mcap_ros2,
rosbags, the trial CSV reader), and a SIGINT/SIGTERM'ed run that keeps everything up to the
signal and still writes the other files."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader

from lancelet_ros.cli.main import main as lancelet
from lancelet_ros.nodes.stack import STACK_TOPICS
from lancelet_ros.trials.trial_csv import MEASURED_CHANNELS, read_trial_csv

# Hz: the stack's truth rate, the fastest sensor of lancelet_4jet (gyro and accelerometer)
TRUTH_RATE = 100.0
SUMMARY_KEYS = ('mission', 'rtf', 'sim_s', 'wall_s', 'stopped_by', 'tracking', 'estimator',
                'can', 'messages', 'files')


def _topics(path):
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, f'{path}: no summary section (file not finished)'
    names = {c.id: c.topic for c in summary.channels.values()}
    return {names[k]: v for k, v in summary.statistics.channel_message_counts.items()}


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _last_clock_s(path):
    last = None
    for m in read_ros2_messages(str(path), topics=['/clock']):
        c = m.ros_msg.clock
        last = c.sec + c.nanosec * 1e-9
    return last


@pytest.fixture(scope='module')
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    assert lancelet(['sim', '--duration', '6', '--seed', '3', '--out', str(out),
                     '--quiet']) == 0
    return out


def test_short_run_writes_the_four_files(short_run):
    for name in ('trial.mcap', 'trial.csv', 'summary.json', 'plots.png'):
        assert (short_run / name).stat().st_size > 0, name
    with open(short_run / 'plots.png', 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_mcap_opens_with_mcap_ros2_and_rosbags_and_holds_every_topic(short_run):
    path = short_run / 'trial.mcap'
    counts = _topics(path)
    for t in STACK_TOPICS:
        assert counts.get(t if t.startswith('/') else '/' + t, 0) > 0, t
    # 6 s of truth at 100 Hz, every message of the run recorded
    assert counts['/truth/odom'] == pytest.approx(6.0 * TRUTH_RATE, abs=2)
    # every IMU sample was taken on a truth sample (estimator errors pair them by stamp)
    truth = {_stamp_ns(m.ros_msg) for m in read_ros2_messages(str(path),
                                                              topics=['/truth/odom'])}
    imu = [_stamp_ns(m.ros_msg) for m in read_ros2_messages(str(path),
                                                            topics=['/imu/data_raw'])]
    assert len(imu) == pytest.approx(6.0 * 100.0, abs=3) and set(imu) <= truth
    msgs = list(read_ros2_messages(str(path), topics=['/estimate/odom']))
    assert len(msgs) > 100
    z = msgs[-1].ros_msg.pose.pose.position.z
    assert math.isfinite(z) and -1.0 < z <= 0.2
    # nothing NaN on the wire; the water velocity and /tf go with the odometry, stamp by stamp
    odom = {_stamp_ns(m.ros_msg): m.ros_msg for m in msgs}
    assert all(math.isfinite(o.pose.pose.position.z) and math.isfinite(o.twist.twist.linear.z)
               for o in odom.values())
    water = {_stamp_ns(m.ros_msg): m.ros_msg
             for m in read_ros2_messages(str(path), topics=['/estimate/water_velocity'])}
    assert set(water) <= set(odom) and len(water) >= len(odom) - 2
    assert all(w.header.frame_id == 'base_link' and math.isfinite(w.twist.twist.linear.x)
               for w in water.values())
    if counts.get('/tf'):
        tf = [m.ros_msg.transforms[0] for m in read_ros2_messages(str(path), topics=['/tf'])]
        assert {(t.header.frame_id, t.child_frame_id) for t in tf} == {('odom', 'base_link')}
        assert len(tf) == len(odom)
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types['/motor/duty'] == 'std_msgs/msg/Float64MultiArray'
        assert types['/control/wrench'] == 'geometry_msgs/msg/WrenchStamped'
        assert types['/imu/data_raw'] == 'sensor_msgs/msg/Imu'
        conns = [c for c in reader.connections if c.topic == '/motor/duty']
        duties = [reader.deserialize(raw, c.msgtype).data
                  for c, _, raw in reader.messages(connections=conns)]
        assert len(duties) == pytest.approx(6.0 * 50.0, rel=0.05)
        assert all(len(d) == 4 and np.all(np.abs(d) <= 1.0) for d in duties)


def test_csv_reads_back_in_the_trial_format(short_run):
    log = read_trial_csv(str(short_run / 'trial.csv'),
                         channels=[c for c in MEASURED_CHANNELS])
    assert log.actuators == ['jet1', 'jet2', 'jet3', 'jet4']
    assert np.allclose(np.diff(log.t), 0.02)                    # the control period
    assert log.t[0] < 0.1 and log.t[-1] > 5.9
    for c in MEASURED_CHANNELS:
        assert np.all(np.isfinite(log[c])), c
    # the channels are physical: gravity on the accelerometer, a real supply voltage, and a
    # static pressure above one atmosphere under water
    assert np.median(np.linalg.norm(np.column_stack([log['ax'], log['ay'], log['az']]),
                                    axis=1)) == pytest.approx(9.81, abs=0.5)
    assert np.all(log['voltage'] > 5.0)
    assert np.all(log['p_static'] > 0.9e5)
    assert np.any(np.abs(log.commands) > 0.05)                  # the mission drives the jets


def _recorded(path):
    """{topic: [message]} of the topics the summary's errors come from, by mcap_ros2 alone."""
    out = {}
    for m in read_ros2_messages(str(path), topics=['/truth/odom', '/estimate/odom',
                                                    '/imu/data', '/diagnostics']):
        out.setdefault(m.channel.topic, []).append(m.ros_msg)
    return out


def _xyzw(o):
    return [o.x, o.y, o.z, o.w]


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def test_summary_errors_are_the_recordings_errors(short_run):
    """The summary's estimator and tracking errors against the same errors worked out here
    from the recorded messages (truth and estimate paired by stamp, Euler angles by scipy): a
    wrong sign or a wrong pairing changes them by far more than the tolerance."""
    from scipy.spatial.transform import Rotation
    s = json.loads((short_run / 'summary.json').read_text())
    rec = _recorded(short_run / 'trial.mcap')
    truth = {_stamp_ns(m): m for m in rec['/truth/odom']}
    t0 = min(truth)
    settle = s['estimator']['settle_s'] * 1e9
    # estimator depth (m, down) against the true depth at the same stamps, after the settle
    pairs = [(m, truth[_stamp_ns(m)]) for m in rec['/estimate/odom']
             if _stamp_ns(m) in truth and _stamp_ns(m) - t0 >= settle]
    e = [(-a.pose.pose.position.z) - (-b.pose.pose.position.z) for a, b in pairs]
    assert len(e) > 300
    assert s['estimator']['rms_depth_m'] == pytest.approx(_rms(e), rel=0.02, abs=1e-5)
    assert s['estimator']['max_abs_depth_m'] == pytest.approx(np.max(np.abs(e)), abs=1e-5)
    # attitude (imu/data) against the truth, ZYX, wrapped; the dive stays well off vertical
    pairs = [(m, truth[_stamp_ns(m)]) for m in rec['/imu/data']
             if _stamp_ns(m) in truth and _stamp_ns(m) - t0 >= settle]
    est = Rotation.from_quat([_xyzw(a.orientation) for a, _ in pairs]).as_euler('ZYX')
    tru = Rotation.from_quat([_xyzw(b.pose.pose.orientation) for _, b in pairs]).as_euler('ZYX')
    assert np.degrees(np.max(np.abs(tru[:, 1]))) < 60.0
    d = np.degrees((est - tru + np.pi) % (2 * np.pi) - np.pi)
    for k, name in ((2, 'roll'), (1, 'pitch'), (0, 'yaw')):
        assert s['estimator'][f'rms_{name}_deg'] == pytest.approx(_rms(d[:, k]), rel=0.02), name
    # tracking: the loop's depth error is setpoint minus estimate, and the summary's true one
    # setpoint minus the true depth (latest truth sample at each status): 6 s into the dive to
    # 1 m from the surface, the vehicle is still above the setpoint, so both are positive
    t_truth = np.array(sorted(truth))
    z_true = np.array([-truth[k].pose.pose.position.z for k in t_truth])
    setpoint, own, true, t = [], [], [], []
    for arr in rec['/diagnostics']:
        for st in arr.status:
            kv = {x.key: x.value for x in st.values}
            if st.name == 'main_control_node: control' and 'setpoint_depth' in kv:
                t.append(_stamp_ns(arr))
                k = np.searchsorted(t_truth, t[-1], side='right') - 1
                setpoint.append(float(kv['setpoint_depth']))
                own.append(float(kv['error_depth']))
                true.append(setpoint[-1] - z_true[k])
    assert set(setpoint) == {1.0} and len(own) == s['tracking']['all']['depth']['samples']
    assert min(own) > 0.3 and min(true) > 0.3
    settled = np.array(t) - t0 >= settle                  # once the estimate is near the truth
    np.testing.assert_allclose(np.array(own)[settled], np.array(true)[settled], atol=0.02)
    depth = s['tracking']['all']['depth']
    assert depth['rms_m'] == pytest.approx(_rms(own), rel=1e-4)
    assert depth['rms_true_m'] == pytest.approx(_rms(true), rel=1e-3)
    assert depth['max_abs_true_m'] == pytest.approx(max(true), rel=1e-3)
    assert s['tracking']['segments']['dive']['depth'] == depth


def test_summary_has_the_keys(short_run):
    s = json.loads((short_run / 'summary.json').read_text())
    for k in SUMMARY_KEYS:
        assert k in s, k
    assert s['mission']['name'] == 'default' and s['mission']['segments'][0]['segment'] == 'dive'
    assert s['stopped_by'] == 'duration' and s['sim_s'] == pytest.approx(6.0)
    assert s['rtf'] > 0
    d = s['can']['motor_driver']
    assert d['tx_commands'] > 0.9 * 6.0 * 50.0 and d['rx_status'] > 0 and d['rx_malformed'] == 0
    assert s['can']['motor_board']['rx_commands'] >= d['tx_commands'] - 1


def test_csv_grid_is_main_controls_rate_parameter(tmp_path, monkeypatch):
    # main control at 25 Hz: trial.csv and truth.csv follow its period, not a fixed 50 Hz
    import lancelet_ros.nodes.stack as stack_module
    build = stack_module.build_stack

    def build_at_25_hz(graph, **kw):
        kw['overrides'] = dict(kw.get('overrides') or {})
        kw['overrides']['main_control_node'] = dict(kw['overrides'].get('main_control_node',
                                                                        {}), rate=25.0)
        return build(graph, **kw)
    monkeypatch.setattr(stack_module, 'build_stack', build_at_25_hz)
    assert lancelet(['sim', '--duration', '2', '--out', str(tmp_path), '--quiet']) == 0
    for name in ('trial.csv', 'truth.csv'):
        t = np.loadtxt(tmp_path / name, delimiter=',', skiprows=1, usecols=0)
        assert np.allclose(np.diff(t), 0.04), name
    duty = _topics(tmp_path / 'trial.mcap')['/motor/duty']
    assert duty == pytest.approx(2.0 * 25.0, abs=2)          # the loop ran at 25 Hz


def test_bad_mission_is_a_user_error_naming_it(tmp_path, capsys):
    assert lancelet(['sim', '--mission', 'no_such_mission', '--out', str(tmp_path)]) == 2
    assert 'no_such_mission' in capsys.readouterr().err


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_interrupted_sim_keeps_everything_up_to_the_signal(tmp_path, sig):
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-m', 'lancelet_ros.cli.main', 'sim', '--out',
                             str(tmp_path)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    progress = []
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            if line.startswith('sim '):
                progress.append(float(line.split()[1]))
                if len(progress) >= 2:
                    break
        assert progress, 'no progress line from lancelet sim'
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    path = tmp_path / 'trial.mcap'
    counts = _topics(path)                     # raises if the file was not finished
    s = json.loads((tmp_path / 'summary.json').read_text())
    assert s['stopped_by'] == sig.name and s['mission']['result'] == 'interrupted'
    # the run went on past the last progress line, and the file holds all of it: /clock up
    # to the stop, and every truth message the plant published until then
    last = _last_clock_s(path)
    assert last >= progress[-1] - 0.05          # progress prints one decimal
    assert last == pytest.approx(s['sim_s'], abs=0.006)
    assert counts['/truth/odom'] == pytest.approx(s['sim_s'] * TRUTH_RATE, abs=2)
    log = read_trial_csv(str(tmp_path / 'trial.csv'))
    assert log.t[-1] == pytest.approx(s['sim_s'], abs=0.05)
    assert (tmp_path / 'plots.png').stat().st_size > 0
    assert Path(s['files']['summary']).name == 'summary.json'
