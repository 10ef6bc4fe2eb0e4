"""plant_node: truth in the right frames, /clock and truth at their rates on sim time, the
emulated motor board's own watchdog, injected effects, start-up refusal, signals.

The main board is the ROS-free MotorDriver core on a tap bus of the test's own virtual channel,
so these tests do not depend on motor_driver_node.
"""
import contextlib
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
from geometry_msgs.msg import AccelStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from lancelet_ros.canbus import MotorDriver, NodeState
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.plant_node import PlantNode, add_to_graph

STEP_NS = 5_000_000
BEST_EFFORT_DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)


def P(name, value):
    return Parameter(name, value=value)



def can_params(channel):
    return [P('interface', 'virtual'), P('channel', channel)]


class TruthProbe(Node):
    def __init__(self, **kwargs):
        super().__init__('truth_probe', **kwargs)
        self.odom, self.accel, self.water, self.clock, self.diags = [], [], [], [], []
        self.create_subscription(Odometry, 'truth/odom', self.odom.append, BEST_EFFORT_DEEP)
        self.create_subscription(AccelStamped, 'truth/accel', self.accel.append,
                                 BEST_EFFORT_DEEP)
        self.create_subscription(TwistStamped, 'truth/water_velocity', self.water.append,
                                 BEST_EFFORT_DEEP)
        self.create_subscription(Clock, '/clock', self.clock.append,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append,
                                 qos.DIAGNOSTICS)

    def status(self, name):
        for arr in reversed(self.diags):
            for s in arr.status:
                if s.name == name:
                    return s.level, s.message, {kv.key: kv.value for kv in s.values}
        raise AssertionError(f'no diagnostic status {name!r}')


class MainBoard:
    """MotorDriver core on the test's channel, run from the graph's on_tick (sim time)."""

    def __init__(self, channel):
        self.bus = can.Bus(interface='virtual', channel=channel)
        self.driver = MotorDriver(self.bus, n_jets=4)
        self.duty = None

    def on_tick(self, t_ns):
        now = t_ns * 1e-9
        if self.duty is None:
            return              # silent: no commands, no zero frames, no heartbeat
        if t_ns % 20_000_000 == 0:
            self.driver.command(self.duty, now)
        self.driver.tick(now)
        self.driver.poll(now)


def test_pose_is_enu_and_twist_is_body(channel):
    """Yawed to face north (ENU yaw 90 deg), the jets push the vehicle north: position y grows,
    the body-frame twist is forward (x), the acceleration is forward."""
    with Graph() as g:
        plant = add_to_graph(g, parameter_overrides=can_params(channel) + [
            P('initial_depth', 2.0), P('initial_rpy', [0.0, 0.0, math.pi / 2])])
        probe = g.add(TruthProbe)
        main = MainBoard(channel)
        try:
            main.duty = [0.6] * 4
            g.run(3.0, on_tick=main.on_tick)
        finally:
            main.bus.shutdown()
        first, last = probe.odom[0], probe.odom[-1]
        assert first.header.frame_id == 'odom' and first.child_frame_id == 'base_link_truth'
        assert first.pose.pose.position.z == pytest.approx(-2.0, abs=1e-3)
        o = first.pose.pose.orientation
        assert (o.x, o.y, o.z, o.w) == pytest.approx(
            (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)), abs=1e-4)
        p = last.pose.pose.position
        assert p.y > 0.3 and abs(p.x) < 0.1 * p.y           # went north, not east
        tw = last.twist.twist.linear
        assert tw.x > 0.2 and abs(tw.y) < 0.1 * tw.x         # forward in the body frame
        # early in the run the jets accelerate it forward (body x)
        a = probe.accel[60].accel.linear
        assert a.x > 0.1 and probe.accel[60].header.frame_id == 'base_link_truth'
        # no current: the velocity through the water is the body velocity
        w = probe.water[-1].twist.linear
        assert (w.x, w.y, w.z) == pytest.approx((tw.x, tw.y, tw.z), abs=1e-12)
        assert plant.now_ns == 3_000_000_000


def test_injected_current_shows_in_the_water_velocity(channel):
    with Graph() as g:
        add_to_graph(g, parameter_overrides=can_params(channel) + [
            P('inject', ['current=0.2,0,0', 'sensor_bias:depth=0.1'])])
        probe = g.add(TruthProbe)
        g.run(0.02)
        # at rest in an eastward 0.2 m/s current, facing east: the water comes from ahead
        w, v = probe.water[0].twist.linear, probe.odom[0].twist.twist.linear
        assert w.x == pytest.approx(-0.2 + v.x, abs=1e-9)
        assert abs(v.x) < 0.01


def test_clock_and_truth_in_lock_step_at_the_truth_rate(channel):
    with Graph() as g:
        add_to_graph(g, parameter_overrides=can_params(channel) + [P('truth_rate', 100.0)])
        probe = g.add(TruthProbe)
        g.run(2.0)
        stamps = np.array([ns_from_stamp(m.header.stamp) for m in probe.odom])
        # every 2nd 5 ms step: 100 Hz exactly, on the 10 ms grid, 200 messages in 2 s
        assert len(stamps) == 200 and np.all(np.diff(stamps) == 10_000_000)
        assert stamps[-1] == 2_000_000_000
        assert [ns_from_stamp(m.header.stamp) for m in probe.accel] == stamps.tolist()
        clock = [ns_from_stamp(m.clock) for m in probe.clock]
        assert np.all(np.diff(clock) == STEP_NS) and clock[-1] == 2_000_000_000
        level, _, values = probe.status('plant_node: truth/odom rate')
        assert level == b'\x00' and float(values['actual frequency (Hz)']) == pytest.approx(100)


def test_standalone_sim_drive_publishes_clock_and_truth_at_their_rates(channel):
    """drive = sim: the node owns sim time, as in separate processes."""
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    plant = probe = None
    try:
        plant = PlantNode(context=ctx, parameter_overrides=can_params(channel) + [
            P('drive', 'sim'), P('real_time_factor', 5.0)])
        probe = TruthProbe(context=ctx, parameter_overrides=[P('use_sim_time', True)])
        ex.add_node(plant)
        ex.add_node(probe)
        wall0 = time.monotonic()
        deadline = wall0 + 30.0
        while (not probe.clock or ns_from_stamp(probe.clock[-1].clock) < 2_200_000_000) \
                and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - wall0
        clock = np.array([ns_from_stamp(m.clock) for m in probe.clock])
        assert clock[-1] >= 2_200_000_000, 'sim time did not reach 2.2 s within 30 s'
        assert np.all(np.diff(clock) == STEP_NS)          # one step per tick, none lost
        stamps = np.array([ns_from_stamp(m.header.stamp) for m in probe.odom])
        assert np.all(stamps % STEP_NS == 0)
        rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
        assert rate == pytest.approx(200.0, rel=0.05)
        # the /diagnostics of the node's sim clock: truth rate within its 10 % window
        level, _, _values = probe.status('plant_node: truth/odom rate')
        assert level == b'\x00'
        # paced at the real_time_factor asked for: never faster (here also by the test's own
        # wall clock). How close it comes is the machine's speed (about 8 with this probe on a
        # desktop core), a benchmark's business: the bound below only says it reports a pace
        assert clock[-1] * 1e-9 / wall <= 5.0 * 1.1
        rtf = float(probe.status('plant_node: simulation')[2]['real-time factor'])
        assert 0.5 < rtf <= 5.0 * 1.1
    finally:
        for n in (plant, probe):
            if n is not None:
                ex.remove_node(n)
                n.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)


@contextlib.contextmanager
def _spinning():
    """(executor, add) on a context of their own: add(node) puts a node on the executor;
    every added node is removed and destroyed at the end."""
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = []

    def add(make, **kwargs):
        node = make(context=ctx, **kwargs)
        ex.add_node(node)
        nodes.append(node)
        return node
    try:
        yield ex, add
    finally:
        for n in nodes:
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)


def _spin_for(ex, seconds: float) -> None:
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.01)


def test_sim_drive_holds_sim_time_until_its_clock_subscribers_follow(channel):
    """clock_subscribers: sim time stays at 0 until that many nodes subscribe to /clock, so a
    node that joins late (DDS discovery takes a second or more between processes) still sees
    the run from its start."""
    with _spinning() as (ex, add):
        plant = add(PlantNode, parameter_overrides=can_params(channel) + [
            P('drive', 'sim'), P('real_time_factor', 5.0), P('clock_subscribers', 1)])
        _spin_for(ex, 0.5)
        assert plant.steps == 0 and plant.clock.now_ns == 0     # nobody follows yet
        probe = add(TruthProbe, parameter_overrides=[P('use_sim_time', True)])
        deadline = time.monotonic() + 20.0
        while not probe.clock and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert probe.clock, 'sim time did not start with its follower there'
        # the follower's first /clock is from the first steps: it missed nothing
        assert ns_from_stamp(probe.clock[0].clock) <= 10 * STEP_NS


def test_clock_drive_holds_the_plant_until_its_truth_subscribers_have_matched(channel):
    """truth_subscribers: on the wall clock the plant does not step until that many
    subscriptions to truth/odom have matched and the matching has been quiet for
    START_SETTLE s (a DDS publish blocks while new readers are matched: a plant blocked
    ~0.35 s at its start missed the driver's status timeout and stopped the mission), then
    its truth starts at once."""
    from lancelet_ros.nodes.plant_node import START_SETTLE
    with _spinning() as (ex, add):
        plant = add(PlantNode, parameter_overrides=can_params(channel) + [
            P('drive', 'clock'), P('truth_subscribers', 1)])
        _spin_for(ex, 0.5)
        assert plant.steps == 0                                 # nobody listens yet
        probe = add(TruthProbe)
        matched = started = None
        deadline = time.monotonic() + 20.0
        while not probe.odom and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
            if matched is None and plant.odom_pub.get_subscription_count() >= 1:
                matched = time.monotonic()
            if matched is not None and plant.steps == 0:
                started = time.monotonic()
        assert probe.odom, 'the plant did not start with its truth subscriber there'
        assert started - matched >= START_SETTLE - 0.05
        # and then it runs on the wall clock: truth at its rate from there
        n0 = len(probe.odom)
        _spin_for(ex, 0.5)
        assert len(probe.odom) - n0 >= 0.5 * 0.5 * plant.p['truth_rate']


def test_board_watchdog_zeroes_the_jets_when_the_main_board_falls_silent(channel):
    with Graph() as g:
        plant = add_to_graph(g, parameter_overrides=can_params(channel))
        main = MainBoard(channel)
        try:
            main.duty = [0.5] * 4
            g.run(0.5, on_tick=main.on_tick)
            assert plant.board.duties == pytest.approx([0.5] * 4, abs=1e-3)
            assert plant.board.main_state == NodeState.ACTIVE
            main.duty = None                 # last frame at 0.5 s (its tick)
            log = []
            g.run(0.5, on_tick=lambda t: log.append((t * 1e-9, max(plant.board.duties))))
        finally:
            main.bus.shutdown()
        t, duty = np.array(log).T
        t_zero = t[np.argmax(duty == 0.0)]
        # not before the board's 0.2 s watchdog, and within one plant step after it
        assert 0.5 + 0.2 - 1e-9 <= t_zero <= 0.5 + 0.2 + 0.005 + 1e-9
        assert plant.board.state == NodeState.WATCHDOG_STOP


@pytest.mark.parametrize('params, name', [
    ([P('truth_rate', 300.0)], 'truth_rate'),
    ([P('step', 1.0)], 'step'),
    ([P('inject', ['bogus=1'])], 'inject'),
    ([P('inject', ['thrust_loss:jet9=0.5'])], 'inject'),
    ([P('motor_faults', [1, 2])], 'motor_faults'),
    ([P('vehicle', 'remus100')], 'vehicle'),          # one propeller: no motor board
    ([P('initial_rpy', [0.0, 0.0])], 'initial_rpy'),
    ([P('interface', 'udp_multicast')], 'interface'),
])
def test_bad_parameter_refuses_start_up_naming_it(channel, params, name):
    with Graph() as g, pytest.raises(ValueError, match=f"'{name}'"):
        g.add(PlantNode, parameter_overrides=can_params(channel) + params)


def _env():
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_console_node_publishes_clock_and_exits_cleanly_on_a_signal(channel, sig):
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lancelet_ros.nodes.plant_node', '--ros-args', '-p',
         'interface:=virtual', '-p', f'channel:={channel}', '-p', 'real_time_factor:=2.0'],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    node = Node('clock_probe', context=ctx)
    ex.add_node(node)
    got = []
    node.create_subscription(Clock, '/clock', got.append, qos.CLOCK_SUBSCRIPTION)
    try:
        deadline = time.monotonic() + 30.0
        while len(got) < 10 and time.monotonic() < deadline and proc.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert len(got) >= 10, 'plant_node published no /clock within 30 s'
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=15)
        assert proc.returncode == 0, out
        assert 'Traceback' not in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_console_node_with_a_bad_parameter_exits_2_naming_it():
    out = subprocess.run(
        [sys.executable, '-m', 'lancelet_ros.nodes.plant_node', '--ros-args', '-p',
         'interface:=virtual', '-p', 'truth_rate:=300.0'],
        check=False, env=_env(), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "'truth_rate'" in out.stderr and 'Traceback' not in out.stderr


@pytest.mark.parametrize('inject', [[], ['current=0.2,0.1,0']])
def test_plant_steps_and_truth_are_the_vehicles_bit_for_bit(channel, inject):
    """The plant's own stepping (the numba kernel without re-checking its state) is
    Vehicle.step, and its published truth is `truth()`, exactly, under a moving vehicle."""
    from lancelet_ros.model.vehicle import Vehicle
    with Graph() as g:
        plant = add_to_graph(g, parameter_overrides=can_params(channel) + [
            P('initial_depth', 1.0), P('inject', inject)])
        probe = g.add(TruthProbe)
        main = MainBoard(channel)
        reference = Vehicle(plant.vehicle.params)
        steps = []
        integrate = plant._integrate

        def check(x, u, t):
            out = integrate(x, u, t)
            steps.append((out.tobytes(), reference.step(x, u, plant.dt, t).tobytes()))
            return out
        plant._integrate = check
        try:
            main.duty = [0.6, -0.3, 0.5, 0.2]
            g.run(1.0, on_tick=main.on_tick)
        finally:
            main.bus.shutdown()
        assert len(steps) == 200 and all(a == b for a, b in steps)
        tr = plant.truth()
        odom, accel, water = probe.odom[-1], probe.accel[-1], probe.water[-1]
        p, o = odom.pose.pose.position, odom.pose.pose.orientation
        assert [p.x, p.y, p.z, o.w, o.x, o.y, o.z] == \
            tr['position'].tolist() + tr['q'].tolist()
        t, a, w = odom.twist.twist, accel.accel, water.twist
        six = [[v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z]
               for v in (t, a, w)]
        assert six == [tr['nu'].tolist(), tr['nu_dot'].tolist(), tr['nu_r'].tolist()]
        assert abs(tr['nu'][0]) > 0.01 and tr['thrust'].tolist() != [0.0] * 4
        if inject:
            assert six[2] != six[0]          # the water velocity carries the current


def test_a_diverging_plant_reports_it_and_raises(channel):
    from lancelet_ros.model.vehicle import SimulationError
    with Graph() as g:
        plant = add_to_graph(g, parameter_overrides=can_params(channel))
        plant.u[0] = math.nan
        with pytest.raises(SimulationError, match='non-finite input'):
            plant._integrate(plant.x, plant.u, 0.0)
        status = plant.diag.collect().status[0]       # the node's own status
        assert status.level == b'\x02'
        assert status.message.startswith('simulation diverged: non-finite input at t = 0 s')


@pytest.mark.parametrize('setup_s', [0.05, 0.4])
def test_wall_clock_plant_steps_on_its_timers_schedule(channel, setup_s):
    """On the wall clock the truth is stamped on the driver timer's schedule (rcl keeps the
    timer on it), whatever the set-up took before the first step: short (the plant used to
    integrate from its construction time, at another phase) or long (a jump)."""
    with Graph(sim_time=False) as g:
        plant = add_to_graph(g, parameter_overrides=can_params(channel))
        probe = g.add(TruthProbe)
        timer = next(t for t in plant.timers if t.timer_period_ns == STEP_NS)
        time.sleep(setup_s)
        g.run(0.3)
        phase = (plant.get_clock().now().nanoseconds + timer.time_until_next_call()) % STEP_NS
        stamps = [ns_from_stamp(m.header.stamp) for m in probe.odom]
    assert len(stamps) > 20
    # the same phase to a few microseconds (two clock reads apart)
    assert all(min((s - phase) % STEP_NS, (phase - s) % STEP_NS) < 50_000 for s in stamps)
