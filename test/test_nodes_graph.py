"""The in-process graph: timers on sim time fire at the sim rate, runs are deterministic,
derived messages keep their source stamp, discovery problems are named, signals stop a run."""
import os
import signal
import time

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp, stamp_from_ns
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.simtime import ClockPublisher, now_stamp


class Ticker(Node):
    """A node with a 100 Hz timer on its own clock."""

    def __init__(self, **kwargs):
        super().__init__('ticker', **kwargs)
        self.fired_ns = []
        self.create_timer(0.01, lambda: self.fired_ns.append(
            self.get_clock().now().nanoseconds))


def test_sim_timer_fires_at_sim_rate_faster_than_wall_clock():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        ticker = g.add(Ticker)
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        stats = g.run(10.0)
        # 10 s at 100 Hz: 1000 firings, each exactly on a 10 ms boundary of sim time
        assert len(ticker.fired_ns) == 1000
        assert np.all(np.diff(ticker.fired_ns) == 10_000_000)
        assert ticker.get_clock().now().nanoseconds == 10_000_000_000
        assert stats.sim_s == pytest.approx(10.0)
        assert stats.wall_s < 10.0  # the point of sim time: not tied to the wall clock


class Plant(Node):
    """Stands in for the plant: a deterministic pseudo-random 'depth' stamped with sim time."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        self.rng = np.random.default_rng(7)
        self.truth = {}
        self.pub = self.create_publisher(Odometry, 'truth', qos.SENSOR)

    def step(self, t_ns):
        z = float(self.rng.normal())
        self.truth[t_ns] = z
        m = Odometry()
        m.header.stamp = stamp_from_ns(t_ns)
        m.pose.pose.position.z = z
        self.pub.publish(m)


class Sensor(Node):
    """Samples the latest truth at 200 Hz on its timer and stamps the sample with sim time."""

    def __init__(self, **kwargs):
        super().__init__('sensor', **kwargs)
        self.latest = None
        self.create_subscription(Odometry, 'truth', self.truth_callback, qos.SENSOR)
        self.pub = self.create_publisher(Imu, 'imu/data_raw', qos.SENSOR)
        self.create_timer(0.005, self.sample_callback)

    def truth_callback(self, msg):
        self.latest = msg

    def sample_callback(self):
        if self.latest is None:
            return
        m = Imu()
        m.header.stamp = now_stamp(self)
        m.linear_acceleration.z = self.latest.pose.pose.position.z
        self.pub.publish(m)


class Filter(Node):
    """A derived message that keeps the stamp of its source sample."""

    def __init__(self, **kwargs):
        super().__init__('filter', **kwargs)
        self.create_subscription(Imu, 'imu/data_raw', self.imu_callback, qos.SENSOR)
        self.pub = self.create_publisher(Imu, 'imu/data', qos.SENSOR)

    def imu_callback(self, msg):
        out = Imu(header=msg.header)
        out.linear_acceleration.z = 2.0 * msg.linear_acceleration.z
        self.pub.publish(out)


class Probe(Node):
    def __init__(self, **kwargs):
        super().__init__('probe', **kwargs)
        self.got = []
        self.create_subscription(Imu, 'imu/data', lambda m: self.got.append(
            (ns_from_stamp(m.header.stamp), m.linear_acceleration.z)), qos.SENSOR)


def run_pipeline(fast_clock):
    with Graph(fast_clock=fast_clock) as g:
        plant = g.add(Plant)
        g.add(Sensor)
        g.add(Filter)
        probe = g.add(Probe)
        g.set_driver(plant, plant.step, period=0.005)
        g.run(2.0)
        return plant.truth, probe.got


def test_pipeline_is_deterministic_and_keeps_source_stamps():
    truth, got = run_pipeline(fast_clock=False)
    # every 5 ms tick produced a sample; the sample at t is the truth published for t (the
    # sensor's timer at t runs after the state at t was delivered), and the derived message
    # carries the sample's stamp
    assert len(got) == 400
    for t_ns, value in got:
        assert value == 2.0 * truth[t_ns]
    truth_fast, got_fast = run_pipeline(fast_clock=True)
    assert got_fast == got  # same messages, bit for bit, with /clock fed in directly
    assert truth_fast == truth


def test_realtime_mode_steps_on_the_wall_clock():
    with Graph(sim_time=False) as g:
        driver = g.add(Node, 'driver')
        stamps = []
        g.set_driver(driver, stamps.append, period=0.01)
        w0 = time.time_ns()
        stats = g.run(0.5)
        assert not driver.get_parameter('use_sim_time').value
        assert stats.wall_s == pytest.approx(0.5, abs=0.1)
        # ~50 steps at 100 Hz (a loaded CI core may miss a few), stamped with wall time
        assert 30 <= len(stamps) <= 52
        assert w0 <= stamps[0] <= stamps[-1] <= time.time_ns()


def test_discovery_names_a_qos_mismatch():
    with Graph() as g:
        pub_node = g.add(Node, 'talker')
        sub_node = g.add(Node, 'listener')
        pub_node.create_publisher(Imu, 'imu/data_raw', qos.SENSOR)
        # a reliable subscription never matches a best-effort publisher
        sub_node.create_subscription(Imu, 'imu/data_raw', lambda m: None,
                                     QoSProfile(depth=10,
                                                reliability=ReliabilityPolicy.RELIABLE))
        with pytest.raises(RuntimeError, match='imu/data_raw'):
            g.wait_for_discovery(timeout=0.5)


def test_signal_stops_the_run_after_the_current_tick():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        g.set_driver(driver, lambda t_ns: None, period=0.01)
        ticks = []

        def on_tick(t_ns):
            ticks.append(t_ns)
            if len(ticks) == 10:
                os.kill(os.getpid(), signal.SIGTERM)

        stats = g.run(100.0, on_tick=on_tick)
        assert stats.stopped_by == 'signal'
        assert stats.ticks == 10
        assert stats.sim_s == pytest.approx(0.1)


def test_sim_clock_refuses_to_go_backwards():
    with Graph() as g:
        node = g.add(Node, 'driver')
        clock = ClockPublisher(node, start_ns=1_000)
        clock.publish(2_000)
        assert node.get_clock().now().nanoseconds == 2_000
        with pytest.raises(ValueError, match='backwards'):
            clock.publish(1_500)
