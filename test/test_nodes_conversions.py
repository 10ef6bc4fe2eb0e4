"""Quaternion order, exact stamps and vectors between numpy and ROS messages."""
import numpy as np
import pytest
from builtin_interfaces.msg import Time

from lancelet_ros.nodes.conversions import (
    ns_from_stamp,
    quaternion_from_msg,
    quaternion_to_msg,
    seconds_from_stamp,
    stamp_from_ns,
    stamp_from_seconds,
    vector3_from_msg,
    vector3_to_msg,
)


def test_quaternion_order():
    # 90 degrees of yaw about ENU z, scalar first inside
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    m = quaternion_to_msg(q)
    assert (m.x, m.y, m.w) == (0.0, 0.0, q[0]) and m.z == q[3]
    np.testing.assert_array_equal(quaternion_from_msg(m), q)


def test_stamps_are_exact():
    t_ns = 3_600 * 10**9 + 123_456_789  # an hour of sim time: float seconds lose the last ns
    m = stamp_from_ns(t_ns)
    assert (m.sec, m.nanosec) == (3600, 123_456_789)
    assert ns_from_stamp(m) == t_ns
    assert stamp_from_seconds(1.5) == Time(sec=1, nanosec=500_000_000)
    assert seconds_from_stamp(Time(sec=2, nanosec=250_000_000)) == 2.25
    with pytest.raises(ValueError, match='-1'):
        stamp_from_ns(-1)
    with pytest.raises(ValueError, match='nan'):
        stamp_from_seconds(float('nan'))


def test_vector3():
    v = np.array([1.0, -2.0, 9.81])
    np.testing.assert_array_equal(vector3_from_msg(vector3_to_msg(v)), v)
    with pytest.raises(ValueError):
        vector3_to_msg([1.0, 2.0])
