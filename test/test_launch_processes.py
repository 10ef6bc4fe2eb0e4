"""The stack as separate processes (`lancelet launch`): one node a process, CAN between them over
python-can-remote's server, sim time from plant_node's /clock. Launch-free: the processes are
started by lancelet_ros.cli.launch and watched by a probe node in this process (the ROS domain
is the one test/conftest.py claimed; the children inherit it)."""
import argparse
import os
import re
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from lancelet_ros.cli import launch
from lancelet_ros.errors import CommandError
from lancelet_ros.nodes import qos, run

MISSION = '''name: launch_test
segments:
  - name: dive
    setpoint: {depth: 0.5, heading_deg: 0.0, speed: 0.3}
    until: {depth_within: 0.05, for: 2.0}
    timeout: 40
  - name: hold
    setpoint: {depth: 0.5, heading_deg: 0.0, speed: 0.3}
    duration: 600
'''
FRAME_ERRORS = ('rx_frame_type', 'rx_unknown_id', 'rx_length', 'rx_checksum', 'rx_range',
                'rx_counter_jump', 'rx_counter_repeat')


def _args(**kw):
    parser = argparse.ArgumentParser()
    launch.add_arguments(parser)
    argv = []
    for k, v in kw.items():
        flag = '--' + k.replace('_', '-')
        if v is True:
            argv.append(flag)
        elif isinstance(v, list):
            for x in v:
                argv += [flag, x]
        else:
            argv += [flag, str(v)]
    return parser.parse_args(argv)


class DiagnosticsProbe:
    """/diagnostics of every node, kept by status name: (stamp s, level, message, values)."""

    def __init__(self):
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = Node('launch_probe', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.status: dict[str, list] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._callback,
                                      qos.DIAGNOSTICS)

    def _callback(self, msg):
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        for s in msg.status:
            self.status.setdefault(s.name, []).append(
                (t, s.level, s.message, {kv.key: kv.value for kv in s.values}))

    def spin_until(self, done, timeout, alive=lambda: None):
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            died = alive()
            assert died is None, f'{died[0]} exited with status {died[1]}'
            self.ex.spin_once(timeout_sec=0.05)
        return done()

    def named(self, suffix):
        """The statuses whose name ends with `suffix` (the name may carry the vehicle's
        prefix: 'auv_test/plant_node: status')."""
        names = [n for n in self.status if n.endswith(suffix)]
        assert len(names) <= 1, names
        return self.status[names[0]] if names else []

    def last(self, suffix):
        statuses = self.named(suffix)
        return statuses[-1] if statuses else None

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _segment(probe):
    last = probe.last('main_control_node: status')
    return None if last is None else last[3].get('segment')


IN_FLIGHT = 0.2   # s of sim time a frame may take from the sender to the receiver (~0.4 ms)


def _check_counts(probe, sender, sent_key, receiver, got_key):
    """Every receiver count lies between the sender's counts: at least all the frames sent
    IN_FLIGHT before (none lost on the way), at most all the frames sent by then (none made
    up). The nodes' diagnostics ticks fall at different sim times (each node's 1 s timer
    starts when the node does), so each count is bracketed by the sender's nearest ones."""
    sent = [(t, int(v[sent_key])) for t, _, _, v in probe.named(sender)]
    checked = 0
    for t, _, _, v in probe.named(receiver):
        got = int(v[got_key])
        before = [n for ts, n in sent if ts <= t - IN_FLIGHT]
        after = [n for ts, n in sent if ts >= t]
        if before and after:
            assert before[-1] <= got <= after[0], \
                f'{receiver} {got_key} {got} at {t} s outside [{before[-1]}, {after[0]}] ' \
                f'of {sender} {sent_key}'
            checked += 1
    return checked


def test_stack_as_processes_flies_its_mission_and_the_can_counts_agree(tmp_path):
    mission = tmp_path / 'launch_test.yaml'
    mission.write_text(MISSION)
    record = tmp_path / 'run.mcap'
    s = launch.settings_from(_args(mission=str(mission), ns='auv_test', can='remote',
                                   record=str(record)))
    assert s.can.serve
    probe = DiagnosticsProbe()
    stack = launch.Launch(s, str(tmp_path / 'logs'))
    try:
        stack.start()
        names = [r.name for r in stack.running]
        assert names == ['can_server', 'recorder', *launch.NODES]
        # sim time from the plant, the dive and the step to the next segment: the closed loop
        # across five processes and the CAN server
        if not probe.spin_until(lambda: _segment(probe) == 'hold', 50.0, stack.poll):
            sim = probe.last('plant_node: simulation')
            pytest.fail(f'mission did not reach its hold segment: {_segment(probe)}; the plant: '
                        f'{sim[3] if sim else "no diagnostics"}; logs: '
                        f'{ {r.name: launch.tail(r.log_path, 3) for r in stack.running} }')
        # two more diagnostics ticks with the frames flowing
        t_hold = probe.last('main_control_node: status')[0]
        probe.spin_until(lambda: probe.last('plant_node: motor board')[0] >= t_hold + 2.0,
                         10.0, stack.poll)
    finally:
        codes = stack.stop()
        probe.close()
    # a process killed at the stop: its log's end holds its threads' stacks
    assert codes == dict.fromkeys(names, 0), (codes, {
        r.name: launch.tail(r.log_path, 80 if r.name in stack.killed else 8)
        for r in stack.running})
    # every frame the driver sent reached the board and the other way round (none lost: no
    # rolling-counter jump; none malformed) while the stack flew
    driver, board = 'motor_driver_node: CAN link', 'plant_node: motor board'
    assert _check_counts(probe, driver, 'tx_frames', board, 'rx_frames') >= 4
    assert _check_counts(probe, board, 'tx_frames', driver, 'rx_frames') >= 4
    for name in (driver, board):
        for t, _, _, values in probe.named(name):
            for kind in FRAME_ERRORS:
                assert values[kind] == '0', (name, t, kind, values)
    last = probe.last(driver)[3]
    assert int(last['tx_commands']) > 100            # a steady command stream, not a trickle
    # the recorder, a process of its own, wrote the namespaced topics
    from mcap.reader import make_reader
    with open(record, 'rb') as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: summary.statistics.channel_message_counts.get(i, 0)
              for i, c in summary.channels.items()}
    for topic in ('/auv_test/truth/odom', '/auv_test/imu/data_raw', '/auv_test/motor/duty',
                  '/clock', '/diagnostics'):
        assert topics.get(topic, 0) > 0, (topic, topics)


def test_a_node_that_dies_is_named_and_the_launch_exits_1(tmp_path, capsys):
    code = launch.run(_args(nodes=['sensor_board_node', 'estimator_node'], can='remote',
                            param=['estimator_node:kp_acc:=-1.0'],
                            log_dir=str(tmp_path / 'logs'), duration=60))
    err = capsys.readouterr().err
    assert code == 1
    assert 'estimator_node exited with status 2' in err and 'kp_acc' in err, err


def test_sigterm_stops_every_process_cleanly(tmp_path):
    env = dict(os.environ)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lancelet_ros.cli.main', 'launch', '--nodes',
         'sensor_board_node', 'motor_driver_node', '--can', 'remote', '--log-dir',
         str(tmp_path / 'logs')], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    try:
        lines = []
        while len(lines) < 4:             # the header and one line per process
            line = proc.stdout.readline()
            assert line, ''.join(lines)
            lines.append(line)
        pids = [int(m) for m in re.findall(r' pid (\d+)', ''.join(lines))]
        assert len(pids) == 3
        for name in ('can_server', 'sensor_board_node', 'motor_driver_node'):
            assert f'log {tmp_path / "logs" / name}.log' in ''.join(lines)
        # up: the driver has connected to the server and logged its bus
        log = tmp_path / 'logs' / 'motor_driver_node.log'
        deadline = time.monotonic() + 30
        while 'on CAN remote:ws://127.0.0.1:' not in log.read_text():
            assert time.monotonic() < deadline and proc.poll() is None, log.read_text()
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert 'all 3 processes stopped cleanly' in out, out
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert 'Traceback' not in (tmp_path / 'logs' / 'sensor_board_node.log').read_text()


def test_no_process_outlives_a_killed_launch(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lancelet_ros.cli.main', 'launch', '--nodes',
         'motor_driver_node', '--can', 'remote', '--log-dir', str(tmp_path / 'logs')],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = [proc.stdout.readline() for _ in range(3)]     # the header, server, driver
    pids = [int(m) for m in re.findall(r' pid (\d+)', ''.join(lines))]
    assert len(pids) == 2, lines
    proc.kill()                          # SIGKILL: no chance to stop its children itself
    proc.communicate()
    deadline = time.monotonic() + 20
    alive = pids
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [p for p in pids if _running(p)]
    assert not alive, f'processes {alive} outlived their launch'


def _running(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def test_standalone_node_on_sim_time_says_why_it_is_silent(tmp_path):
    log = tmp_path / 'estimator_node.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen([sys.executable, '-m', 'lancelet_ros.nodes.estimator_node'],
                                stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while 'no /clock after' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        text = log.read_text()
        assert 'no /clock after' in text and 'use_sim_time:=false' in text, text
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(15)


# ---- the table and its settings, no process started -----------------------------------------

def test_command_lines_share_the_settings():
    s = launch.settings_from(_args(ns='auv1', mission='', seed=3, can='socketcan:vcan1',
                                   param=['plant_node:real_time_factor:=2.0']))
    cmd = {p.name: launch.command(p, s, s.can.channel) for p in s.processes()}
    assert set(cmd) == set(launch.NODES)          # no recorder without --record
    for name, argv in cmd.items():
        assert argv[:3] == [sys.executable, '-m', f'lancelet_ros.nodes.{name}']
        assert argv[argv.index('-r') + 1] == '__ns:=/auv1'
        assert 'vehicle:=lancelet_4jet' in argv
    assert 'use_sim_time:=true' in cmd['estimator_node']
    assert 'drive:=sim' in cmd['plant_node'] and 'use_sim_time:=true' not in cmd['plant_node']
    for name in ('plant_node', 'motor_driver_node'):
        assert {'interface:=socketcan', 'channel:=vcan1'} <= set(cmd[name])
    assert "mission:=''" in cmd['main_control_node'] and 'seed:=3' in cmd['sensor_board_node']
    assert cmd['plant_node'][-1] == 'real_time_factor:=2.0'   # after the shared ones: it wins
    rt = launch.settings_from(_args(realtime=True))
    plant = launch.command(next(p for p in rt.processes() if p.name == 'plant_node'), rt, 'x')
    assert {'drive:=clock', 'use_sim_time:=false'} <= set(plant)


@pytest.mark.parametrize('kw, words', [
    ({'can': 'virtual'}, 'only its own process'),
    ({'can': 'udp_multicast:x'}, "'udp_multicast' is not one of"),
    ({'can': 'socketcan'}, 'needs a channel'),
    ({'can': 'remote:127.0.0.1:5'}, 'ws://'),
    ({'nodes': ['plant_node', 'radar_node']}, 'radar_node'),
    ({'ns': '1auv'}, "'1auv' is not a ROS namespace"),
    ({'param': ['plant_node:step']}, 'NODE:NAME:=VALUE'),
    ({'param': ['radar:x:=1']}, "unknown process 'radar'"),
    ({'duration': 0}, '--duration'),
    ({'vehicle': 'no_such_vehicle'}, 'no_such_vehicle'),
])
def test_bad_arguments_are_named(kw, words):
    with pytest.raises(CommandError, match=re.escape(words)):
        launch.settings_from(_args(**kw))


def test_auto_is_socketcan_where_vcan0_exists_else_a_server():
    from lancelet_ros.canbus.bus import socketcan_available
    choice = launch.parse_can('auto')
    if socketcan_available('vcan0'):
        assert (choice.interface, choice.channel, choice.serve) == ('socketcan', 'vcan0', False)
    else:
        assert (choice.interface, choice.serve) == ('remote', True)
    given = launch.parse_can('remote:ws://127.0.0.1:5000/')
    assert (given.channel, given.serve) == ('ws://127.0.0.1:5000/', False)


STUCK = '''
import faulthandler, signal, time
from lancelet_ros.nodes.run import STACKS_SIGNAL
faulthandler.register(STACKS_SIGNAL, all_threads=True)     # as run_node does
signal.signal(signal.SIGINT, signal.SIG_IGN)
def stuck_in_shutdown():
    print('up', flush=True)
    while True:
        time.sleep(0.05)
stuck_in_shutdown()
'''


def test_a_process_that_does_not_stop_leaves_where_it_hung_in_its_log(tmp_path):
    # a node that outlives its stop timeout is killed, and its log first gets every thread's
    # Python stack: the only trace of a hang that happens once in several runs
    assert launch.STACKS_SIGNAL == run.STACKS_SIGNAL
    stack = launch.Launch(launch.settings_from(_args(nodes=['sensor_board_node'])),
                          str(tmp_path))
    path, log = stack._open_log('sensor_board_node')
    popen = subprocess.Popen([sys.executable, '-c', STUCK], stdout=log,
                             stderr=subprocess.STDOUT)
    stack.running.append(launch.Running('sensor_board_node', popen, path, log))
    deadline = time.monotonic() + 30
    while 'up' not in launch.tail(path):
        assert time.monotonic() < deadline and popen.poll() is None, launch.tail(path)
        time.sleep(0.05)
    codes = stack.stop(timeout=0.5)
    assert stack.killed == ['sensor_board_node']
    assert codes == {'sensor_board_node': -signal.SIGKILL}
    with open(path) as f:
        text = f.read()
    assert 'sensor_board_node did not stop 0.5 s after SIGINT' in text
    assert 'stuck_in_shutdown' in text, text
