"""The vehicle's description for TF and the viewers: `/tf_static` and the hull marker.

From the vehicle file, in the vehicle's frames (nodes.frames):
- `/tf_static` (tf2_msgs/TFMessage, latched): `base_link -> imu_link` at the accelerometer's
  position (the CB by default), `base_link -> <port>_link` at each pressure port's position;
  body axes (identity rotation) for all. Built from interfaces/tf2_msgs where the wheels lack
  it (same definition as tf2's, so wire-compatible); when tf2_msgs does not import, nothing is
  published and the sensor frames fall back to `base_link` (`tf_available()`).
- `vehicle/marker` (visualization_msgs/Marker, latched) in `base_link`: the Myring hull as a
  triangle mesh (`HullGeometry.surface_triangles`), or for a vehicle without a hull a sphere of
  its height.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

from geometry_msgs.msg import Point, TransformStamped
from rclpy.node import Node
from visualization_msgs.msg import Marker

from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.frames import Frames
from lancelet_ros.nodes.simtime import now_stamp

TF_STATIC_TOPIC = '/tf_static'
TF_TOPIC = '/tf'              # odom -> base_link: estimator_node's
MARKER_TOPIC = 'vehicle/marker'

try:
    from tf2_msgs.msg import TFMessage
except ImportError:          # no interfaces/build.sh and no ROS install: no live /tf_static
    TFMessage = None


def tf_available() -> bool:
    """Whether tf2_msgs imports, so /tf_static can be published."""
    return TFMessage is not None


def static_transforms(node: Node, frames: Frames,
                      positions: Mapping[str, Sequence[float]]) -> list[TransformStamped]:
    """One body-axes transform base_link -> child per {child frame: position (m, body FLU)}."""
    stamp = now_stamp(node)
    out = []
    for child, r in positions.items():
        t = TransformStamped()
        t.header.stamp = stamp
        t.header.frame_id = frames.base_link
        t.child_frame_id = child
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (
            float(v) for v in r)
        t.transform.rotation.w = 1.0
        out.append(t)
    return out


def hull_marker(node: Node, frames: Frames, vehicle: VehicleParams) -> Marker:
    """The vehicle's shape in base_link: the hull mesh, or a sphere for a lumped vehicle."""
    m = Marker()
    m.header.stamp = now_stamp(node)
    m.header.frame_id = frames.base_link
    m.ns = f'{frames.prefix}hull'
    m.id = 0
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = 0.95, 0.75, 0.1, 1.0
    m.frame_locked = True
    if vehicle.hull is not None:
        m.type = Marker.TRIANGLE_LIST
        m.scale.x = m.scale.y = m.scale.z = 1.0
        tris = HullGeometry(vehicle.hull).surface_triangles().reshape(-1, 3).tolist()
        m.points = [Point(x=x, y=y, z=z) for x, y, z in tris]
    else:
        m.type = Marker.SPHERE
        m.scale.x = m.scale.y = m.scale.z = float(vehicle.lumped.height)
    return m


class Description:
    """Publishes the static transforms and the hull marker once, latched, on `node`."""

    def __init__(self, node: Node, frames: Frames, vehicle: VehicleParams,
                 positions: Mapping[str, Sequence[float]]):
        self.transforms = static_transforms(node, frames, positions)
        self.marker = hull_marker(node, frames, vehicle)
        self.tf_pub = None
        if tf_available():
            self.tf_pub = node.create_publisher(TFMessage, TF_STATIC_TOPIC, qos.LATCHED)
            self.tf_pub.publish(TFMessage(transforms=self.transforms))
        else:
            node.get_logger().warning(
                'tf2_msgs does not import (run interfaces/build.sh): no /tf_static; sensor '
                'frames are base_link')
        self.marker_pub = node.create_publisher(Marker, MARKER_TOPIC, qos.LATCHED)
        self.marker_pub.publish(self.marker)
