"""LeanExecutor, what every node process spins (run_node): it must do what rclpy's
SingleThreadedExecutor does for a node (every message once and in order, timers, parameter
services, async callbacks, entities created while it spins, callback groups that refuse) while
it builds its wait set only when the node's entities change.

The node under test is on a LeanExecutor in one Context; the peer that publishes to it and calls
its services is a second Context with rclpy's own executor, as another process would be."""
import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import CallbackGroup, ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import Int32

from lancelet_ros.nodes.executor import LeanExecutor

RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


class _Refusing(CallbackGroup):
    """A group no executor may run (the recorder's: its timer takes the messages itself)."""

    def can_execute(self, entity) -> bool:
        return False


@pytest.fixture
def pair():
    """(node on a LeanExecutor, peer node on rclpy's executor, spin(until, timeout))."""
    ctxs, executors, nodes = [], [], []
    for name, kind in (('lean_node', LeanExecutor), ('peer', SingleThreadedExecutor)):
        ctx = Context()
        rclpy.init(context=ctx)
        node = Node(name, context=ctx)
        ex = kind(context=ctx)
        ex.add_node(node)
        ctxs.append(ctx)
        executors.append(ex)
        nodes.append(node)

    def spin(until, timeout=10.0):
        deadline = nodes[0].get_clock().now().nanoseconds + timeout * 1e9
        while not until():
            if nodes[0].get_clock().now().nanoseconds > deadline:
                return False
            for ex in executors:
                ex.spin_once(timeout_sec=0.005)
        return True

    yield nodes[0], nodes[1], spin, executors[0]
    for ex, node, ctx in zip(executors, nodes, ctxs):
        ex.shutdown(timeout_sec=0.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _connected(pub, spin):
    assert spin(lambda: pub.get_subscription_count() > 0), 'discovery did not match'


def test_every_message_is_taken_once_in_order_and_the_wait_set_is_built_once(pair):
    node, peer, spin, ex = pair
    got = []
    node.create_subscription(Int32, 'lean_test/numbers', lambda m: got.append(m.data), RELIABLE)
    pub = peer.create_publisher(Int32, 'lean_test/numbers', RELIABLE)
    _connected(pub, spin)
    builds = []
    collect = ex._collect
    ex._collect = lambda: builds.append(1) or collect()
    for i in range(150):
        pub.publish(Int32(data=i))
        if i % 10 == 9:
            spin(lambda: False, timeout=0.01)
    assert spin(lambda: len(got) >= 150)
    spin(lambda: False, timeout=0.2)
    assert got == list(range(150))
    # the node's entities did not change: no rebuild per message (rclpy's executor makes a
    # wait set for every wait)
    assert len(builds) <= 1, builds


def test_timers_fire_and_a_cancelled_one_does_not(pair):
    node, _, spin, _ = pair
    ticks = {'live': 0, 'cancelled': 0}
    node.create_timer(0.01, lambda: ticks.__setitem__('live', ticks['live'] + 1))
    dead = node.create_timer(0.01, lambda: ticks.__setitem__('cancelled',
                                                             ticks['cancelled'] + 1))
    dead.cancel()
    assert spin(lambda: ticks['live'] >= 10)
    assert ticks['cancelled'] == 0


def test_parameter_services_answer_while_it_spins(pair):
    node, peer, spin, _ = pair
    node.declare_parameter('gain', 2.5)
    got = []
    node.create_subscription(Int32, 'lean_test/busy', lambda m: got.append(m.data), RELIABLE)
    pub = peer.create_publisher(Int32, 'lean_test/busy', RELIABLE)
    client = peer.create_client(GetParameters, '/lean_node/get_parameters')
    assert spin(client.service_is_ready)
    _connected(pub, spin)
    future = client.call_async(GetParameters.Request(names=['gain']))
    for i in range(20):            # messages on the node's subscription meanwhile
        pub.publish(Int32(data=i))
    assert spin(future.done)
    assert future.result().values[0].double_value == 2.5
    assert spin(lambda: len(got) == 20)


def test_a_subscription_created_in_a_callback_receives(pair):
    node, peer, spin, _ = pair
    late = []

    def first(msg):
        if not hasattr(node, 'late_sub'):
            node.late_sub = node.create_subscription(Int32, 'lean_test/late',
                                                     lambda m: late.append(m.data), RELIABLE)
    node.create_subscription(Int32, 'lean_test/first', first, RELIABLE)
    pub_first = peer.create_publisher(Int32, 'lean_test/first', RELIABLE)
    pub_late = peer.create_publisher(Int32, 'lean_test/late', RELIABLE)
    _connected(pub_first, spin)
    pub_first.publish(Int32(data=1))
    assert spin(lambda: hasattr(node, 'late_sub'))
    _connected(pub_late, spin)
    for i in range(5):
        pub_late.publish(Int32(data=i))
    assert spin(lambda: len(late) == 5)
    assert late == list(range(5))


def test_an_async_callback_runs_to_its_end(pair):
    node, peer, spin, _ = pair
    done = []

    # the client matched first: a request sent before discovery is lost, whatever spins. In
    # a group of its own: the callback awaiting it holds the node's default (mutually
    # exclusive) group until it ends, so a client there would never be served (rclpy's rule)
    client = node.create_client(GetParameters, '/peer/get_parameters',
                                callback_group=ReentrantCallbackGroup())

    async def slow(msg):
        done.append(('start', msg.data))
        response = await client.call_async(GetParameters.Request(names=['use_sim_time']))
        done.append(('end', response.values[0].bool_value))
    node.create_subscription(Int32, 'lean_test/async', slow, RELIABLE)
    pub = peer.create_publisher(Int32, 'lean_test/async', RELIABLE)
    assert spin(client.service_is_ready)
    _connected(pub, spin)
    pub.publish(Int32(data=7))
    assert spin(lambda: len(done) == 2), done
    assert done == [('start', 7), ('end', False)]


def test_an_async_callback_holds_its_mutually_exclusive_group_until_it_ends(pair):
    # as with rclpy's executor: the second message's callback starts after the first's end,
    # however the first one waits (here on a future the test completes)
    node, peer, spin, _ = pair
    gate, events = Future(), []

    async def held(msg):
        events.append(('start', msg.data))
        if msg.data == 1:
            await gate
        events.append(('end', msg.data))
    node.create_subscription(Int32, 'lean_test/held', held, RELIABLE)
    pub = peer.create_publisher(Int32, 'lean_test/held', RELIABLE)
    _connected(pub, spin)
    pub.publish(Int32(data=1))
    pub.publish(Int32(data=2))
    assert spin(lambda: events == [('start', 1)])
    spin(lambda: False, timeout=0.3)
    assert events == [('start', 1)]
    gate.set_result(None)
    assert spin(lambda: len(events) == 4), events
    assert events == [('start', 1), ('end', 1), ('start', 2), ('end', 2)]


def test_a_callback_group_that_refuses_is_never_run(pair):
    node, peer, spin, _ = pair
    refused, taken = [], []
    sub = node.create_subscription(Int32, 'lean_test/refused', refused.append, RELIABLE,
                                   callback_group=_Refusing())
    node.create_subscription(Int32, 'lean_test/allowed', taken.append, RELIABLE)
    pub_r = peer.create_publisher(Int32, 'lean_test/refused', RELIABLE)
    pub_a = peer.create_publisher(Int32, 'lean_test/allowed', RELIABLE)
    _connected(pub_r, spin)
    _connected(pub_a, spin)
    for i in range(5):
        pub_r.publish(Int32(data=i))
        pub_a.publish(Int32(data=i))
    assert spin(lambda: len(taken) == 5)
    spin(lambda: False, timeout=0.2)
    assert refused == []
    # the messages wait in the subscription for whoever takes them
    waiting = 0
    while sub.handle.take_message(sub.msg_type, sub.raw) is not None:
        waiting += 1
    assert waiting == 5
