"""Message <-> numpy conversions: quaternions, time stamps, 3-vectors.

The quaternion order conversion is the model's (`lancelet_ros.model.quaternion.to_ros` /
`from_ros`): scalar-first [w, x, y, z] inside the code, x, y, z, w in ROS messages.
Time stamps are kept as integer nanoseconds wherever they are compared or copied, so a derived
message carries exactly the stamp of its source measurement (a float round trip would not).
"""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, Quaternion, Vector3

from lancelet_ros.model import quaternion as quat

_NS = 1_000_000_000


def quaternion_to_msg(q_wxyz: np.ndarray) -> Quaternion:
    """[w, x, y, z] -> geometry_msgs/Quaternion (x, y, z, w)."""
    x, y, z, w = (float(c) for c in quat.to_ros(np.asarray(q_wxyz, dtype=float).reshape(4)))
    return Quaternion(x=x, y=y, z=z, w=w)


def quaternion_from_msg(msg: Quaternion) -> np.ndarray:
    """geometry_msgs/Quaternion -> [w, x, y, z]."""
    return quat.from_ros(np.array([msg.x, msg.y, msg.z, msg.w]))


def vector3_to_msg(v: np.ndarray) -> Vector3:
    """(3,) array -> geometry_msgs/Vector3."""
    x, y, z = (float(c) for c in np.asarray(v, dtype=float).reshape(3))
    return Vector3(x=x, y=y, z=z)


def vector3_from_msg(msg: Vector3) -> np.ndarray:
    """geometry_msgs/Vector3 (or Point) -> (3,) array."""
    return np.array([msg.x, msg.y, msg.z])


def point_to_msg(p: np.ndarray) -> Point:
    """(3,) array -> geometry_msgs/Point."""
    x, y, z = (float(c) for c in np.asarray(p, dtype=float).reshape(3))
    return Point(x=x, y=y, z=z)


point_from_msg = vector3_from_msg


def stamp_from_ns(t_ns: int) -> TimeMsg:
    """Integer nanoseconds (>= 0) -> builtin_interfaces/Time, exactly."""
    t_ns = int(t_ns)
    if t_ns < 0:
        raise ValueError(f'time stamp must be >= 0 ns, got {t_ns}')
    sec, nanosec = divmod(t_ns, _NS)
    return TimeMsg(sec=sec, nanosec=nanosec)


def ns_from_stamp(msg: TimeMsg) -> int:
    """builtin_interfaces/Time -> integer nanoseconds, exactly."""
    return int(msg.sec) * _NS + int(msg.nanosec)


def stamp_from_seconds(t: float) -> TimeMsg:
    """Float seconds (>= 0, finite) -> builtin_interfaces/Time, rounded to the nearest ns."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f'time must be finite and >= 0 s, got {t}')
    return stamp_from_ns(round(t * _NS))


def seconds_from_stamp(msg: TimeMsg) -> float:
    """builtin_interfaces/Time -> float seconds."""
    return msg.sec + msg.nanosec * 1e-9
