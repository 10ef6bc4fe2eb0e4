"""main_control_node: the closed-loop dive through the whole node stack, setpoint refusal on
/diagnostics, the stale-estimate failsafe, motor faults, services and start-up refusals.

Launch-free: one private Context per test (nodes/graph.py), sim time in lock step.
"""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray
from std_srvs.srv import Trigger

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import stamp_from_ns
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.main_control_node import MainControlNode
from lancelet_ros.nodes.stack import build_stack

NAME = 'main_control_node'


def P(name, value):
    return Parameter(name, value=value)


class Probe(Node):
    """Publishes a level estimate at 100 Hz while `estimating` (the graph's driver): the water
    velocity first (0.3 m/s, while `water`), then the odometry of the same stamp, as
    estimator_node does; setpoints on request; records motor/duty and /diagnostics."""

    def __init__(self, depth=1.0, **kwargs):
        super().__init__('probe', **kwargs)
        self.depth = depth
        self.estimating = True
        self.water = True
        self.duty, self.diags = [], []
        self.est_pub = self.create_publisher(Odometry, 'estimate/odom', qos.SENSOR_PUBLISHER)
        self.water_pub = self.create_publisher(TwistWithCovarianceStamped,
                                               'estimate/water_velocity', qos.SENSOR_PUBLISHER)
        self.sp_pub = {f: self.create_publisher(Float64, f'setpoint/{f}', qos.RELIABLE)
                       for f in ('depth', 'pitch', 'heading', 'speed')}
        self.faults_pub = self.create_publisher(UInt8MultiArray, 'motor/faults', qos.RELIABLE)
        self.create_subscription(Float64MultiArray, 'motor/duty',
                                 lambda m: self.duty.append((self.now(), list(m.data))),
                                 qos.RELIABLE)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append,
                                 qos.DIAGNOSTICS)

    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def step(self, t_ns):
        if not self.estimating or t_ns % 10_000_000:
            return
        if self.water:
            w = TwistWithCovarianceStamped()
            w.header.stamp = stamp_from_ns(t_ns)
            w.twist.twist.linear.x = 0.3
            self.water_pub.publish(w)
        m = Odometry()
        m.header.stamp = stamp_from_ns(t_ns)
        m.pose.pose.position.z = -self.depth
        m.pose.pose.orientation.w = 1.0
        self.est_pub.publish(m)

    def setpoint(self, field, value):
        self.sp_pub[field].publish(Float64(data=float(value)))

    def status(self, task='status'):
        """(level, message, values) of the newest `main_control_node: <task>`."""
        for arr in reversed(self.diags):
            for s in arr.status:
                if s.name == f'{NAME}: {task}':
                    return s.level, s.message, {kv.key: kv.value for kv in s.values}
        raise AssertionError(f'no diagnostic status {NAME}: {task}')

    def statuses(self, task='status'):
        return [(s.level, s.message, {kv.key: kv.value for kv in s.values})
                for arr in self.diags for s in arr.status if s.name == f'{NAME}: {task}']


def _graph_with_probe(**params):
    g = Graph()
    probe = g.add(Probe)
    overrides = [P('mission', ''), P('diagnostics_period', 0.1)] + \
        [P(k, v) for k, v in params.items()]
    control = g.add(MainControlNode, parameter_overrides=overrides)
    g.set_driver(probe, probe.step, 0.005)
    return g, probe, control


def test_closed_loop_dive_through_the_node_stack_reaches_and_holds_1m():
    """Plant, sensor board, estimator, main control and motor driver over CAN: setpoints on the
    topics (1 m, heading 0, 0.3 m/s) from a probe at 2 Hz. The vehicle starts at the surface.

    Tolerance: over the last 15 s of a 45 s run the TRUE depth stays within 5 cm of 1 m and its
    mean within 2 cm. The same loop fed with the true state holds 3 cm (test_control_main); the
    stack adds the estimate's error (static-port noise and bias walk, the port offset removed
    with the estimated attitude). 5 cm is under the hull's 7 cm diameter: the vehicle holds its
    own depth band."""
    with Graph(fast_clock=True) as g:
        stack = build_stack(g, mission='')
        probe = g.add(Probe)
        probe.estimating = False          # the stack's estimator is the only one

        def tick(t_ns):
            if t_ns % 500_000_000 == 0:
                probe.setpoint('depth', 1.0)
                probe.setpoint('heading', 0.0)
                probe.setpoint('speed', 0.3)
            if t_ns % 50_000_000 == 0:
                log.append((t_ns * 1e-9, -stack.plant.x[2]))
        log = []
        g.run(45.0, on_tick=tick)
        st = stack.main_control.control_status
        assert st.mode == 'external' and not st.failsafe.tripped, st.message
        t, depth = np.array(log).T
        late = depth[t >= 30.0]
        assert depth.max() < 1.25                     # no runaway overshoot on the way down
        assert np.all(np.abs(late - 1.0) < 0.05), (late.min(), late.max())
        assert late.mean() == pytest.approx(1.0, abs=0.02)
        # the duty reached the pumps over CAN: commands at the loop rate, none malformed
        s = stack.motor_driver.driver.stats
        assert s['tx_commands'] > 0.9 * 45.0 * 50.0
        assert stack.plant.board.stats['rx_commands'] >= s['tx_commands'] - 1


@pytest.mark.parametrize('field, value, words', [
    ('depth', math.nan, 'finite'),
    ('speed', 9.0, 'speed must be in'),
    ('depth', -0.5, 'depth must be in'),
])
def test_nan_or_out_of_range_setpoint_is_refused_and_reported(field, value, words):
    g, probe, control = _graph_with_probe()
    with g:
        g.run(0.5)
        probe.setpoint('depth', 1.5)           # 0.5 m deeper than the estimate
        probe.setpoint('speed', 0.3)
        g.run(0.5)
        probe.setpoint(field, value)
        g.run(0.3)
        # the refusal is on /diagnostics: WARN naming the topic, the value and the reason
        refused = [s for s in probe.statuses() if s[0] == b'\x01' and words in s[1]]
        assert refused, probe.statuses()[-3:]
        _level, message, values = refused[0]
        assert f'setpoint/{field}' in message
        assert values['setpoints_refused'] == '1'
        assert f'setpoint/{field}' in values['last_refused_setpoint']
        # the last valid setpoint stays in force, the loop keeps steering by it
        _lv, _msg, ctl = probe.status('control')
        assert float(ctl['setpoint_depth']) == pytest.approx(1.5)
        assert float(ctl['setpoint_speed']) == pytest.approx(0.3)
        assert control.control_status.mode == 'external'
        assert not control.control_status.failsafe.tripped
        assert any(abs(d) > 0 for d in probe.duty[-1][1])


def test_stale_estimate_stops_the_motors_and_says_why():
    g, probe, _control = _graph_with_probe()
    with g:
        g.run(0.3)
        probe.setpoint('depth', 1.5)           # 0.5 m too shallow: the jets push
        probe.setpoint('speed', 0.3)
        g.run(1.0)
        assert any(abs(d) > 0.05 for d in probe.duty[-1][1])
        probe.estimating = False               # the estimator dies at t = 1.3 s
        t_lost = probe.now()
        for _ in range(4):                     # the setpoints keep coming
            probe.setpoint('depth', 1.5)
            probe.setpoint('speed', 0.3)
            g.run(0.25)
        # estimate_timeout 0.5 s: from then on every duty is zero
        after = [d for t, d in probe.duty if t >= t_lost + 0.5 + 0.02]
        assert after and all(all(x == 0.0 for x in d) for d in after)
        before = [d for t, d in probe.duty if t < t_lost + 0.5 - 0.02]
        assert any(abs(x) > 0.05 for x in before[-1])
        level, message, values = probe.status()
        assert level == b'\x02'
        assert 'estimate stale' in message and 'all stop' in message
        assert values['failsafe'] == 'stale_estimate'
        assert 'timeout 0.500 s' in values['failsafe_reason']


def test_speed_comes_from_the_water_velocity_and_its_loss_trips_the_failsafe():
    g, probe, control = _graph_with_probe()
    with g:
        g.run(0.3)
        probe.setpoint('depth', 1.0)
        probe.setpoint('speed', 0.3)
        g.run(0.5)
        # the odometry carries no speed: the loop's is the water velocity's 0.3 m/s
        assert control.estimate.speed == 0.3
        assert not control.control_status.failsafe.tripped
        probe.water = False                    # the pitot goes stale at t = 0.8 s
        t_lost = probe.now()
        for _ in range(4):
            probe.setpoint('depth', 1.0)
            probe.setpoint('speed', 0.3)
            g.run(0.25)
        # the speed of an odometry more than estimate_timeout (0.5 s) after the last water
        # velocity is unknown: the NaN failsafe names it
        st = control.control_status
        assert st.failsafe.code == 'nan_estimate' and 'speed' in st.failsafe.reason, \
            st.failsafe.reason
        assert t_lost + 0.5 - 0.02 <= st.failsafe.since <= t_lost + 0.5 + 0.05
        after = [d for t, d in probe.duty if t >= st.failsafe.since + 0.02]
        assert after and all(all(x == 0.0 for x in d) for d in after)


def test_motor_fault_trips_the_failsafe_and_reset_clears_it():
    g, probe, control = _graph_with_probe()
    with g:
        g.run(0.3)
        probe.setpoint('depth', 1.5)
        g.run(0.5)
        probe.faults_pub.publish(UInt8MultiArray(data=[0, 8, 0, 0]))    # jet2 STALL
        g.run(0.3)
        level, message, values = probe.status()
        assert level == b'\x02' and 'motor fault' in message and 'jet2' in message
        assert values['failsafe'] == 'motor_fault'
        assert all(x == 0.0 for x in probe.duty[-1][1])
        # a mission cannot start while the failsafe is latched; reset clears it (fault gone)
        client = probe.create_client(Trigger, 'control/start_mission')
        fut = client.call_async(Trigger.Request())
        assert g.spin_until(fut.done, 5.0)
        assert not fut.result().success and 'no mission' in fut.result().message
        probe.faults_pub.publish(UInt8MultiArray(data=[0, 0, 0, 0]))
        client = probe.create_client(Trigger, 'control/reset_failsafe')
        fut = client.call_async(Trigger.Request())
        assert g.spin_until(fut.done, 5.0)
        assert fut.result().success and 'motor_fault cleared' in fut.result().message
        g.run(0.3)
        assert control.control_status.mode == 'idle'
        assert not control.control_status.failsafe.tripped


@pytest.mark.parametrize('overrides, words', [
    ({'max_depth': 4.0}, "'max_depth'"),
    ({'mission': 'no_such_mission'}, "'mission'"),
    ({'vehicle': 'no_such_vehicle'}, "'vehicle'"),
    ({'rate': 0.0}, "'rate'"),
])
def test_bad_parameter_refuses_start_up_naming_it(overrides, words):
    with Graph() as g, pytest.raises(ValueError, match=words):
        g.add(MainControlNode, parameter_overrides=[P(k, v) for k, v in overrides.items()])
