"""The main board <-> motor driver board CAN protocol: config/lancelet_motor.dbc through cantools.

Encoding builds `can.Message`s with the rolling counter and the CRC-8 checksum of the DBC;
decoding validates a received frame (frame type, id, DLC, checksum, signal range and, with a
`CounterCheck`, the rolling counter) and raises a `FrameError` subclass naming the id and the
offending value. Stateless apart from the `RollingCounter` / `CounterCheck` helpers.
"""
from __future__ import annotations

import copy
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import can
import cantools

from lancelet_ros.paths import config_path

COMMAND = 'MOTOR_COMMAND'
STATUS_PREFIX = 'MOTOR_STATUS_'
MAIN_HEARTBEAT = 'MAIN_HEARTBEAT'
MOTOR_HEARTBEAT = 'MOTOR_HEARTBEAT'
MAIN_BOARD = 'MAIN_BOARD'
MOTOR_BOARD = 'MOTOR_BOARD'
MAX_JETS = 4
COUNTER_MODULO = 16
# Duties a rounding error above 1 (e.g. 1 + 2e-16 out of an allocation) are clamped, not refused.
DUTY_TOLERANCE = 1e-9


class Fault(enum.IntFlag):
    """Fault bits of a MOTOR_STATUS frame."""

    NONE = 0
    OVERCURRENT = 1
    UNDERVOLTAGE = 2
    OVERTEMPERATURE = 4
    STALL = 8
    WATCHDOG_TIMEOUT = 16
    COMMAND_ERROR = 32


# Fault bit -> its 1-bit signal in the DBC.
FAULT_SIGNALS = {
    Fault.OVERCURRENT: 'Overcurrent',
    Fault.UNDERVOLTAGE: 'Undervoltage',
    Fault.OVERTEMPERATURE: 'Overtemperature',
    Fault.STALL: 'Stall',
    Fault.WATCHDOG_TIMEOUT: 'WatchdogTimeout',
    Fault.COMMAND_ERROR: 'CommandError',
}


class NodeState(enum.IntEnum):
    """State field of both heartbeats (value table NodeState of the DBC)."""

    BOOT = 0
    IDLE = 1
    ACTIVE = 2
    WATCHDOG_STOP = 3
    FAULT = 4


# ---------------------------------------------------------------------------------------------
# Errors. python-can lists "an invalid message was received" and "CRC failed" under
# CanOperationError, so a malformed frame is one.


class FrameError(can.CanOperationError):
    """A received frame that this protocol refuses. `kind` is a stable name for counting."""

    kind = 'frame'

    def __init__(self, message: str, arbitration_id: int | None = None) -> None:
        super().__init__(message)
        self.arbitration_id = arbitration_id


class FrameTypeError(FrameError):
    """Error, remote or CAN FD frame: the protocol uses classic data frames only."""

    kind = 'frame_type'


class UnknownIdError(FrameError):
    """Extended id, or a standard id that is not in the DBC."""

    kind = 'unknown_id'


class LengthError(FrameError):
    """DLC or payload length differs from the DBC."""

    kind = 'length'


class ChecksumError(FrameError):
    """CRC-8 in the last byte does not match the frame."""

    kind = 'checksum'


class SignalRangeError(FrameError):
    """A signal decodes outside its DBC range (e.g. duty 1.02, unknown state)."""

    kind = 'range'


class CounterError(FrameError):
    """Rolling counter did not advance by exactly 1."""

    kind = 'counter'

    def __init__(self, message: str, arbitration_id: int, counter: int, expected: int) -> None:
        super().__init__(message, arbitration_id)
        self.counter = counter
        self.expected = expected


class CounterJumpError(CounterError):
    """Counter skipped ahead (frames lost or a sender restarted)."""

    kind = 'counter_jump'


class CounterRepeatError(CounterError):
    """Counter did not change (a repeated or stuck frame)."""

    kind = 'counter_repeat'


_FAULT_BITS = tuple((int(bit), name) for bit, name in FAULT_SIGNALS.items())
_ALL_FAULT_BITS = sum(bit for bit, _ in _FAULT_BITS)

FRAME_ERROR_KINDS = ('frame_type', 'unknown_id', 'length', 'checksum', 'range',
                     'counter_jump', 'counter_repeat')


# ---------------------------------------------------------------------------------------------
# Checksum: CRC-8/SAE-J1850 (the AUTOSAR E2E profile 1 CRC): poly 0x1D, init 0xFF, not
# reflected, final XOR 0xFF. Covering the id as well catches a frame delivered under the wrong id.

def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table(0x1D)


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850 of `data` (check value 0x4B for b'123456789')."""
    crc = 0xFF
    for byte in data:
        crc = _CRC8_TABLE[crc ^ byte]
    return crc ^ 0xFF


def _crc8_of_id(arbitration_id: int) -> int:
    """The CRC register after the id's two bytes (big-endian 11 bits), before the payload."""
    crc = 0xFF
    for byte in ((arbitration_id >> 8) & 0x07, arbitration_id & 0xFF):
        crc = _CRC8_TABLE[crc ^ byte]
    return crc


_CRC8_OF_ID = tuple(_crc8_of_id(i) for i in range(0x800))



class CanFrame(can.Message):
    """A can.Message whose deep copy is a plain field copy. python-can's virtual bus
    deep-copies every frame for each receiver, and Message.__deepcopy__ goes through
    copy.deepcopy for the channel and the data; this one copies the same fields and bytes."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict | None) -> CanFrame:
        channel = self.channel
        if channel is not None and not isinstance(channel, (str, int)):
            channel = copy.deepcopy(channel, memo)
        return CanFrame(timestamp=self.timestamp, arbitration_id=self.arbitration_id,
                        is_extended_id=self.is_extended_id,
                        is_remote_frame=self.is_remote_frame,
                        is_error_frame=self.is_error_frame, channel=channel, dlc=self.dlc,
                        data=bytearray(self.data), is_fd=self.is_fd, is_rx=self.is_rx,
                        bitrate_switch=self.bitrate_switch,
                        error_state_indicator=self.error_state_indicator)


def frame_checksum(arbitration_id: int, payload: bytes) -> int:
    """Checksum byte of a frame: CRC over the 11-bit id (2 bytes, big-endian) + `payload`.

    `payload` is every data byte except the last (which carries the checksum).
    """
    crc, table = _CRC8_OF_ID[arbitration_id & 0x7FF], _CRC8_TABLE
    for byte in payload:
        crc = table[crc ^ byte]
    return crc ^ 0xFF


# ---------------------------------------------------------------------------------------------
# Decoded frames


@dataclass(frozen=True)
class CommandFrame:
    """MOTOR_COMMAND: duty of each jet (fraction, -1..1) and the counter."""

    arbitration_id: int
    duties: tuple[float, ...]
    counter: int


@dataclass(frozen=True)
class StatusFrame:
    """MOTOR_STATUS_<jet>: speed [rpm], current [A], supply voltage [V], faults."""

    arbitration_id: int
    jet: int
    speed_rpm: float
    current_a: float
    voltage_v: float
    faults: Fault
    counter: int


@dataclass(frozen=True)
class HeartbeatFrame:
    """MAIN_HEARTBEAT or MOTOR_HEARTBEAT: sender node name and its state."""

    arbitration_id: int
    sender: str
    state: NodeState
    counter: int


Frame = CommandFrame | StatusFrame | HeartbeatFrame


# ---------------------------------------------------------------------------------------------
# Counters


class RollingCounter:
    """Transmit side: the next 4-bit counter value of each frame id."""

    def __init__(self) -> None:
        self._next: dict[int, int] = {}

    def next(self, arbitration_id: int) -> int:
        value = self._next.get(arbitration_id, 0)
        self._next[arbitration_id] = (value + 1) % COUNTER_MODULO
        return value

    def reset(self) -> None:
        self._next.clear()


class CounterCheck:
    """Receive side: checks that each id's counter advances by exactly 1 (mod 16).

    The first frame of an id is accepted. After a jump the check resynchronises on the
    received value, so one lost frame costs one rejected frame, not all the following ones.
    """

    def __init__(self) -> None:
        self._last: dict[int, int] = {}

    def check(self, arbitration_id: int, counter: int, name: str = '') -> None:
        """Raise CounterJumpError / CounterRepeatError if `counter` is not the expected one."""
        last = self._last.get(arbitration_id)
        self._last[arbitration_id] = counter
        if last is None:
            return
        expected = (last + 1) % COUNTER_MODULO
        if counter == expected:
            return
        where = f'frame 0x{arbitration_id:03X}{f" ({name})" if name else ""}'
        if counter == last:
            raise CounterRepeatError(f'{where}: counter {counter} repeated, expected {expected}',
                                     arbitration_id, counter, expected)
        raise CounterJumpError(f'{where}: counter jumped to {counter}, expected {expected}',
                               arbitration_id, counter, expected)

    def reset(self, arbitration_id: int | None = None) -> None:
        """Forget one id's counter (or all), e.g. when the sender is known to have restarted."""
        if arbitration_id is None:
            self._last.clear()
        else:
            self._last.pop(arbitration_id, None)


# ---------------------------------------------------------------------------------------------
# Bit layout of one frame


class FrameCodec:
    """Packs and unpacks the signals of one DBC message whose signals are all little-endian
    integers (every message of lancelet_motor.dbc): the DBC's bit positions with each signal's
    own cantools conversion (scale, offset, rounding), so the bytes and values are exactly
    cantools' `Message.encode`/`decode` (tested) at a third of the cost: encoding and decoding
    run for every CAN frame of a simulation. `FrameCodec.for_message` falls back to cantools
    for any other message (big-endian, float, multiplexed)."""

    def __init__(self, message) -> None:
        self.message = message
        self.length = message.length
        self.fields = []
        for sig in message.signals:
            lo = -(1 << (sig.length - 1)) if sig.is_signed else 0
            hi = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
            kind, scale, offset = _conversion_kind(sig.conversion)
            self.fields.append((sig.name, sig.start, sig.length, (1 << sig.length) - 1,
                                sig.is_signed, lo, hi, kind, scale, offset))

    @staticmethod
    def supports(message) -> bool:
        from cantools.database.conversion import (
            IdentityConversion,
            LinearConversion,
            LinearIntegerConversion,
            NamedSignalConversion,
        )
        kinds = (IdentityConversion, LinearConversion, LinearIntegerConversion,
                 NamedSignalConversion)
        return (not message.is_container and not message.is_multiplexed()
                and all(s.byte_order == 'little_endian' and not s.conversion.is_float
                        and type(s.conversion) in kinds for s in message.signals))

    @classmethod
    def for_message(cls, message) -> FrameCodec:
        return cls(message) if cls.supports(message) else _CantoolsCodec(message)

    def encode(self, values: dict) -> bytearray:
        """Payload of the scaled signal `values` (every signal of the message)."""
        x = 0
        for name, start, _, mask, _, lo, hi, kind, scale, offset in self.fields:
            v = values[name]
            # cantools' numeric_scaled_to_raw of the signal's conversion, written out
            if kind == _IDENTITY:
                raw = round(v)
            elif kind == _LINEAR:
                raw = round((v - offset) / scale)
            else:                                   # _LINEAR_INTEGER
                r = v - offset
                quotient, remainder = divmod(r, scale)
                raw = round(quotient if remainder == 0 else r / scale)
            if not lo <= raw <= hi:
                raise ValueError(f'{self.message.name}.{name}: {values[name]} does not fit '
                                 f'in its {hi - lo + 1} raw values')
            x |= (raw & mask) << start
        return bytearray(x.to_bytes(self.length, 'little'))

    def decode(self, data: bytes) -> dict:
        """Scaled signal values of a payload of the message's length (choices not decoded)."""
        x = int.from_bytes(data, 'little')
        out = {}
        for name, start, length, mask, signed, _, _, kind, scale, offset in self.fields:
            raw = (x >> start) & mask
            if signed and raw >> (length - 1):
                raw -= 1 << length
            # cantools' raw_to_scaled (identity: the raw int itself)
            out[name] = raw if kind == _IDENTITY else raw * scale + offset
        return out


_IDENTITY, _LINEAR, _LINEAR_INTEGER = 0, 1, 2


def _conversion_kind(conversion) -> tuple[int, float, float]:
    """(kind, scale, offset) of an integer signal's cantools conversion (a value table's
    numbers convert as its inner conversion does)."""
    from cantools.database.conversion import (
        IdentityConversion,
        LinearConversion,
        LinearIntegerConversion,
        NamedSignalConversion,
    )
    if isinstance(conversion, NamedSignalConversion):
        conversion = conversion._conversion
    if isinstance(conversion, IdentityConversion):
        return _IDENTITY, 1, 0
    if isinstance(conversion, LinearIntegerConversion):
        return _LINEAR_INTEGER, conversion.scale, conversion.offset
    if isinstance(conversion, LinearConversion):
        return _LINEAR, conversion.scale, conversion.offset
    raise TypeError(f'unsupported cantools conversion {conversion!r}')


class _CantoolsCodec(FrameCodec):
    """The same interface through cantools itself (strict: every signal, in range)."""

    def __init__(self, message) -> None:
        self.message = message
        self.length = message.length

    def encode(self, values: dict) -> bytearray:
        return bytearray(self.message.encode(values, scaling=True, padding=False, strict=True))

    def decode(self, data: bytes) -> dict:
        return self.message.decode(data, decode_choices=False, scaling=True)


# ---------------------------------------------------------------------------------------------
# The protocol


def _check_counter_value(counter: int) -> int:
    if isinstance(counter, bool) or not isinstance(counter, int) \
            or not 0 <= counter < COUNTER_MODULO:
        raise ValueError(f'counter must be an int in [0, {COUNTER_MODULO - 1}], got {counter!r}')
    return counter


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} must be finite, got {value}')
    return value


def _where(m) -> str:
    return f'frame 0x{m.frame_id:03X} ({m.name})'


class Protocol:
    """Encoder/decoder of the Lancelet motor link, built from the DBC file.

    Attributes: `command_id`, `status_ids` (jet -> id), `main_heartbeat_id`,
    `motor_heartbeat_id`, periods `command_period`, `status_period`, `heartbeat_period` [s]
    (the DBC's GenMsgCycleTime), `duty_resolution` (duty per bit).
    """

    def __init__(self, dbc_path: str | None = None) -> None:
        self.dbc_path = dbc_path or config_path('lancelet_motor.dbc')
        try:
            self.db = cantools.database.load_file(self.dbc_path, database_format='dbc',
                                                  strict=True)
        except (OSError, cantools.database.Error) as e:
            raise ValueError(f'cannot load CAN database {self.dbc_path}: {e}') from e
        self._by_id = {m.frame_id: m for m in self.db.messages}
        self._codecs = {m.frame_id: FrameCodec.for_message(m) for m in self.db.messages}

        self._command = self._message(COMMAND)
        self.command_id = self._command.frame_id
        self._duty_signals = [f'Duty{i}' for i in range(MAX_JETS)]
        for name in self._duty_signals:
            self._signal(self._command, name)
        self.duty_resolution = float(self._command.get_signal_by_name('Duty0').scale)

        status = sorted((int(m.name[len(STATUS_PREFIX):]), m) for m in self.db.messages
                        if m.name.startswith(STATUS_PREFIX))
        if [jet for jet, _ in status] != list(range(MAX_JETS)):
            raise ValueError(f'{self.dbc_path}: expected {STATUS_PREFIX}0..{MAX_JETS - 1}, got '
                             f'{[m.name for _, m in status]}')
        self.status_ids = tuple(m.frame_id for _, m in status)
        self._status_jet = {m.frame_id: jet for jet, m in status}
        for _, m in status:
            for name in ('Speed', 'Current', 'Voltage', *FAULT_SIGNALS.values()):
                self._signal(m, name)

        self._heartbeats = {MAIN_BOARD: self._message(MAIN_HEARTBEAT),
                            MOTOR_BOARD: self._message(MOTOR_HEARTBEAT)}
        self.main_heartbeat_id = self._heartbeats[MAIN_BOARD].frame_id
        self.motor_heartbeat_id = self._heartbeats[MOTOR_BOARD].frame_id
        self._heartbeat_sender = {m.frame_id: s for s, m in self._heartbeats.items()}
        for m in self._heartbeats.values():
            self._signal(m, 'State')

        for m in self.db.messages:
            self._check_layout(m)
        # per jet: the status message and the (name, minimum, maximum) of its readings
        self._status_fields = [
            (m, tuple((name, float(m.get_signal_by_name(name).minimum),
                       float(m.get_signal_by_name(name).maximum))
                      for name in ('Speed', 'Current', 'Voltage')))
            for _, m in status]
        self.command_period = self._period(self._command)
        self.status_period = self._period(status[0][1])
        self.heartbeat_period = self._period(self._heartbeats[MAIN_BOARD])

    # -- DBC checks -------------------------------------------------------------------------
    def _message(self, name: str):
        try:
            return self.db.get_message_by_name(name)
        except KeyError:
            raise ValueError(f'{self.dbc_path}: message {name} missing') from None

    def _signal(self, message, name: str):
        try:
            return message.get_signal_by_name(name)
        except KeyError:
            raise ValueError(f'{self.dbc_path}: {message.name} has no signal {name}') from None

    def _check_layout(self, m) -> None:
        """Every frame: standard id, Counter 4 bits, Checksum = the whole last byte."""
        if m.is_extended_frame or m.frame_id > 0x7FF:
            raise ValueError(f'{self.dbc_path}: {m.name} must have a standard 11-bit id')
        counter = self._signal(m, 'Counter')
        checksum = self._signal(m, 'Checksum')
        if counter.length != 4:
            raise ValueError(f'{self.dbc_path}: {m.name}.Counter must be 4 bits')
        if (checksum.start, checksum.length, checksum.byte_order) != \
                (8 * (m.length - 1), 8, 'little_endian'):
            raise ValueError(f'{self.dbc_path}: {m.name}.Checksum must fill the last byte')

    def _period(self, m) -> float:
        if not m.cycle_time:
            raise ValueError(f'{self.dbc_path}: {m.name} has no GenMsgCycleTime')
        return m.cycle_time / 1000.0

    # -- encoding ---------------------------------------------------------------------------
    def _build(self, m, signals: dict, counter: int) -> can.Message:
        signals['Counter'] = _check_counter_value(counter)
        signals['Checksum'] = 0
        data = self._codecs[m.frame_id].encode(signals)
        data[-1] = frame_checksum(m.frame_id, bytes(data[:-1]))
        return CanFrame(arbitration_id=m.frame_id, is_extended_id=False, data=data,
                        dlc=len(data))

    def check_duties(self, duties: Sequence[float]) -> tuple[float, ...]:
        """Validated duties, 1..4 jets, each finite in [-1, 1]; ValueError names the jet."""
        try:
            values = [float(d) for d in duties]
        except (TypeError, ValueError) as e:
            raise ValueError(f'duties must be a sequence of numbers, got {duties!r}') from e
        if not 1 <= len(values) <= MAX_JETS:
            raise ValueError(f'duties must have 1..{MAX_JETS} entries, got {len(values)}')
        out = []
        for jet, d in enumerate(values):
            if not math.isfinite(d):
                raise ValueError(f'duty of jet {jet} must be finite, got {d}')
            if abs(d) > 1.0 + DUTY_TOLERANCE:
                raise ValueError(f'duty of jet {jet} must be in [-1, 1], got {d}')
            out.append(min(1.0, max(-1.0, d)))
        return tuple(out)

    def encode_command(self, duties: Sequence[float], counter: int) -> can.Message:
        """MOTOR_COMMAND with `duties` (jets 0.., missing jets sent as 0) and `counter`."""
        values = list(self.check_duties(duties)) + [0.0] * MAX_JETS
        signals = {name: values[i] for i, name in enumerate(self._duty_signals)}
        return self._build(self._command, signals, counter)

    def encode_status(self, jet: int, speed_rpm: float, current_a: float, voltage_v: float,
                      faults: Fault | int = Fault.NONE, counter: int = 0) -> can.Message:
        """MOTOR_STATUS_<jet>. Finite readings beyond a field's range saturate, as an ADC does."""
        if isinstance(jet, bool) or not isinstance(jet, int) or not 0 <= jet < MAX_JETS:
            raise ValueError(f'jet must be an int in [0, {MAX_JETS - 1}], got {jet!r}')
        faults = int(faults)
        if faults & ~_ALL_FAULT_BITS:
            raise ValueError(f'faults has unknown bits: 0x{faults:02X}')
        m, fields = self._status_fields[jet]
        signals = {}
        for (name, lo, hi), value in zip(fields, (speed_rpm, current_a, voltage_v)):
            signals[name] = min(hi, max(lo, _finite(f'{name} of jet {jet}', value)))
        for bit, name in _FAULT_BITS:
            signals[name] = 1 if faults & bit else 0
        return self._build(m, signals, counter)

    def encode_heartbeat(self, sender: str, state: NodeState | int, counter: int) -> can.Message:
        """MAIN_HEARTBEAT (sender 'MAIN_BOARD') or MOTOR_HEARTBEAT (sender 'MOTOR_BOARD')."""
        if sender not in self._heartbeats:
            raise ValueError(f'sender must be one of {sorted(self._heartbeats)}, got {sender!r}')
        try:
            state = NodeState(state)
        except ValueError:
            raise ValueError(f'state must be a NodeState, got {state!r}') from None
        return self._build(self._heartbeats[sender], {'State': int(state)}, counter)

    # -- decoding ---------------------------------------------------------------------------
    def name(self, arbitration_id: int) -> str:
        """DBC name of an id ('' if unknown)."""
        m = self._by_id.get(arbitration_id)
        return m.name if m is not None else ''

    def decode(self, msg: can.Message, counters: CounterCheck | None = None) -> Frame:
        """Validate and decode a received frame; raise a FrameError subclass if it is bad.

        Checks in order: frame type, id, length, checksum, signal ranges, then the rolling
        counter if `counters` is given (a frame failing an earlier check does not touch it).
        """
        aid = msg.arbitration_id
        if msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
            kind = 'error' if msg.is_error_frame else 'remote' if msg.is_remote_frame else 'FD'
            raise FrameTypeError(f'frame 0x{aid:03X}: {kind} frame not used by this protocol', aid)
        if msg.is_extended_id:
            raise UnknownIdError(f'frame 0x{aid:08X}: extended id not in the protocol', aid)
        m = self._by_id.get(aid)
        if m is None:
            raise UnknownIdError(f'frame 0x{aid:03X}: id not in {self.dbc_path}', aid)
        data = bytes(msg.data)
        if msg.dlc != m.length or len(data) != m.length:
            raise LengthError(f'{_where(m)}: DLC {msg.dlc} with {len(data)} data bytes, '
                              f'expected {m.length}', aid)
        expected = frame_checksum(aid, data[:-1])
        if data[-1] != expected:
            raise ChecksumError(f'{_where(m)}: checksum 0x{data[-1]:02X}, expected '
                                f'0x{expected:02X}', aid)
        s = self._codecs[aid].decode(data)
        frame = self._to_frame(m, s)
        if counters is not None:
            counters.check(aid, frame.counter, m.name)
        return frame

    def _to_frame(self, m, s: dict) -> Frame:
        aid = m.frame_id
        counter = int(s['Counter'])
        if aid == self.command_id:
            duties = tuple(float(s[name]) for name in self._duty_signals)
            for jet, d in enumerate(duties):
                if abs(d) > 1.0:
                    raise SignalRangeError(f'{_where(m)}: duty of jet {jet} is {d}, outside '
                                           '[-1, 1]', aid)
            return CommandFrame(aid, duties, counter)
        if aid in self._status_jet:
            bits = 0
            for bit, name in _FAULT_BITS:
                if s[name]:
                    bits |= bit
            return StatusFrame(aid, self._status_jet[aid], float(s['Speed']),
                               float(s['Current']), float(s['Voltage']), Fault(bits), counter)
        state = int(s['State'])
        try:
            state = NodeState(state)
        except ValueError:
            raise SignalRangeError(f'{_where(m)}: state {state} is not a NodeState',
                                   aid) from None
        return HeartbeatFrame(aid, self._heartbeat_sender[aid], state, counter)
