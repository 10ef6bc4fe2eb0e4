"""CAN link to the motor driver board: DBC protocol, bus opening, main-board driver, board emulator.

ROS-free; the motor_driver_node and plant_node wrap these. See docs/can.md.
"""
from lancelet_ros.canbus.board import MotorBoardEmulator
from lancelet_ros.canbus.bus import (
    ReconnectingBus,
    open_bus,
    socketcan_available,
    socketcan_unavailable_reason,
)
from lancelet_ros.canbus.driver import MotorDriver, MotorState
from lancelet_ros.canbus.protocol import (
    ChecksumError,
    CounterError,
    CounterJumpError,
    CounterRepeatError,
    Fault,
    FrameError,
    FrameTypeError,
    LengthError,
    NodeState,
    Protocol,
    SignalRangeError,
    UnknownIdError,
)

__all__ = [
    'ChecksumError', 'CounterError', 'CounterJumpError', 'CounterRepeatError', 'Fault',
    'FrameError', 'FrameTypeError', 'LengthError', 'MotorBoardEmulator', 'MotorDriver',
    'MotorState', 'NodeState', 'Protocol', 'ReconnectingBus', 'SignalRangeError',
    'UnknownIdError', 'open_bus', 'socketcan_available', 'socketcan_unavailable_reason',
]
