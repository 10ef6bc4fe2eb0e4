"""The CAN side every node on the motor link shares (motor_driver_node and plant_node's
emulated board): bus parameters, opening the bus, loading the DBC (docs/can.md)."""
from __future__ import annotations

import math
from typing import Any

import can
from rclpy.node import Node

from lancelet_ros.canbus import Protocol, ReconnectingBus
from lancelet_ros.nodes.params import ParamSpec
from lancelet_ros.nodes.run import param_error

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
"""Pump speed on the bus (MOTOR_STATUS, rpm) to JointState velocity (rad/s)."""

# python-can interface names a node may open (never udp_multicast: it leaves the machine).
INTERFACES = ('socketcan', 'virtual', 'slcan', 'pcan', 'kvaser', 'vector', 'ixxat', 'gs_usb',
              'socketcand', 'serial', 'neovi', 'cantact', 'usb2can', 'canalystii')

CAN_PARAMS = [
    ParamSpec('interface', 'socketcan', 'python-can interface: socketcan for vcan0/can0 '
              '(hardware in the loop), virtual for in-process runs and tests',
              choices=INTERFACES, read_only=True),
    ParamSpec('channel', 'vcan0', 'CAN channel (vcan0, can0; any name for virtual)',
              read_only=True),
    ParamSpec('bitrate', 0, 'bit rate (bit/s); 0: leave it to the interface (SocketCAN: set '
              'it with ip link, docs/can.md)', range=(0, 8_000_000), read_only=True),
    ParamSpec('reopen_backoff', 1.0, 'first wait before reopening a failed bus (s), doubled '
              'after each failed reopen', range=(0.01, 60.0)),
    ParamSpec('reopen_backoff_max', 16.0, 'longest wait between reopen attempts (s)',
              range=(0.01, 600.0)),
    ParamSpec('dbc', '', "CAN database; '' = config/lancelet_motor.dbc", read_only=True),
]
"""Bus parameters shared by motor_driver_node and plant_node (the emulated board)."""


def open_can_bus(node: Node, p: dict[str, Any]) -> ReconnectingBus:
    """The node's bus from CAN_PARAMS, opened now: a bus that cannot be opened refuses start-up
    with the parameters named; later failures are retried with back-off (never raised)."""
    if p['reopen_backoff_max'] < p['reopen_backoff']:
        raise param_error(node, 'reopen_backoff_max', p['reopen_backoff_max'],
                          f'is less than reopen_backoff ({p["reopen_backoff"]})')
    try:
        return ReconnectingBus.from_params(
            p['interface'], p['channel'], p['bitrate'] or None,
            initial_backoff=p['reopen_backoff'], max_backoff=p['reopen_backoff_max'],
            description=f'{p["interface"]}:{p["channel"]}')
    except can.CanInterfaceNotImplementedError as e:
        raise param_error(node, 'interface', p['interface'], f'cannot be used here: {e}') \
            from e
    except (can.CanError, OSError, ValueError) as e:
        raise ValueError(f'parameters interface={p["interface"]!r} channel={p["channel"]!r} '
                         f'bitrate={p["bitrate"]} of node {node.get_name()!r}: cannot open the '
                         f'CAN bus: {e} (docs/can.md: vcan0/can0 set-up)') from e


def load_protocol(node: Node, p: dict[str, Any]) -> Protocol:
    """The protocol of the `dbc` parameter (the DBC is the single source of the frames)."""
    try:
        return Protocol(p['dbc'] or None)
    except ValueError as e:
        raise param_error(node, 'dbc', p['dbc'], f'is not a usable CAN database: {e}') from e
