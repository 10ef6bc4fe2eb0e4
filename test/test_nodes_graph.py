"""The in-process graph: timers on sim time fire at the sim rate, once per period; runs are
deterministic and the lock-step dispatcher gives the executor's messages; derived messages keep
their source stamp; entities created mid-run and messages or service calls from outside the
graph are served; discovery problems are named; signals stop a run."""
import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Imu
from std_msgs.msg import Header

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp, stamp_from_ns
from lancelet_ros.nodes.diagnostics import OK, WARN, Diagnostics
from lancelet_ros.nodes.graph import Graph, GraphRunError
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


class Plant(Node):
    """Stands in for the plant: a deterministic pseudo-random 'depth' stamped with sim time."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        self.rng = np.random.default_rng(7)
        self.truth = {}
        self.pub = self.create_publisher(Odometry, 'truth', qos.SENSOR_PUBLISHER)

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
        self.create_subscription(Odometry, 'truth', self.truth_callback, qos.SENSOR_SUBSCRIPTION)
        self.pub = self.create_publisher(Imu, 'imu/data_raw', qos.SENSOR_PUBLISHER)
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
        self.create_subscription(Imu, 'imu/data_raw', self.imu_callback, qos.SENSOR_SUBSCRIPTION)
        self.pub = self.create_publisher(Imu, 'imu/data', qos.SENSOR_PUBLISHER)

    def imu_callback(self, msg):
        out = Imu(header=msg.header)
        out.linear_acceleration.z = 2.0 * msg.linear_acceleration.z
        self.pub.publish(out)


class Probe(Node):
    def __init__(self, **kwargs):
        super().__init__('probe', **kwargs)
        self.got = []
        self.create_subscription(Imu, 'imu/data', lambda m: self.got.append(
            (ns_from_stamp(m.header.stamp), m.linear_acceleration.z)), qos.SENSOR_SUBSCRIPTION)


def run_pipeline(fast_clock, dispatch='lockstep', dispatched=None):
    """Truth and probe messages of a 2 s pipeline run; `dispatched` (a list) gets the
    dispatch the graph ran with."""
    with Graph(fast_clock=fast_clock, dispatch=dispatch) as g:
        plant = g.add(Plant)
        g.add(Sensor)
        g.add(Filter)
        probe = g.add(Probe)
        g.set_driver(plant, plant.step, period=0.005)
        g.run(2.0)
        if dispatched is not None:
            dispatched.append(g.dispatch)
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


def test_lockstep_dispatch_gives_the_executors_messages_and_repeats_itself():
    truth_ex, got_ex = run_pipeline(fast_clock=False, dispatch='executor')
    truth_a, got_a = run_pipeline(fast_clock=True, dispatch='lockstep')
    truth_b, got_b = run_pipeline(fast_clock=True, dispatch='lockstep')
    assert len(got_a) == 400
    assert got_a == got_ex and truth_a == truth_ex   # same as rclpy's executor, bit for bit
    assert got_b == got_a and truth_b == truth_a     # and the same again on a second run


def test_a_realtime_tick_taken_just_before_its_next_due_time_steps_to_its_own():
    # rcl takes tick 1 a microsecond before tick 2 is due (so it keeps tick 2 on the
    # schedule) and the callback gets the CPU just after tick 2's due time; tick 2 then runs
    # at once. Each steps to its own due time: not both to tick 2's (one stamp twice)
    P = 10_000_000
    with Graph(sim_time=False) as g:
        driver = g.add(Node, 'driver')
        stamps = []
        g.set_driver(driver, stamps.append, period=P * 1e-9)
        (timer,) = driver.timers
        t0 = 1_700_000_000 * 10**9
        for now, until in ((t0, P), (t0 + 2 * P + 10_000, -10_000),
                           (t0 + 2 * P + 40_000, P - 40_000)):
            driver.get_clock = lambda now=now: SimpleNamespace(
                now=lambda: SimpleNamespace(nanoseconds=now))
            timer.time_until_next_call = lambda until=until: until
            timer.callback()
    assert stamps == [t0, t0 + P, t0 + 2 * P]


def test_realtime_mode_steps_on_the_wall_clock():
    with Graph(sim_time=False) as g:
        driver = g.add(Node, 'driver')
        stamps = []
        g.set_driver(driver, stamps.append, period=0.01)
        w0 = time.time_ns()
        stats = g.run(0.5)
        w1 = time.time_ns()
        assert not driver.get_parameter('use_sim_time').value
        # it ends at its duration on the wall clock (the bound above leaves a slow machine
        # a whole second to finish its last step)
        assert stats.stopped_by == 'duration' and 0.5 <= stats.wall_s < 1.5
        # steps stamped with wall time, in order, between the run's start and end
        assert w0 <= stamps[0] and np.all(np.diff(stamps) > 0) and stamps[-1] <= w1
        # every period of the run is a step, or a skipped tick counted as an overrun (a
        # loaded machine skips some and says so): 100 Hz over the wall time it ran
        (drv,) = stats.timing['nodes']['driver']
        assert drv['ticks'] == len(stamps)
        assert drv['ticks'] + drv['missed_ticks'] == pytest.approx(stats.wall_s / 0.01, abs=2)


def test_sim_time_stands_still_while_a_slow_step_runs():
    # the point of sim time: not tied to the wall clock. A driver step slower than its period
    # (8 ms for 5 ms) takes the wall time it takes, and sim time still advances period by
    # period, every timer firing on its boundary, none late and none skipped
    with Graph() as g:
        driver = g.add(Slowable)
        ticker = g.add(Ticker)
        g.set_driver(driver, driver.step, period=PERIOD)
        stats = g.run(0.5)
        assert len(driver.steps_ns) == 100
        assert ticker.fired_ns == [k * 10_000_000 for k in range(1, 51)]
        assert stats.sim_s == pytest.approx(0.5)
        assert stats.wall_s >= 100 * SLOW            # slower than real time, as the step is


def test_discovery_names_a_qos_mismatch():
    with Graph() as g:
        pub_node = g.add(Node, 'talker')
        sub_node = g.add(Node, 'listener')
        pub_node.create_publisher(Imu, 'imu/data_raw', qos_profile_sensor_data)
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
        assert stats.stopped_by == 'SIGTERM'
        assert stats.ticks == 10 and stats.ticks_after_stop == 0
        assert stats.sim_s == pytest.approx(0.1)


def test_sim_clock_refuses_to_go_backwards():
    with Graph() as g:
        node = g.add(Node, 'driver')
        clock = ClockPublisher(node, start_ns=1_000)
        clock.publish(2_000)
        assert node.get_clock().now().nanoseconds == 2_000
        with pytest.raises(ValueError, match='backwards'):
            clock.publish(1_500)


class MultiRate(Node):
    """Timers of several periods (ms) on the node's clock, each logging its firing times."""

    PERIODS_MS = (5, 10, 20, 50, 1000)

    def __init__(self, **kwargs):
        super().__init__('multirate', **kwargs)
        self.fired = {p: [] for p in self.PERIODS_MS}
        for p in self.PERIODS_MS:
            self.create_timer(p * 1e-3, lambda p=p: self.fired[p].append(
                self.get_clock().now().nanoseconds))


@pytest.mark.parametrize('dispatch', ['lockstep', 'executor'])
def test_every_timer_fires_once_per_period_on_its_boundaries(dispatch):
    with Graph(dispatch=dispatch) as g:
        driver = g.add(Node, 'driver')
        node = g.add(MultiRate)
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        g.run(3.0)
        for p, fired in node.fired.items():
            # 3 s: 3000 / p firings at p, 2p, ..., 3000 ms: none lost, none doubled
            assert fired == [k * p * 1_000_000 for k in range(1, 3000 // p + 1)], p


class Sampler(Node):
    """A sensor sampling on its 5 ms timer, stamped with sim time."""

    def __init__(self, **kwargs):
        super().__init__('sampler', **kwargs)
        self.pub = self.create_publisher(Imu, 'imu/data_raw', qos.SENSOR_PUBLISHER)
        self.create_timer(0.005, lambda: self.pub.publish(Imu(header=Header(
            stamp=now_stamp(self)))))


class Loop(Node):
    """A 20 ms control loop that logs (its time, stamp of the newest sample it has)."""

    def __init__(self, **kwargs):
        super().__init__('loop', **kwargs)
        self.latest = None
        self.log = []
        self.create_subscription(Imu, 'imu/data_raw', self.sample_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_timer(0.02, self.loop_callback)

    def sample_callback(self, msg):
        self.latest = ns_from_stamp(msg.header.stamp)

    def loop_callback(self):
        self.log.append((self.get_clock().now().nanoseconds, self.latest))


def test_lockstep_delivers_a_timers_output_before_the_next_nodes_timer():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        g.add(Sampler)
        loop = g.add(Loop)
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        g.run(1.0)
        # the loop at t uses the sample taken at t (added earlier, so its timer fires first and
        # its message is delivered before the loop runs): no hidden one-tick delay
        assert len(loop.log) == 50
        assert all(t == stamp for t, stamp in loop.log)


class LateJoiner(Node):
    """At 0.5 s of sim time creates a subscription and a 10 ms timer (entities added mid-run)."""

    def __init__(self, **kwargs):
        super().__init__('late', **kwargs)
        self.samples, self.fired = [], []
        self._start = self.create_timer(0.5, self.start)

    def start(self):
        self.destroy_timer(self._start)
        self.create_subscription(Imu, 'imu/data_raw', lambda m: self.samples.append(
            ns_from_stamp(m.header.stamp)), qos.SENSOR_SUBSCRIPTION)
        self.create_timer(0.01, lambda: self.fired.append(self.get_clock().now().nanoseconds))


def test_entities_created_during_a_run_are_served():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        g.add(Sampler)
        late = g.add(LateJoiner)
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        g.run(1.0)
        # the subscription matches in-process at once: every sample after 0.5 s arrives
        # (Fast DDS matching inside one participant is synchronous); the timer fires from 0.51 s
        assert late.samples == [k * 5_000_000 for k in range(101, 201)]
        assert late.fired == [500_000_000 + k * 10_000_000 for k in range(1, 51)]


@pytest.fixture
def outside():
    """Another rclpy Context on the test's domain: a participant outside the graph, as
    another process would be."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_messages_and_service_calls_from_outside_the_graph_are_served(outside):
    with Graph() as g:
        driver = g.add(Node, 'driver')
        inside = g.add(Node, 'inside')
        inside.declare_parameter('gain', 1.0)
        got = []
        inside.create_subscription(Imu, 'setpoint', lambda m: got.append(
            m.linear_acceleration.x), qos.RELIABLE)
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        other = Node('other', context=outside)
        ex = SingleThreadedExecutor(context=outside)
        ex.add_node(other)
        pub = other.create_publisher(Imu, 'setpoint', qos.RELIABLE)
        client = other.create_client(SetParameters, '/inside/set_parameters')
        assert g.spin_until(lambda: pub.get_subscription_count() == 1
                            and client.service_is_ready(), timeout=5.0)
        sent, future, changed = [], [], []

        def on_tick(t_ns):
            # another participant (as another process would be) publishes every tick
            # and asks once, at 0.2 s, for a parameter change
            m = Imu()
            m.linear_acceleration.x = t_ns * 1e-9
            pub.publish(m)
            sent.append(m.linear_acceleration.x)
            if t_ns == 200_000_000:
                future.append(client.call_async(SetParameters.Request(
                    parameters=[Parameter('gain', value=2.0).to_parameter_msg()])))
            ex.spin_once(timeout_sec=0.0)
            if not changed and inside.get_parameter('gain').value == 2.0:
                changed.append(t_ns)

        g.run(2.0, on_tick=on_tick)
        assert got == sent[:len(got)] and len(got) >= len(sent) - 1  # in order, none lost
        # served while the sim ran, within the service period (0.1 s of sim time)
        assert 200_000_000 < changed[0] <= 200_000_000 + round(g.service_period * 1e9)
        assert future[0].done() and future[0].result().results[0].successful
        other.destroy_node()


def test_in_process_messages_are_in_the_reader_when_publish_returns():
    # the premise of lock step: no message is in flight between two callbacks
    with Graph() as g:
        g.add(Node, 'driver')
        assert g._check_synchronous_delivery(probes=50)


def test_profile_times_every_callback_and_restores_them():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        g.add(Sampler)
        loop = g.add(Loop)
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        before = [(e, e.callback) for n in g.nodes for e in (*n.timers, *n.subscriptions)]
        report = g.profile(1.0)
        costs = report['costs']
        # rates in calls per sim second, as the nodes were built: 200 Hz sampler, 50 Hz loop
        assert costs['sampler timer 0.005 s']['calls_per_sim_s'] == pytest.approx(200.0)
        assert costs['loop sub /imu/data_raw']['calls_per_sim_s'] == pytest.approx(200.0)
        assert costs['loop timer 0.02 s']['calls_per_sim_s'] == pytest.approx(50.0)
        assert costs['driver step']['calls_per_sim_s'] == pytest.approx(200.0)
        spent = sum(c['ms_per_sim_s'] for c in costs.values()) + report['graph_ms_per_sim_s']
        assert spent == pytest.approx(1e3 * report['wall_s'] / report['sim_s'])
        # the sampler's cost is mostly its publish; the loop's subscription publishes nothing
        sampler = costs['sampler timer 0.005 s']
        assert 0.0 < sampler['publish_ms_per_sim_s'] <= sampler['ms_per_sim_s']
        assert costs['loop sub /imu/data_raw']['publish_ms_per_sim_s'] == 0.0
        # the callbacks and publishers are the nodes' own again, and a second run goes on
        assert all(e.callback is cb for e, cb in before)
        assert all(getattr(p.publish, 'lockstep', None) is g._lockstep
                   for n in g.nodes for p in n.publishers)
        g.run(0.1)
        assert len(loop.log) == 55
        assert all(t == stamp for t, stamp in loop.log)


class AsyncListener(Node):
    """A coroutine subscription callback (rclpy runs those as tasks)."""

    def __init__(self, **kwargs):
        super().__init__('async_listener', **kwargs)
        self.stamps = []
        self.create_subscription(Imu, 'imu/data_raw', self.sample_callback,
                                 qos.SENSOR_SUBSCRIPTION)

    async def sample_callback(self, msg):
        self.stamps.append(ns_from_stamp(msg.header.stamp))


def test_async_callbacks_run_in_the_tick_of_their_message():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        g.add(Sampler)
        listener = g.add(AsyncListener)
        ticks = []
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        g.run(0.5, on_tick=lambda t_ns: ticks.append((t_ns, len(listener.stamps))))
        # every sample, in order, and each one handled before its tick ended
        assert listener.stamps == [k * 5_000_000 for k in range(1, 101)]
        assert all(n == t_ns // 5_000_000 for t_ns, n in ticks)


def test_node_clocks_read_sim_time_and_the_wall_clock_once_sim_time_is_off():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        node = g.add(Node, 'reader')
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        seen = []

        def on_tick(t_ns):
            seen.append((t_ns, node.get_clock().now().nanoseconds,
                         node.get_clock().now().clock_type))
            if t_ns == 50_000_000:
                node.set_parameters([Parameter('use_sim_time', value=False)])

        w0 = time.time_ns()
        g.run(0.1, on_tick=on_tick)
        on_sim = [(t, now) for t, now, _ in seen if t <= 50_000_000]
        assert all(t == now for t, now in on_sim) and len(on_sim) == 10
        assert all(ct == node.get_clock().clock_type for *_, ct in seen)
        # off sim time: the node's clock is the system clock again, not the graph's
        assert all(now >= w0 for t, now, _ in seen if t > 50_000_000)


# ---- the wall clock on a machine slower than it ------------------------------------------------

PERIOD = 0.005      # s, the driver's period (the plant's step)
SLOW = 0.008        # s, a driver step slower than its period


class Slowable(Node):
    """A driver whose step takes `SLOW` s once `slow_after` steps have run, and a Diagnostics
    the graph reports its timers' lateness on."""

    def __init__(self, slow_after: int = 0, **kwargs):
        super().__init__('slow_driver', **kwargs)
        self.slow_after = slow_after
        self.steps_ns = []
        self.diag = Diagnostics(self, period=0.1)

    def step(self, t_ns):
        if len(self.steps_ns) >= self.slow_after:
            time.sleep(SLOW)
        self.steps_ns.append(time.monotonic_ns())


def test_realtime_run_outlasts_a_driver_slower_than_its_period():
    with Graph(sim_time=False) as g:
        driver = g.add(Slowable)
        other = g.add(Ticker)
        g.set_driver(driver, driver.step, period=PERIOD)
        stats = g.run(0.6)
        # the run ends at its duration, not in an error or a hang
        assert stats.stopped_by == 'duration'
        assert stats.wall_s == pytest.approx(0.6, abs=0.1)
        # no burst of catch-up calls: never two driver steps closer than the step itself
        gaps = np.diff(driver.steps_ns) * 1e-9
        assert gaps.min() >= SLOW * 0.95
        assert len(driver.steps_ns) <= stats.wall_s / SLOW + 1
        # the lateness is counted for the driver's node, and the other timers still tick
        timing = stats.timing
        (drv,) = [tl for tl in timing['nodes']['slow_driver'] if tl['period_s'] == PERIOD]
        assert drv['late_ticks'] >= 0.5 * len(driver.steps_ns)
        assert drv['missed_ticks'] >= drv['late_ticks']
        assert drv['achieved_hz'] < 0.8 * drv['expected_hz']
        assert timing['overruns'] >= drv['missed_ticks']
        assert len(other.fired_ns) >= 20
        # and /diagnostics says so
        status = {st.name: st for st in driver.diag.collect().status}
        assert status['slow_driver: timing'].level == WARN
        assert 'late' in status['slow_driver: timing'].message


def test_realtime_lateness_starts_when_the_driver_turns_slow():
    with Graph(sim_time=False) as g:
        driver = g.add(Slowable, slow_after=40)
        g.set_driver(driver, driver.step, period=PERIOD)
        at_switch = []

        def on_tick(t_ns):
            # the driver's late ticks when its steps turn slow (a loaded machine may have
            # made some of the fast ones late too: counted apart)
            if len(driver.steps_ns) == 40 and not at_switch:
                (tl,) = [tl for tl in g.timing.values()
                         if tl.node == 'slow_driver' and tl.period_ns == PERIOD * 1e9]
                at_switch.append(tl.late_ticks)

        # 0.8 s: on a loaded machine the 40 fast steps may take twice their 0.2 s
        g.run(0.8, on_tick=on_tick)
        status = driver.diag.collect().status
        (timing,) = [tl for tl in g.timing_summary()['nodes']['slow_driver']
                     if tl['period_s'] == PERIOD]
        # late ever since the 40th step: each slow step (8 ms against 5) makes the next late
        slow = len(driver.steps_ns) - 40
        assert slow > 5 and at_switch
        late_after = timing['late_ticks'] - at_switch[0]
        assert 0.5 * slow <= late_after <= slow + 2
        # WARN at any time after that (not only within the last diagnostics window)
        assert {st.name: st.level for st in status}['slow_driver: timing'] == WARN


def test_realtime_run_on_time_reports_ok():
    with Graph(sim_time=False) as g:
        driver = g.add(Slowable, slow_after=10**9)
        g.set_driver(driver, driver.step, period=0.02)
        stats = g.run(0.3)
        status = {st.name: st for st in driver.diag.collect().status}
        # a 50 Hz timer with nothing to do stays on time even on a loaded machine
        assert all(tl['missed_ticks'] <= 1 for tl in stats.timing['nodes']['slow_driver'])
        if stats.timing['late_ticks'] == 0:
            assert status['slow_driver: timing'].level == OK


def test_sigterm_ends_a_slow_realtime_run_within_a_tick():
    with Graph(sim_time=False) as g:
        driver = g.add(Slowable)
        g.set_driver(driver, driver.step, period=PERIOD)
        at_signal = []

        def on_tick(t_ns):
            if len(driver.steps_ns) >= 20 and not at_signal:
                at_signal.append(len(driver.steps_ns))
                os.kill(os.getpid(), signal.SIGTERM)

        stats = g.run(100.0, on_tick=on_tick)
        assert stats.stopped_by == 'SIGTERM'
        # at most the step under way when the signal came
        assert stats.ticks_after_stop <= 1
        assert len(driver.steps_ns) - at_signal[0] <= 1
        assert stats.wall_s < 5.0


class PingPong(Node):
    """Answers every message on `ping` with one on `pong` and the reverse: never idle."""

    def __init__(self, **kwargs):
        super().__init__('pingpong', **kwargs)
        self.ping = self.create_publisher(Header, 'ping', 10)
        self.pong = self.create_publisher(Header, 'pong', 10)
        self.create_subscription(Header, 'ping', lambda m: self.pong.publish(m), 10)
        self.create_subscription(Header, 'pong', lambda m: self.ping.publish(m), 10)


def test_a_feedback_loop_is_named_and_the_run_stats_survive():
    with Graph(max_callbacks_per_tick=1000) as g:
        node = g.add(PingPong)
        g.set_driver(node, lambda t_ns: node.ping.publish(Header()) if t_ns > 5e7 else None,
                     period=0.01)
        with pytest.raises(GraphRunError, match=r'/ping x \d+ \(to pingpong\)') as err:
            g.run(1.0)
        assert '/pong' in str(err.value)
        assert err.value.stats.stopped_by == 'error'
        assert err.value.stats.sim_s == pytest.approx(0.05)


def test_lockstep_falls_back_to_the_executor_without_synchronous_delivery(monkeypatch):
    truth_ex, got_ex = run_pipeline(fast_clock=True, dispatch='executor')
    monkeypatch.setattr(Graph, '_check_synchronous_delivery', lambda self: False)
    dispatched = []
    truth, got = run_pipeline(fast_clock=True, dispatch='lockstep', dispatched=dispatched)
    assert dispatched == ['executor']
    assert len(got) == 400 and got == got_ex and truth == truth_ex


def test_a_second_graph_with_the_same_node_names_on_the_domain_is_named(outside):
    # two `lancelet sim` runs on one ROS domain mix their messages: the graph that finds
    # publishers from outside on its topics names its nodes that another node shares a
    # fully qualified name with (a node of the same name in another namespace is no twin)
    with Graph() as g:
        driver = g.add(Node, 'driver')
        talker = g.add(Node, 'talker')
        sub = talker.create_subscription(Imu, '/chatter', lambda m: None, qos.RELIABLE)
        talker.create_publisher(Imu, '/chatter', qos.RELIABLE)
        g.set_driver(driver, lambda t_ns: None, period=0.005)
        twin = Node('talker', context=outside)
        other = Node('driver', namespace='/auv2', context=outside)
        twin.create_publisher(Imu, '/chatter', qos.RELIABLE)
        assert g.spin_until(lambda: sub.get_publisher_count() == 2 and len(
            talker.get_node_names_and_namespaces()) == 4, timeout=5.0)
        assert g.name_clashes == set()
        g.run(0.5)
        assert g.name_clashes == {'/talker'}
        twin.destroy_node()
        other.destroy_node()
