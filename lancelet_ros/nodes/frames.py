"""Frame ids of one vehicle (REP-103, REP-105, REP-145), prefixed so two vehicles never share one.

Every node takes its frames from here, through the common parameter `frame_prefix`:

    odom              earth-fixed ENU, origin where the run starts (estimate/odom's frame)
    base_link         body FLU at the centre of buoyancy (the estimate's child frame)
    base_link_truth   the plant's true body pose (truth/odom's child frame), so the truth never
                      claims the estimate's `odom -> base_link`
    imu_link          the IMU: body axes at the accelerometer's position in the vehicle file
    <port>_link       each pressure port at its position (`static_port_link`, `pitot_port_link`)

With `frame_prefix` empty the prefix comes from the node's namespace (`/auv1` -> `auv1/`), the
tf2 convention of one prefix per robot, so `ros2 run ... --ros-args -r __ns:=/auv1` alone keeps
two vehicles apart; at the root namespace the frames are unprefixed.
"""
from __future__ import annotations

from dataclasses import dataclass

from rclpy.node import Node


def prefix_of(value: str, namespace: str) -> str:
    """The frame prefix for a `frame_prefix` value and a node namespace ('' at the root)."""
    if value:
        if value.startswith('/') or ' ' in value:
            raise ValueError(f"frame_prefix must not start with '/' or hold spaces (tf2 frame "
                             f'ids are relative), got {value!r}')
        return value if value.endswith('/') else value + '/'
    ns = namespace.strip('/')
    return f'{ns}/' if ns else ''


def vehicle_prefix(node: Node) -> str:
    """`node`'s frame prefix: its `frame_prefix` parameter if declared and set, else its
    namespace's."""
    value = node.get_parameter('frame_prefix').value if node.has_parameter('frame_prefix') \
        else ''
    return prefix_of(value or '', node.get_namespace())


@dataclass(frozen=True)
class Frames:
    """The frame ids of one vehicle."""

    prefix: str = ''

    @classmethod
    def of(cls, node: Node) -> Frames:
        return cls(vehicle_prefix(node))

    @property
    def odom(self) -> str:
        return self.prefix + 'odom'

    @property
    def base_link(self) -> str:
        return self.prefix + 'base_link'

    @property
    def base_link_truth(self) -> str:
        return self.prefix + 'base_link_truth'

    @property
    def imu_link(self) -> str:
        return self.prefix + 'imu_link'

    def sensor_link(self, sensor: str) -> str:
        """The frame of a sensor of the vehicle file's `sensors:` (e.g. 'static_port')."""
        return f'{self.prefix}{sensor}_link'
