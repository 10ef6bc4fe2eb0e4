"""The CAN side every node on the motor link shares (motor_driver_node and plant_node's
emulated board): bus parameters, opening the bus, loading the DBC (docs/can.md)."""
from __future__ import annotations

import math
from typing import Any

import can
from rclpy.node import Node
from rclpy.utilities import get_default_context

from lancelet_ros.canbus import Protocol, ReconnectingBus
from lancelet_ros.nodes.params import ParamSpec
from lancelet_ros.nodes.run import param_error

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
"""Pump speed on the bus (MOTOR_STATUS, rpm) to JointState velocity (rad/s)."""

# python-can interface names a node may open (never udp_multicast: it leaves the machine).
# remote: python-can-remote's client, channel ws://127.0.0.1:PORT/ of a CAN server
# (python-can-remote's, which `lancelet launch --can remote` starts): the bus between
# processes where the kernel has no SocketCAN.
INTERFACES = ('socketcan', 'virtual', 'remote', 'slcan', 'pcan', 'kvaser', 'vector', 'ixxat',
              'gs_usb', 'socketcand', 'serial', 'neovi', 'cantact', 'usb2can', 'canalystii')

CAN_PARAMS = [
    ParamSpec('interface', 'socketcan', 'python-can interface: socketcan for vcan0/can0 '
              '(hardware in the loop), remote for a CAN server between processes without '
              'SocketCAN, virtual for in-process runs and tests',
              choices=INTERFACES, read_only=True),
    ParamSpec('channel', 'vcan0', 'CAN channel (vcan0, can0; ws://127.0.0.1:PORT/ for remote; '
              'any name for virtual)', read_only=True),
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
        bus = ReconnectingBus.from_params(
            p['interface'], p['channel'], p['bitrate'] or None,
            initial_backoff=p['reopen_backoff'], max_backoff=p['reopen_backoff_max'],
            description=f'{p["interface"]}:{p["channel"]}')
    except can.CanInterfaceNotImplementedError as e:
        raise param_error(node, 'interface', p['interface'], f'cannot be used here: {e}') \
            from e
    except (can.CanError, OSError, ValueError) as e:
        hint = ('is the CAN server running? `lancelet launch --can remote` starts one; '
                'docs/ros.md' if p['interface'] == 'remote' else 'docs/can.md: vcan0/can0 set-up')
        raise ValueError(f'parameters interface={p["interface"]!r} channel={p["channel"]!r} '
                         f'bitrate={p["bitrate"]} of node {node.get_name()!r}: cannot open the '
                         f'CAN bus: {e} ({hint})') from e
    if p['interface'] == 'virtual' and node.context is get_default_context():
        # a node of its own process (ros2 run, a console script): its virtual bus has no peer
        node.get_logger().warning(
            f"CAN interface 'virtual' (channel {p['channel']!r}) reaches only nodes in this "
            'process: a motor driver or plant_node in another process never hears it. Between '
            'processes use interface:=remote channel:=ws://127.0.0.1:PORT/ (a CAN server, '
            '`lancelet launch --can remote`) or socketcan (docs/ros.md)')
    return bus


def load_protocol(node: Node, p: dict[str, Any]) -> Protocol:
    """The protocol of the `dbc` parameter (the DBC is the single source of the frames)."""
    try:
        return Protocol(p['dbc'] or None)
    except ValueError as e:
        raise param_error(node, 'dbc', p['dbc'], f'is not a usable CAN database: {e}') from e
