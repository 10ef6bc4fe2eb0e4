"""The QoS profiles every lancelet node uses, so both ends of a topic always match.

- `SENSOR`: `qos_profile_sensor_data` (best effort, keep last 5, volatile) for raw and estimated
  sensor streams and the true state: a late sample is worth less than the next one.
- `RELIABLE`: commands and setpoints (duty cycles, wrench, setpoints): a lost command is a
  missed control action, so they are retransmitted.
- `LATCHED`: reliable + transient local, depth 1, for one-shot information (vehicle description,
  mission) that a late subscriber must still get.
- `CLOCK`: what rclpy's TimeSource subscribes with (best effort, depth 1); a reliable `/clock`
  publisher is compatible with it and with a reliable recorder.
"""
from rclpy.qos import (
                       DurabilityPolicy,
                       HistoryPolicy,
                       QoSProfile,
                       ReliabilityPolicy,
                       qos_profile_sensor_data,
)

SENSOR: QoSProfile = qos_profile_sensor_data

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

CLOCK_SUBSCRIPTION = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
CLOCK_PUBLISHER = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

DIAGNOSTICS = RELIABLE
