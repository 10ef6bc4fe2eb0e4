"""nodes.cdr, the packer every node's publishers serialize with: its bytes must be what rclpy's
own serializer makes of the message (read back by rclpy's deserializer, same length, every
type the stack publishes), and a message it does not fit (another frame id, another number of
jets) must go out intact through rclpy's serializer."""
import array

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    AccelStamped,
    Point,
    TransformStamped,
    TwistStamped,
    TwistWithCovarianceStamped,
    WrenchStamped,
)
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState, MagneticField
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker

from lancelet_ros.nodes.cdr import REBUILDS, Packer, fast_publish

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


def _fill(msg, rng):
    """Every number of `msg` (nested, arrays and sequences of its present length) random."""
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            _fill(value, rng)
        elif isinstance(value, bool):
            setattr(msg, name, bool(rng.integers(2)))
        elif isinstance(value, int):
            setattr(msg, name, int(rng.integers(0, 2**31 - 1)))
        elif isinstance(value, float):
            setattr(msg, name, float(rng.normal() * 10.0 ** rng.integers(-6, 6)))
        elif isinstance(value, np.ndarray):
            value[:] = (rng.normal(size=value.shape) if value.dtype.kind == 'f'
                        else rng.integers(0, 255, size=value.shape))
        elif isinstance(value, array.array):
            setattr(msg, name, [float(x) for x in rng.normal(size=len(value))]
                    if value.typecode in 'fd' else
                    [int(x) for x in rng.integers(0, 255, size=len(value))])
        elif isinstance(value, list):
            for item in value:
                if hasattr(item, 'get_fields_and_field_types'):
                    _fill(item, rng)


def _templates():
    """One message of each type the stack publishes, with its strings and lengths."""
    odom = Odometry()
    odom.header.frame_id, odom.child_frame_id = 'auv1/odom', 'auv1/base_link'
    imu = Imu()
    imu.header.frame_id = 'auv1/imu_link'
    jets = JointState(name=['jet1', 'jet2', 'jet3', 'jet4'])
    jets.velocity = [0.0] * 4            # position and effort empty, as motor/state
    truth_jets = JointState(name=['jet1', 'jet2', 'jet3'], velocity=[0.0] * 3,
                            effort=[0.0] * 3)
    tf = TFMessage(transforms=[TransformStamped()])
    tf.transforms[0].header.frame_id, tf.transforms[0].child_frame_id = 'odom', 'base_est'
    marker = Marker(ns='hull', text='')
    marker.header.frame_id = 'base_link'
    return [odom, imu, jets, truth_jets, tf, marker, Float64MultiArray(data=[0.0] * 4),
            UInt8MultiArray(data=[0, 0, 0, 0]), AccelStamped(), TwistStamped(),
            WrenchStamped(), TwistWithCovarianceStamped(), Float64(), Clock(),
            FluidPressure(), MagneticField()]


@pytest.mark.parametrize('template', _templates(), ids=lambda m: type(m).__name__)
def test_packed_bytes_read_back_as_the_message_rclpy_serializes(template):
    rng = np.random.default_rng(7)
    packer = Packer(template)
    for _ in range(25):
        _fill(template, rng)
        data = packer(template)
        assert data is not None
        reference = serialize_message(template)
        assert len(data) == len(reference)
        # float32 fields: the message holds what it was given, the bytes its rounding
        assert deserialize_message(data, type(template)) == \
            deserialize_message(reference, type(template))
        assert packer(template) == data          # alignment bytes are zeros, not memory


def test_a_message_that_does_not_fit_the_template_is_refused():
    odom = Odometry()
    odom.header.frame_id = 'odom'
    packer = Packer(odom)
    odom.header.frame_id = 'odom2'
    assert packer(odom) is None
    duties = Float64MultiArray(data=[0.0] * 4)
    packer = Packer(duties)
    duties.data = [0.0] * 3
    assert packer(duties) is None


@pytest.fixture
def loop():
    """(packed_pair(type, topic), spin(until)) on a context of their own."""
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('cdr_test', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)

    def spin(until, timeout=10.0):
        deadline = node.get_clock().now().nanoseconds + timeout * 1e9
        while not until() and node.get_clock().now().nanoseconds < deadline:
            ex.spin_once(timeout_sec=0.01)
        return until()

    def packed_pair(msg_type, topic):
        """(received list, a fast_publish publisher) on `topic`, matched."""
        got = []
        node.create_subscription(msg_type, topic, got.append, RELIABLE)
        pub = node.create_publisher(msg_type, topic, RELIABLE)
        fast_publish(pub)
        assert spin(lambda: pub.get_subscription_count() > 0)
        return got, pub

    yield packed_pair, spin
    ex.shutdown(timeout_sec=0.0)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_a_changed_frame_id_and_length_go_out_as_published(loop):
    packed_pair, spin = loop
    got, pub = packed_pair(JointState, 'cdr_test/jets')
    sent = []
    for names, frame in ((['a', 'b'], 'f1'), (['a', 'b'], 'f1'), (['a', 'b', 'c'], 'f1'),
                         (['a', 'b', 'c'], 'f2'), (['a', 'b', 'c'], 'f2')):
        msg = JointState(name=names, velocity=[float(len(sent))] * len(names))
        msg.header.frame_id = frame
        pub.publish(msg)
        sent.append(msg)
    assert spin(lambda: len(got) == len(sent))
    assert got == sent


def test_a_layout_that_keeps_changing_goes_back_to_rclpy_and_loses_nothing(loop):
    packed_pair, spin = loop
    got, pub = packed_pair(DiagnosticArray, 'cdr_test/diag')
    sent = []
    for i in range(REBUILDS + 4):
        status = DiagnosticStatus(name='x' * (i + 1), message=f'{i} ticks',
                                  values=[KeyValue(key='k', value=str(i) * i)])
        msg = DiagnosticArray(status=[status])
        pub.publish(msg)
        sent.append(msg)
    assert spin(lambda: len(got) == len(sent))
    assert got == sent
    assert pub.publish.rebuilds == REBUILDS


def test_a_message_with_more_or_fewer_elements_than_the_template_is_refused():
    # sequences of strings and of messages, empty ones too: packing the template's count
    # would drop the rest without a word
    jets = JointState(name=['jet1', 'jet2'], velocity=[0.0, 0.0])
    packer = Packer(jets)
    assert packer(JointState(name=['jet1', 'jet2', 'jet3'], velocity=[0.0, 0.0])) is None
    assert packer(JointState(name=['jet1'], velocity=[0.0, 0.0])) is None
    tf = TFMessage(transforms=[TransformStamped()])
    packer = Packer(tf)
    assert packer(TFMessage(transforms=[TransformStamped(), TransformStamped()])) is None
    marker = Marker()
    packer = Packer(marker)
    marker.points = [Point(x=1.0)]
    assert packer(marker) is None
