"""Motor-driver-board side of the link, as the plant runs it on the same bus.

`MotorBoardEmulator` decodes MOTOR_COMMAND frames, refuses bad ones (checksum, length, range,
counter) with the CommandError fault bit, applies its own watchdog (zero duty when valid
commands stop) and sends MOTOR_STATUS frames with the speeds and currents that the plant's pump
model supplies, plus its heartbeat. Time is the `now` [s] passed in; no threads.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import can

from lancelet_ros.canbus.bus import ReconnectingBus, as_reconnecting
from lancelet_ros.canbus.driver import (
    DEFAULT_WATCHDOG_TIMEOUT,
    TIME_EPS,
    check_n_jets,
    check_timeout,
)
from lancelet_ros.canbus.protocol import (
    FRAME_ERROR_KINDS,
    MOTOR_BOARD,
    CommandFrame,
    CounterCheck,
    Fault,
    FrameError,
    HeartbeatFrame,
    NodeState,
    Protocol,
    RollingCounter,
)

# Faults the plant reports that mean the board cannot drive (heartbeat FAULT); the board's own
# watchdog and command-error bits are reported through WATCHDOG_STOP and the status bits.
_HARD_FAULTS = Fault.OVERCURRENT | Fault.UNDERVOLTAGE | Fault.OVERTEMPERATURE | Fault.STALL


class MotorBoardEmulator:
    """Emulated motor driver board: latest valid commanded duties, status and heartbeat out.

    Call `poll(now)` every plant step (it also runs the watchdog), `send_status(...)` every
    step (it sends at the status period of the DBC), and `tick(now)` for the heartbeat.
    """

    def __init__(self, bus: can.BusABC | ReconnectingBus, protocol: Protocol | None = None,
                 n_jets: int = 4, watchdog_timeout: float = DEFAULT_WATCHDOG_TIMEOUT,
                 command_error_hold: float = 0.5, heartbeat_period: float | None = None,
                 max_frames_per_poll: int = 256) -> None:
        self.bus = as_reconnecting(bus)
        self.protocol = protocol or Protocol()
        self.n_jets = check_n_jets(n_jets)
        self.watchdog_timeout = check_timeout('watchdog_timeout', watchdog_timeout)
        # CommandError stays set this long [s] after the last refused command, so a status
        # frame carries it even if the refused frame was followed at once by a good one.
        self.command_error_hold = check_timeout('command_error_hold', command_error_hold)
        self.heartbeat_period = check_timeout(
            'heartbeat_period', heartbeat_period or self.protocol.heartbeat_period)
        self.max_frames_per_poll = int(max_frames_per_poll)
        self._tx_counter = RollingCounter()
        self._rx_counters = CounterCheck()
        self._commanded = (0.0,) * self.n_jets
        self._start: float | None = None
        self._last_now = 0.0
        self._last_command: float | None = None
        self._last_command_error: float | None = None
        self._watchdog_tripped = False
        self._next_status: float | None = None
        self._next_heartbeat: float | None = None
        self._plant_faults = Fault.NONE
        self._main_state: NodeState | None = None
        self._main_stamp: float | None = None
        self._counts: dict[str, int] = {
            'tx_frames': 0, 'tx_status': 0, 'tx_heartbeats': 0, 'tx_failed': 0,
            'rx_frames': 0, 'rx_commands': 0, 'rx_heartbeats': 0,
            **{f'rx_{kind}': 0 for kind in FRAME_ERROR_KINDS},
            'rx_unexpected': 0, 'commands_refused': 0, 'watchdog_trips': 0}
        self.last_frame_error = ''

    # -- public API -------------------------------------------------------------------------
    def poll(self, now: float) -> int:
        """Drain received frames, apply valid commands, run the watchdog; frames read."""
        self._see(now)
        n = 0
        while n < self.max_frames_per_poll:
            msg = self.bus.recv(now)
            if msg is None:
                break
            n += 1
            self._counts['rx_frames'] += 1
            self._handle(msg, now)
        self._run_watchdog(now)
        return n

    @property
    def duties(self) -> tuple[float, ...]:
        """Duty the board applies to each jet: the last valid command, zero after the watchdog."""
        return (0.0,) * self.n_jets if self._watchdog_tripped else self._commanded

    @property
    def watchdog_tripped(self) -> bool:
        return self._watchdog_tripped

    def faults(self, now: float) -> Fault:
        """The board's own fault bits: watchdog timeout, recent command error."""
        out = Fault.NONE
        if self._watchdog_tripped:
            out |= Fault.WATCHDOG_TIMEOUT
        if self._last_command_error is not None and \
                now - self._last_command_error <= self.command_error_hold:
            out |= Fault.COMMAND_ERROR
        return out

    def status_due(self, now: float) -> bool:
        """Whether `send_status(now, ...)` would send (the status period has elapsed): the
        plant computes the pump readings only then."""
        if self._start is None or now < self._last_now:
            return True         # first call or time restarted: _see starts the schedule anew
        return self._next_status is None or now >= self._next_status - TIME_EPS

    def send_status(self, now: float, speeds: Sequence[float], currents: Sequence[float],
                    voltage: float, faults: Fault | int | Sequence[Fault | int] | None = None,
                    force: bool = False) -> int:
        """Send one MOTOR_STATUS per jet if the status period has elapsed (or `force`).

        speeds [rpm] and currents [A] per jet from the pump model, supply `voltage` [V];
        `faults`: plant-side faults, one value for all jets or one per jet; the board's own
        watchdog and command-error bits are added. Returns the number of frames sent.
        """
        self._see(now)
        speeds, currents = list(speeds), list(currents)
        if len(speeds) != self.n_jets or len(currents) != self.n_jets:
            raise ValueError(f'speeds and currents need {self.n_jets} values each, got '
                             f'{len(speeds)} and {len(currents)}')
        # fault bits as plain ints (Fault validates them): IntFlag operators are Python calls
        if faults is None:
            per_jet = [0] * self.n_jets
        elif isinstance(faults, int):
            per_jet = [int(Fault(faults))] * self.n_jets
        else:
            per_jet = [int(Fault(f)) for f in faults]
            if len(per_jet) != self.n_jets:
                raise ValueError(f'faults needs {self.n_jets} values, got {len(per_jet)}')
        if not force and self._next_status is not None and now < self._next_status - TIME_EPS:
            return 0
        base = now if self._next_status is None else self._next_status
        nxt = base + self.protocol.status_period
        self._next_status = nxt if nxt > now else now + self.protocol.status_period
        own = int(self.faults(now))
        plant = 0
        msgs = []
        counter, ids, encode = self._tx_counter, self.protocol.status_ids, \
            self.protocol.encode_status
        for jet in range(self.n_jets):
            plant |= per_jet[jet]
            # Encode all first: a bad reading raises before any frame of the set goes out.
            msgs.append(encode(jet, speeds[jet], currents[jet], voltage, per_jet[jet] | own,
                               counter.next(ids[jet])))
        self._plant_faults = Fault(plant)
        sent = 0
        for msg in msgs:
            if self._send(msg, now):
                sent += 1
                self._counts['tx_status'] += 1
        return sent

    def tick(self, now: float) -> None:
        """Bus upkeep, watchdog and MOTOR_HEARTBEAT at its period."""
        self._see(now)
        self.bus.maintain(now)
        self._run_watchdog(now)
        if self._next_heartbeat is None or now >= self._next_heartbeat - TIME_EPS:
            if self._send(self.protocol.encode_heartbeat(
                    MOTOR_BOARD, self.state, self._tx_counter.next(self.protocol.motor_heartbeat_id)),
                now):
                self._counts['tx_heartbeats'] += 1
            base = now if self._next_heartbeat is None else self._next_heartbeat
            nxt = base + self.heartbeat_period
            self._next_heartbeat = nxt if nxt > now else now + self.heartbeat_period

    @property
    def state(self) -> NodeState:
        """Board state announced in MOTOR_HEARTBEAT."""
        if self._plant_faults & _HARD_FAULTS:
            return NodeState.FAULT
        if self._last_command is None:
            return NodeState.IDLE
        return NodeState.WATCHDOG_STOP if self._watchdog_tripped else NodeState.ACTIVE

    @property
    def main_state(self) -> NodeState | None:
        """State from the last MAIN_HEARTBEAT (None if none received)."""
        return self._main_state

    @property
    def stats(self) -> dict[str, Any]:
        return {**self._counts, 'watchdog_tripped': self._watchdog_tripped, **self.bus.stats,
                'last_frame_error': self.last_frame_error}

    # -- internals --------------------------------------------------------------------------
    def _see(self, now: float) -> None:
        if self._start is None or now < self._last_now:
            self._start = now
            self._last_command = None
            self._last_command_error = None
            self._next_status = None
            self._next_heartbeat = None
        self._last_now = now

    def _run_watchdog(self, now: float) -> None:
        since = self._last_command if self._last_command is not None else self._start
        expired = now - since > self.watchdog_timeout
        if expired and not self._watchdog_tripped:
            self._counts['watchdog_trips'] += 1
        self._watchdog_tripped = expired
        if expired:
            # A later command must be fresh: never resume on an old duty.
            self._commanded = (0.0,) * self.n_jets

    def _send(self, msg: can.Message, now: float) -> bool:
        if self.bus.send(msg, now):
            self._counts['tx_frames'] += 1
            return True
        self._counts['tx_failed'] += 1
        return False

    def _handle(self, msg: can.Message, now: float) -> None:
        try:
            frame = self.protocol.decode(msg, self._rx_counters)
        except FrameError as e:
            self._counts[f'rx_{e.kind}'] += 1
            self.last_frame_error = str(e)
            if e.arbitration_id == self.protocol.command_id:
                self._counts['commands_refused'] += 1
                self._last_command_error = now
            return
        if isinstance(frame, CommandFrame):
            self._commanded = frame.duties[:self.n_jets]
            self._last_command = now
            self._watchdog_tripped = False
            self._counts['rx_commands'] += 1
        elif isinstance(frame, HeartbeatFrame) and frame.sender != MOTOR_BOARD:
            self._main_state = frame.state
            self._main_stamp = now
            self._counts['rx_heartbeats'] += 1
        else:
            self._counts['rx_unexpected'] += 1
            self.last_frame_error = f'frame 0x{frame.arbitration_id:03X} ' \
                f'({self.protocol.name(frame.arbitration_id)}) not expected by the motor board'
