"""Main-board side of the motor link: duty commands out, motor status in, watchdog, heartbeat.

`MotorDriver` is the ROS-free core of motor_driver_node. It never raises a bus error or a
malformed-frame error into the caller: both are counted in `stats`. Only a bad argument (a NaN
or out-of-range duty, a wrong jet count) raises ValueError. Time is the `now` [s] passed in.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import can

from lancelet_ros.canbus.bus import ReconnectingBus, as_reconnecting
from lancelet_ros.canbus.protocol import (
    FRAME_ERROR_KINDS,
    MAIN_BOARD,
    CounterCheck,
    Fault,
    FrameError,
    HeartbeatFrame,
    NodeState,
    Protocol,
    RollingCounter,
    StatusFrame,
)

DEFAULT_WATCHDOG_TIMEOUT = 0.2
# Periodic sends are due this much early, so that periods summed in floating point (0.1 + 0.1 +
# 0.1 > 0.3) do not slip a whole timer tick.
TIME_EPS = 1e-9


@dataclass(frozen=True)
class MotorState:
    """Last status of one jet: speed [rpm], current [A], supply [V], faults, stamp [s].

    `stamp` is the `now` of the poll that received it (None: nothing received yet).
    """

    jet: int
    speed_rpm: float = 0.0
    current_a: float = 0.0
    voltage_v: float = 0.0
    faults: Fault = Fault.NONE
    stamp: float | None = None

    def age(self, now: float) -> float:
        """Seconds since this status arrived (inf if never)."""
        return float('inf') if self.stamp is None else now - self.stamp


def check_n_jets(n_jets: int) -> int:
    if isinstance(n_jets, bool) or n_jets not in (3, 4):
        raise ValueError(f'n_jets must be 3 or 4, got {n_jets!r}')
    return int(n_jets)


def check_timeout(name: str, value: float) -> float:
    value = float(value)
    if not value > 0 or value == float('inf'):
        raise ValueError(f'{name} must be a positive finite time [s], got {value}')
    return value


class MotorDriver:
    """Sends duty cycles to the motor board and decodes its status.

    Call `command(duties, now)` from the control loop, and `poll(now)` and `tick(now)` from a
    timer (at least at the command rate). If `command` is not called for `watchdog_timeout`
    [s], `tick` sends zero duty (at the command frame's rate) and reports the watchdog active.
    """

    def __init__(self, bus: can.BusABC | ReconnectingBus, protocol: Protocol | None = None,
                 n_jets: int = 4, watchdog_timeout: float = DEFAULT_WATCHDOG_TIMEOUT,
                 heartbeat_period: float | None = None, max_frames_per_poll: int = 256) -> None:
        self.bus = as_reconnecting(bus)
        self.protocol = protocol or Protocol()
        self.n_jets = check_n_jets(n_jets)
        self.watchdog_timeout = check_timeout('watchdog_timeout', watchdog_timeout)
        self.heartbeat_period = check_timeout(
            'heartbeat_period', heartbeat_period or self.protocol.heartbeat_period)
        if max_frames_per_poll < 1:
            raise ValueError(f'max_frames_per_poll must be >= 1, got {max_frames_per_poll}')
        self.max_frames_per_poll = int(max_frames_per_poll)
        self.fault = False  # set by the node to announce FAULT in the main heartbeat
        self._tx_counter = RollingCounter()
        self._rx_counters = CounterCheck()
        self._motors = [MotorState(jet) for jet in range(self.n_jets)]
        self._board_state: NodeState | None = None
        self._board_stamp: float | None = None
        self._start: float | None = None
        self._last_now = 0.0
        self._last_command: float | None = None
        self._last_zero_sent: float | None = None
        self._next_heartbeat: float | None = None
        self._watchdog_active = False
        self._duties = (0.0,) * self.n_jets
        self._counts: dict[str, int] = {
            'tx_frames': 0, 'tx_commands': 0, 'tx_repeats': 0, 'tx_zero_commands': 0,
            'tx_heartbeats': 0,
            'tx_failed': 0, 'rx_frames': 0, 'rx_status': 0, 'rx_heartbeats': 0,
            **{f'rx_{kind}': 0 for kind in FRAME_ERROR_KINDS},
            'rx_unexpected': 0, 'watchdog_trips': 0}
        self.last_frame_error = ''

    # -- public API -------------------------------------------------------------------------
    def command(self, duties: Sequence[float], now: float) -> bool:
        """Send duty cycles (one per jet, each in [-1, 1]); True if the frame went out.

        A bad duty raises ValueError and sends nothing, so the watchdog still runs out.
        """
        self._see(now)  # a refused command still starts the watchdog clock
        duties = self.protocol.check_duties(duties)
        if len(duties) != self.n_jets:
            raise ValueError(f'expected {self.n_jets} duties, got {len(duties)}')
        self._last_command = now
        if self._watchdog_active:
            self._watchdog_active = False
        self._duties = duties
        sent = self._send_command(duties, now)
        if sent:
            self._counts['tx_commands'] += 1
        return sent

    def repeat(self, now: float) -> bool:
        """Send the last commanded duties again (cyclic transmission between two slower
        control updates) without feeding the watchdog; True if a frame went out.

        Sends nothing before the first command, once the command is older than the watchdog
        timeout, or while the watchdog holds zero duty (then `tick` sends the zeros).
        """
        self._see(now)
        if self._last_command is None or self._watchdog_active or \
                now - self._last_command > self.watchdog_timeout:
            return False
        sent = self._send_command(self._duties, now)
        if sent:
            self._counts['tx_repeats'] += 1
        return sent

    def poll(self, now: float) -> int:
        """Drain received frames without blocking; returns how many were read."""
        self._see(now)
        n = 0
        while n < self.max_frames_per_poll:
            msg = self.bus.recv(now)
            if msg is None:
                break
            n += 1
            self._counts['rx_frames'] += 1
            self._handle(msg, now)
        return n

    def tick(self, now: float) -> bool:
        """Bus upkeep, watchdog and heartbeat. Returns True while the watchdog holds zero duty."""
        self._see(now)
        self.bus.maintain(now)
        since = self._last_command if self._last_command is not None else self._start
        if now - since > self.watchdog_timeout:
            if not self._watchdog_active:
                self._watchdog_active = True
                self._counts['watchdog_trips'] += 1
                self._last_zero_sent = None
            self._duties = (0.0,) * self.n_jets
            if self._last_zero_sent is None or \
                    now - self._last_zero_sent >= self.protocol.command_period - TIME_EPS:
                if self._send_command(self._duties, now):
                    self._counts['tx_zero_commands'] += 1
                self._last_zero_sent = now
        if self._next_heartbeat is None or now >= self._next_heartbeat - TIME_EPS:
            if self._send(self.protocol.encode_heartbeat(
                    MAIN_BOARD, self.state, self._tx_counter.next(self.protocol.main_heartbeat_id)),
                now):
                self._counts['tx_heartbeats'] += 1
            # Next beat one period on from the schedule, not from now, so the rate holds when
            # ticks are late; resynchronise after a long gap.
            base = now if self._next_heartbeat is None else self._next_heartbeat
            nxt = base + self.heartbeat_period
            self._next_heartbeat = nxt if nxt > now else now + self.heartbeat_period
        return self._watchdog_active

    @property
    def state(self) -> NodeState:
        """Main board state announced in MAIN_HEARTBEAT."""
        if self.fault:
            return NodeState.FAULT
        if self._watchdog_active:
            return NodeState.WATCHDOG_STOP if self._last_command is not None else NodeState.IDLE
        return NodeState.ACTIVE if self._last_command is not None else NodeState.IDLE

    @property
    def watchdog_active(self) -> bool:
        return self._watchdog_active

    @property
    def duties(self) -> tuple[float, ...]:
        """Duties last sent (zero while the watchdog holds)."""
        return self._duties

    @property
    def motor_state(self) -> tuple[MotorState, ...]:
        """Latest status of each jet."""
        return tuple(self._motors)

    @property
    def board_state(self) -> NodeState | None:
        """State from the last MOTOR_HEARTBEAT (None if none received)."""
        return self._board_state

    def board_heartbeat_age(self, now: float) -> float:
        """Seconds since the last MOTOR_HEARTBEAT (inf if never)."""
        return float('inf') if self._board_stamp is None else now - self._board_stamp

    @property
    def faults(self) -> Fault:
        """Union of the fault bits of all jets."""
        out = Fault.NONE
        for m in self._motors:
            out |= m.faults
        return out

    def count(self, name: str) -> int:
        """One of the frame counts of `stats` ('tx_commands', 'rx_status', ...), without
        building the whole dictionary (the node reads two of them every bus tick)."""
        return self._counts[name]

    @property
    def stats(self) -> dict[str, Any]:
        """Frame counts (tx/rx, each rx error kind), watchdog and bus state, for diagnostics."""
        return {**self._counts, 'watchdog_active': self._watchdog_active, **self.bus.stats,
                'last_frame_error': self.last_frame_error}

    # -- internals --------------------------------------------------------------------------
    def _see(self, now: float) -> None:
        if self._start is None or now < self._last_now:
            # First call, or sim time restarted: run the watchdog and heartbeat on this clock.
            self._start = now
            self._last_command = None
            self._next_heartbeat = None
            self._last_zero_sent = None
        self._last_now = now

    def _send(self, msg: can.Message, now: float) -> bool:
        if self.bus.send(msg, now):
            self._counts['tx_frames'] += 1
            return True
        self._counts['tx_failed'] += 1
        return False

    def _send_command(self, duties: tuple[float, ...], now: float) -> bool:
        counter = self._tx_counter.next(self.protocol.command_id)
        return self._send(self.protocol.encode_command(duties, counter), now)

    def _handle(self, msg: can.Message, now: float) -> None:
        try:
            frame = self.protocol.decode(msg, self._rx_counters)
        except FrameError as e:
            self._counts[f'rx_{e.kind}'] += 1
            self.last_frame_error = str(e)
            return
        if isinstance(frame, StatusFrame) and frame.jet < self.n_jets:
            self._motors[frame.jet] = MotorState(frame.jet, frame.speed_rpm, frame.current_a,
                                                 frame.voltage_v, frame.faults, now)
            self._counts['rx_status'] += 1
        elif isinstance(frame, HeartbeatFrame) and frame.sender != MAIN_BOARD:
            self._board_state = frame.state
            self._board_stamp = now
            self._counts['rx_heartbeats'] += 1
        else:
            # Our own frame types from another sender, or a jet this vehicle does not have.
            self._counts['rx_unexpected'] += 1
            self.last_frame_error = f'frame 0x{frame.arbitration_id:03X} ' \
                f'({self.protocol.name(frame.arbitration_id)}) not expected by the main board'
