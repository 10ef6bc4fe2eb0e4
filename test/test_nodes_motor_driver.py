"""motor_driver_node against plant_node over a virtual CAN bus, in one process on sim time.

Each test runs a private Context (lancelet_ros.nodes.graph.Graph: the nodes plus a probe node
in one executor, lock step on sim time) and its own virtual CAN channel. The probe plays
main_control_node: it publishes motor/duty at 50 Hz while `probe.duty` is set.
"""
import math
import os
import signal
import subprocess
import sys
import time

import can
import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, UInt8MultiArray

from lancelet_ros.canbus import Fault, Protocol
from lancelet_ros.canbus.protocol import CommandFrame, frame_checksum
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.motor_driver_node import STATUS_LOST, MotorDriverNode
from lancelet_ros.nodes.plant_node import add_to_graph
from lancelet_ros.paths import vehicle_path

VEHICLE = load_vehicle(vehicle_path('lancelet_4jet'))
TAU = VEHICLE.thrusters[0].time_constant        # s, pump lag of the vehicle file
DEADBAND = VEHICLE.thrusters[0].deadband
DUTY_RES = Protocol().duty_resolution
CMD_PERIOD = 0.02                                 # s, 50 Hz command rate (the DBC's)
STEP = 0.005                                      # s, plant step = graph tick


def P(name, value):
    return Parameter(name, value=value)



def can_params(channel):
    return [P('interface', 'virtual'), P('channel', channel)]


class Probe(Node):
    """Stands in for main_control_node and watches the driver's outputs."""

    def __init__(self, **kwargs):
        super().__init__('probe', **kwargs)
        self.duty = None
        self.state, self.faults, self.jets, self.diags = [], [], [], []
        self.pub = self.create_publisher(Float64MultiArray, 'motor/duty', qos.RELIABLE)
        self.create_subscription(JointState, 'motor/state', self.state.append,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(UInt8MultiArray, 'motor/faults', self.faults.append,
                                 qos.RELIABLE)
        self.create_subscription(JointState, 'truth/jets', self.jets.append,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append,
                                 qos.DIAGNOSTICS)
        self.create_timer(CMD_PERIOD, self.timer_callback)

    def timer_callback(self):
        if self.duty is not None:
            self.publish(self.duty)

    def publish(self, duty):
        self.last_pub = self.get_clock().now().nanoseconds * 1e-9
        self.pub.publish(Float64MultiArray(data=[float(d) for d in duty]))

    def status(self, name):
        """(level, message, values) of the latest status called `name`."""
        for arr in reversed(self.diags):
            for s in arr.status:
                if s.name == name:
                    return s.level, s.message, {kv.key: kv.value for kv in s.values}
        raise AssertionError(f'no diagnostic status {name!r} among '
                             f'{sorted({s.name for a in self.diags for s in a.status})}')


def make_graph(channel, plant_params=(), driver_params=()):
    g = Graph()
    plant = add_to_graph(g, parameter_overrides=can_params(channel) + list(plant_params))
    driver = g.add(MotorDriverNode, parameter_overrides=can_params(channel)
                   + list(driver_params))
    probe = g.add(Probe)
    return g, plant, driver, probe


def static_thrust_by_hand(duty):
    """Static thrust [N] of a lancelet_4jet jet at a forward duty, from the file's curve."""
    t = VEHICLE.thrusters[0]
    c = t.curve_forward
    d = c[0, 0] + (duty - t.deadband) * (1.0 - c[0, 0]) / (1.0 - t.deadband)
    return float(np.interp(d, c[:, 0], c[:, 1])) * t.gain


def test_duty_reaches_the_pumps_and_status_comes_back(channel):
    g, plant, driver, probe = make_graph(channel)
    try:
        duty = [0.5, 0.5, -0.5, 0.25]
        probe.duty = duty
        speeds = []   # (t, jet1 pump speed rpm) at each tick, from the plant's truth
        g.run(2.0, on_tick=lambda t: speeds.append((t * 1e-9, plant.speed_rpm[0])))
        # the board applies the commanded duty, to the 1/2000 resolution of the frame
        assert plant.board.duties == pytest.approx(duty, abs=DUTY_RES)
        assert not plant.board.watchdog_tripped
        # pump lag: the level follows 1 - exp(-t / tau) after the first frame (one command
        # period + one plant step after t = 0 at most), speed = 10000 rpm * level
        t, rpm = np.array(speeds).T
        on = t[np.argmax(rpm > 0)]
        start = on + TAU * math.log(1.0 - DEADBAND / 0.5)   # when the level left 0
        assert 0.0 <= start <= CMD_PERIOD + 2 * STEP
        k = np.searchsorted(t, start + TAU)
        assert rpm[k] / 5000.0 == pytest.approx(1.0 - math.exp(-1.0), abs=0.05)
        # steady state after 13 time constants: status frames give 5000 rpm and the current of
        # the jet power 0.5 F0 V_j at 30 % efficiency from 7.4 V (docs of pump_readings)
        last = probe.state[-1]
        assert list(last.name) == ['jet1', 'jet2', 'jet3', 'jet4']
        assert last.velocity[0] == pytest.approx(5000 * 2 * math.pi / 60, abs=0.2)
        assert last.velocity[2] == pytest.approx(-5000 * 2 * math.pi / 60, abs=0.2)
        F0 = static_thrust_by_hand(0.5)
        Vj = math.sqrt(F0 / (1000.0 * VEHICLE.thrusters[0].nozzle_area))
        # JointState.effort means thrust (N) on every topic: the board measures current, which
        # goes to /diagnostics, not into effort
        assert list(last.effort) == []
        current = driver.driver.motor_state[0].current_a
        assert current == pytest.approx(0.5 * F0 * Vj / (0.3 * 7.4), abs=0.011)
        assert driver.diag.collect().status[0].hardware_id == 'motor_board'
        # the plant's thrust responds: forward jets push forward (less than static: inflow),
        # the reversed one pulls
        jets = probe.jets[-1]
        assert 0.7 * F0 < jets.effort[0] <= F0 and jets.effort[2] < 0.0
        # status at the DBC's 50 Hz, in lock step: one JointState per 20 ms of sim time
        n_late = sum(ns_from_stamp(m.header.stamp) > 1_000_000_000 for m in probe.state)
        assert n_late == pytest.approx(50, abs=1)
        assert all(not any(m.data) for m in probe.faults)
        level, _message, values = probe.status('motor_driver_node: status')
        assert level == b'\x00' and int(values['duty_accepted']) >= 99
        assert probe.status('motor_driver_node: CAN command frames rate')[0] == b'\x00'
    finally:
        g.shutdown()


def test_losing_commands_stops_the_motors_within_the_watchdog_time(channel):
    # the board's own watchdog is set long, so it is the driver node that stops the motors
    g, plant, driver, probe = make_graph(channel, [P('board_watchdog_timeout', 5.0)])
    try:
        probe.duty = [0.6, 0.6, 0.6, 0.6]
        g.run(1.0)
        assert plant.board.duties == pytest.approx([0.6] * 4, abs=DUTY_RES)
        t_last = probe.last_pub      # sim time of the last duty message
        probe.duty = None
        log = []
        g.run(1.5, on_tick=lambda t: log.append((t * 1e-9, max(plant.board.duties),
                                                 max(abs(plant.thrust)))))
        t, duty, thrust = np.array(log).T
        t_zero = t[np.argmax(duty == 0.0)]
        # not before the watchdog time, and within it plus one bus tick and one plant step
        assert t_last + 0.2 - 1e-9 <= t_zero <= t_last + 0.2 + CMD_PERIOD + STEP + 1e-9
        # zero thrust once the lagged level has decayed into the deadband: 0.6 e^(-t/tau) <=
        # deadband
        t_thrust = t[np.argmax(thrust == 0.0)]
        assert thrust[-1] == 0.0
        assert t_thrust <= t_zero + TAU * math.log(0.6 / DEADBAND) + 2 * STEP
        assert driver.driver.watchdog_active
        level, message, _values = probe.status('motor_driver_node: status')
        assert 'watchdog' in message and level == b'\x01'
        assert probe.state[-1].velocity.tolist() == [0.0] * 4
        # commands again: the motors restart
        probe.duty = [0.3] * 4
        g.run(0.1)
        assert plant.board.duties == pytest.approx([0.3] * 4, abs=DUTY_RES)
    finally:
        g.shutdown()


def test_nan_out_of_range_and_wrong_length_duties_are_refused_and_reported(channel):
    g, plant, driver, probe = make_graph(channel)
    tap = can.Bus(interface='virtual', channel=channel)
    proto = Protocol()
    try:
        probe.duty = [0.3] * 4
        g.run(0.5)
        while tap.recv(timeout=0) is not None:
            pass
        bad = [[math.nan, 0.3, 0.3, 0.3], [0.3, 1.5, 0.3, 0.3], [0.3, 0.3, -math.inf, 0.3],
               [0.3, 0.3, 0.3]]
        applied = []
        for duty in bad:
            probe.publish(duty)
            g.run(0.1, on_tick=lambda t: applied.append(plant.board.duties))
        # the board kept the last good duty throughout; no frame carried anything else
        assert all(d == pytest.approx([0.3] * 4, abs=DUTY_RES) for d in applied)
        duties_on_bus = []
        while (msg := tap.recv(timeout=0)) is not None:
            frame = proto.decode(msg)
            if isinstance(frame, CommandFrame):
                duties_on_bus.append(frame.duties)
        assert len(duties_on_bus) >= 19
        assert all(d == pytest.approx([0.3] * 4, abs=DUTY_RES) for d in duties_on_bus)
        g.run(1.0)   # next /diagnostics
        _level, message, values = probe.status('motor_driver_node: status')
        assert values['duty_refused'] == '4'
        assert 'refused motor/duty' in message and 'expected 4 duties' in message
        assert not driver.driver.watchdog_active
    finally:
        tap.shutdown()
        g.shutdown()


def test_burst_of_malformed_frames_is_counted_and_the_loop_goes_on(channel):
    g, plant, _driver, probe = make_graph(channel)
    tap = can.Bus(interface='virtual', channel=channel)
    proto = Protocol()
    try:
        probe.duty = [0.4] * 4
        g.run(1.0)
        n_state = len(probe.state)
        sid = proto.status_ids[1]
        good = proto.encode_status(1, 1000.0, 1.0, 7.4, counter=0)
        bad_crc = bytearray(good.data)
        bad_crc[-1] ^= 0xFF
        burst = []
        for _ in range(100):
            burst.append(can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False))
            burst.append(can.Message(arbitration_id=sid, data=bytes(good.data[:5]),
                                     is_extended_id=False))
            burst.append(can.Message(arbitration_id=sid, data=bytes(bad_crc),
                                     is_extended_id=False))
        for msg in burst:
            tap.send(msg)
        assert frame_checksum(sid, bytes(bad_crc[:-1])) != bad_crc[-1]
        g.run(2.0)
        _, message, values = probe.status('motor_driver_node: CAN link')
        assert values['rx_unknown_id'] == '100'
        assert values['rx_length'] == '100'
        assert values['rx_checksum'] == '100'
        assert values['rx_malformed'] == '300'
        assert 'malformed' in message
        # the loop went on: status at 50 Hz, duty still applied, no fault from the junk
        assert len(probe.state) - n_state == pytest.approx(100, abs=2)
        assert plant.board.duties == pytest.approx([0.4] * 4, abs=DUTY_RES)
        assert probe.state[-1].velocity[1] == pytest.approx(4000 * 2 * math.pi / 60, abs=0.2)
        assert not any(probe.faults[-1].data)
    finally:
        tap.shutdown()
        g.shutdown()


def test_bus_error_is_reported_and_the_bus_reopened(channel):
    g, plant, driver, probe = make_graph(channel, driver_params=[P('reopen_backoff', 0.2)])
    try:
        probe.duty = [0.4] * 4
        g.run(0.5)
        driver.bus.bus.shutdown()     # the interface goes away under the node
        g.run(0.1)
        assert not driver.bus.up
        g.run(1.5)
        s = driver.driver.stats
        assert s['bus_downs'] >= 1 and s['bus_reopens'] >= 1 and driver.bus.up
        assert 'closed bus' in s['bus_last_error']
        n = len(probe.state)
        g.run(0.5)
        assert len(probe.state) - n == pytest.approx(25, abs=1)   # status flows again
        assert plant.board.duties == pytest.approx([0.4] * 4, abs=DUTY_RES)
        _, _, values = probe.status('motor_driver_node: CAN link')
        assert int(values['bus_reopens']) >= 1
    finally:
        g.shutdown()


def test_motor_fault_and_lost_status_are_published_for_the_failsafe(channel):
    stall = int(Fault.STALL)
    g, plant, _driver, probe = make_graph(channel, [P('motor_faults', [0, stall, 0, 0])])
    try:
        probe.duty = [0.5] * 4
        g.run(1.0)
        assert list(probe.faults[-1].data) == [0, int(Fault.STALL), 0, 0]
        assert plant.thrust[1] == 0.0 and plant.thrust[0] > 0.0   # a faulted jet is cut
        level, message, _ = probe.status('motor_driver_node: status')
        assert level == b'\x02' and 'jet2: STALL' in message
        # the board goes silent: every jet is reported lost after status_timeout (0.1 s)
        plant.bus.shutdown()
        g.run(0.2)
        assert all(b & STATUS_LOST for b in probe.faults[-1].data)
    finally:
        g.shutdown()


@pytest.mark.parametrize('params, name', [
    ([P('n_jets', 3)], 'n_jets'),
    ([P('watchdog_timeout', -1.0)], 'watchdog_timeout'),
    ([P('interface', 'udp_multicast')], 'interface'),
    ([P('vehicle', 'no_such_vehicle')], 'vehicle'),
    ([P('jet_names', ['a', 'b'])], 'jet_names'),
    ([P('reopen_backoff', 5.0), P('reopen_backoff_max', 1.0)], 'reopen_backoff_max'),
])
def test_bad_parameter_refuses_start_up_naming_it(channel, params, name):
    with Graph() as g, pytest.raises(ValueError, match=f"'{name}'"):
        g.add(MotorDriverNode, parameter_overrides=can_params(channel) + params)



def test_console_node_runs_and_exits_cleanly_on_sigint(channel):
    """The console entry point: up (its /diagnostics arrive), then exit 0 on SIGINT."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lancelet_ros.nodes.motor_driver_node', '--ros-args', '-p',
         'interface:=virtual', '-p', f'channel:={channel}', '-p', 'diagnostics_period:=0.2',
         '-p', 'use_sim_time:=false'],      # alone: no /clock, so the wall clock
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    node = Node('diag_probe', context=ctx)
    ex.add_node(node)
    got = []
    node.create_subscription(DiagnosticArray, '/diagnostics', got.append, qos.DIAGNOSTICS)
    try:
        deadline = time.monotonic() + 30.0
        while not got and time.monotonic() < deadline and proc.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert got, 'motor_driver_node published no /diagnostics within 30 s'
        names = {s.name for s in got[0].status}
        assert {'motor_driver_node: status', 'motor_driver_node: CAN link'} <= names
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
        assert proc.returncode == 0, out
        assert 'Traceback' not in out
        # a virtual bus in a process of its own has no peer: the node says so
        assert "CAN interface 'virtual'" in out and 'reaches only nodes in this process' in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_a_loop_at_the_command_rate_is_not_held_for_the_next_bus_tick(channel):
    """Duties at 50 Hz 5 ms after each bus tick and, once, an extra one 5 ms after a regular
    one (the rate limit holds it): the held duty goes out half a period after the last frame,
    and the loop's duties go out at once again (they used to wait for the bus tick from
    then on, 15 ms each); a loop twice as fast is held to two frames a command period."""
    g, _plant, driver, probe = make_graph(channel)
    sent, held = [], []
    command, callback = driver._command, driver.duty_callback

    def counting(duties, now):
        sent.append(now)
        return command(duties, now)

    def on_duty(msg):
        callback(msg)
        if driver._pending is not None:
            held.append(driver.get_clock().now().nanoseconds * 1e-9)
    driver._command = counting
    next(s for s in driver.subscriptions if s.topic_name == '/motor/duty').callback = on_duty
    period_ns = round(CMD_PERIOD * 1e9)
    try:
        g.run(0.5)                      # no duty yet: the watchdog sends zero frames

        def loop(t_ns):
            if t_ns % period_ns == 5_000_000 or t_ns == 700_000_000 + 10_000_000:
                probe.publish([0.3, 0.3, 0.3, 0.3])
        g.run(1.0, on_tick=loop)
        assert held == [pytest.approx(0.71)]
        # the held duty half a period after the frame before it, the loop's next one at once
        assert [round(t, 6) for t in sent if 0.7 < t < 0.75] == [0.705, 0.715, 0.725, 0.745]
        late = [t for t in sent if t > 0.8]
        assert len(late) == 35 and all(round(t * 1000) % 20 == 5 for t in late)

        def fast(t_ns):
            if t_ns % (period_ns // 2) == 5_000_000:
                probe.publish([0.2, 0.2, 0.2, 0.2])
        sent.clear()
        g.run(1.0, on_tick=fast)
        # 100 duties in 1 s: at most two frames in any command period, none closer than
        # half a period
        times = np.array(sent)
        assert 50 <= len(times) <= 101
        assert min(np.diff(times)) >= 0.5 * CMD_PERIOD - 1e-9
    finally:
        g.shutdown()
