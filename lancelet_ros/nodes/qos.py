"""The QoS profiles every lancelet node uses, as REP-2003 asks of sensor drivers.

- `SENSOR_PUBLISHER`: raw sensors, estimates and the true state are *published* reliable (the
  system default: keep last 10, volatile), so that both a best-effort subscriber (RViz,
  Foxglove, the lancelet nodes) and a default-QoS (reliable) one (a plain rclpy script,
  robot_localization with its defaults, rosbag2) connect.
- `SENSOR_SUBSCRIPTION`: they are *subscribed* best effort with the sensor-data depth
  (`qos_profile_sensor_data`: keep last 5, volatile): a late sample is worth less than the next
  one, and a best-effort reader matches every publisher.
- `RELIABLE`: commands and setpoints (duty cycles, wrench, setpoints, faults) on both ends: a
  lost command is a missed control action, so they are retransmitted.
- `LATCHED`: reliable + transient local, depth 1, for what a late subscriber must still get
  (`/tf_static`, the hull marker `vehicle/marker`).
- `TF`: `/tf`, reliable, keep last 100, volatile: tf2's own broadcaster and listener profile
  (`tf2_ros.DynamicBroadcasterQoS`/`DynamicListenerQoS`).
- `CLOCK_PUBLISHER`: `/clock`, reliable; rclpy's TimeSource subscribes best effort, depth 1
  (`CLOCK_SUBSCRIPTION`), and a reliable recorder matches it too.
- `DIAGNOSTICS`: `/diagnostics`, reliable on both ends.
"""
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

SENSOR_PUBLISHER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)

SENSOR_SUBSCRIPTION: QoSProfile = qos_profile_sensor_data

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

TF = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

CLOCK_SUBSCRIPTION = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
CLOCK_PUBLISHER = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

DIAGNOSTICS = RELIABLE
