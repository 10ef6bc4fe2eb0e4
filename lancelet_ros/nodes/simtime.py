"""Sim time: the plant owns the clock and publishes /clock; every other node runs on it.

A node on sim time (`use_sim_time: true`) needs nothing special beyond three rules:
- create timers with `node.create_timer` (the node's ROS clock), never on a wall clock: they
  then fire when /clock crosses their period, at the sim rate however fast sim time runs;
- stamp a measurement with `now_stamp(node)` (sim time), never `time.time()`;
- a message derived from a measurement keeps the measurement's stamp (`header.stamp =
  source.header.stamp`), so a run is reproducible and latency shows in the data.

`ClockPublisher` is the master side: it keeps sim time as integer nanoseconds, publishes
`rosgraph_msgs/Clock` and puts its own node on that time directly (no round trip).
"""
from __future__ import annotations

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.cdr import fast_publish
from lancelet_ros.nodes.conversions import stamp_from_ns

CLOCK_TOPIC = '/clock'


def sim_time_overrides(use_sim_time: bool = True) -> list[Parameter]:
    """`parameter_overrides` that put a node on sim time (or explicitly on the wall clock)."""
    return [Parameter('use_sim_time', Parameter.Type.BOOL, bool(use_sim_time))]


def uses_sim_time(node: Node) -> bool:
    return bool(node.get_parameter('use_sim_time').value)


def now_ns(node: Node) -> int:
    """The node's current time (sim time when use_sim_time is set), integer ns."""
    return node.get_clock().now().nanoseconds


def now_stamp(node: Node) -> TimeMsg:
    """The node's current time as a header stamp."""
    return stamp_from_ns(now_ns(node))


class ClockPublisher:
    """Owns sim time on `node` and publishes it on /clock.

    The owning node is switched to sim time, and its clock is set directly on each `publish`,
    so its own timers and stamps follow without waiting for its /clock subscription.
    """

    def __init__(self, node: Node, start_ns: int = 0, topic: str = CLOCK_TOPIC):
        if start_ns < 0:
            raise ValueError(f'sim time must start at >= 0 ns, got {start_ns}')
        self._node = node
        self._t_ns = int(start_ns)
        self._pub = node.create_publisher(Clock, topic, qos.CLOCK_PUBLISHER)
        fast_publish(self._pub)
        # one message, refilled for each tick (publish serializes it at once)
        self._msg = Clock(clock=stamp_from_ns(self._t_ns))
        if not uses_sim_time(node):
            node.set_parameters(sim_time_overrides(True))
        self.time = Time(nanoseconds=self._t_ns, clock_type=ClockType.ROS_TIME)
        self._node.get_clock().set_ros_time_override(self.time)

    @property
    def now_ns(self) -> int:
        return self._t_ns

    def follower_count(self) -> int:
        """How many other nodes follow this clock: the distinct nodes with a /clock
        subscription (a recorder has two, its clock's and its recording's; the publishing
        node's own TimeSource is left out), at most the matched count."""
        node = self._node
        me = (node.get_namespace(), node.get_name())
        infos = node.get_subscriptions_info_by_topic(self._pub.topic_name)
        nodes = {(i.node_namespace, i.node_name) for i in infos} - {me}
        own = len(infos) - sum((i.node_namespace, i.node_name) != me for i in infos)
        return min(len(nodes), self._pub.get_subscription_count() - own)

    def stamp(self) -> TimeMsg:
        return stamp_from_ns(self._t_ns)

    def publish(self, t_ns: int) -> Clock:
        """Advance sim time to t_ns (never backwards) and publish it. Returns the message,
        which is reused: read it before the next call."""
        t_ns = int(t_ns)
        if t_ns < self._t_ns:
            raise ValueError(f'sim time must not go backwards: {t_ns} ns < {self._t_ns} ns')
        self._t_ns = t_ns
        self.time = Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME)
        self._node.get_clock().set_ros_time_override(self.time)
        stamp = self._msg.clock
        stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)
        self._pub.publish(self._msg)
        return self._msg
