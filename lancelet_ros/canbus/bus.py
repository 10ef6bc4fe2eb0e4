"""Opening a python-can bus from parameters, and a bus wrapper that survives bus errors.

`ReconnectingBus` is what the nodes use: `send` / `recv` never raise a bus error into the
caller; a failure is counted, the bus is marked down and reopened after an exponential
back-off. All timing uses the `now` [s] passed in (sim time or wall clock), no threads.
"""
from __future__ import annotations

import os
import socket
from collections.abc import Callable
from typing import Any

import can

# Errors that mean "the bus is unusable", as opposed to a bug in the caller (ValueError,
# TypeError), which must still raise.
BUS_ERRORS = (can.CanError, OSError)


def open_bus(interface: str, channel: str | int | None, bitrate: int | None = None,
             **kwargs: Any) -> can.BusABC:
    """Open a python-can bus, e.g. ('socketcan', 'vcan0') or ('virtual', 'test').

    Raises ValueError for a bad parameter; CanInterfaceNotImplementedError and
    CanInitializationError (python-can's) with a message naming interface and channel.
    """
    if not isinstance(interface, str) or not interface:
        raise ValueError(f'CAN interface must be a non-empty string, got {interface!r}')
    if bitrate is not None and (isinstance(bitrate, bool) or not isinstance(bitrate, int)
                                or bitrate <= 0):
        raise ValueError(f'CAN bitrate must be a positive int [bit/s], got {bitrate!r}')
    if bitrate is not None:
        kwargs['bitrate'] = bitrate
    where = f'interface={interface!r} channel={channel!r}'
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except can.CanInterfaceNotImplementedError as e:
        raise can.CanInterfaceNotImplementedError(
            f'CAN {where} not available here: {e}') from e
    except can.CanInitializationError as e:
        raise can.CanInitializationError(f'cannot open CAN {where}: {e}',
                                         getattr(e, 'error_code', None)) from e
    except OSError as e:
        raise can.CanInitializationError(f'cannot open CAN {where}: {e}', e.errno) from e


def socketcan_unavailable_reason(channel: str | None = None) -> str | None:
    """Why SocketCAN (and `channel`, if given) cannot be used here, or None if it can."""
    if not hasattr(socket, 'AF_CAN'):
        return 'SocketCAN unavailable: socket.AF_CAN missing (no kernel/Python CAN support)'
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.close()
    except OSError as e:
        # Python was built with AF_CAN but the kernel has no CAN support (or it is not loaded).
        return f'SocketCAN unavailable: cannot open a CAN_RAW socket ({e})'
    if channel is not None and not os.path.exists(os.path.join('/sys/class/net', channel)):
        return f'SocketCAN interface {channel} does not exist (see docs/can.md for ip link)'
    return None


def socketcan_available(channel: str | None = None) -> bool:
    """True where SocketCAN works (and `channel`, e.g. 'vcan0', exists)."""
    return socketcan_unavailable_reason(channel) is None


class ReconnectingBus:
    """A python-can bus that is reopened with exponential back-off after an error.

    Built from `opener` (a callable returning a fresh bus), or around an existing `bus`
    (dependency injection): without an opener, "reopening" resumes the same bus object after
    the back-off, which recovers transient errors such as a full transmit buffer.

    Back-off: `initial_backoff` [s] after the first error, doubled after each failed reopen
    (or each error before the reopened bus has carried a frame), capped at `max_backoff`.
    """

    def __init__(self, opener: Callable[[], can.BusABC] | None = None, *,
                 bus: can.BusABC | None = None, initial_backoff: float = 1.0,
                 max_backoff: float = 16.0, send_timeout: float = 0.0,
                 description: str = '') -> None:
        if opener is None and bus is None:
            raise ValueError('ReconnectingBus needs an opener or a bus')
        if not initial_backoff > 0 or not max_backoff >= initial_backoff:
            raise ValueError(f'need 0 < initial_backoff <= max_backoff, got {initial_backoff}'
                             f' and {max_backoff}')
        if not send_timeout >= 0:
            raise ValueError(f'send_timeout must be >= 0 s, got {send_timeout}')
        self._opener = opener
        self._bus = bus
        self.initial_backoff = float(initial_backoff)
        self.max_backoff = float(max_backoff)
        self.send_timeout = float(send_timeout)
        self.description = description or (getattr(bus, 'channel_info', '') if bus else '')
        self._backoff = self.initial_backoff
        # With only an opener the bus is opened on the first call that gives a time.
        self._up = bus is not None
        self._next_attempt: float | None = None
        self._proven = bus is not None
        self._last_now: float | None = None
        self.last_error = ''
        self.send_errors = 0
        self.recv_errors = 0
        self.open_errors = 0
        self.reopens = 0
        self.downs = 0

    @classmethod
    def from_params(cls, interface: str, channel: str | int | None, bitrate: int | None = None,
                    *, require_open: bool = True, initial_backoff: float = 1.0,
                    max_backoff: float = 16.0, send_timeout: float = 0.0,
                    description: str = '', **kwargs: Any) -> ReconnectingBus:
        """From node parameters. With `require_open` the first open happens now and its
        error (python-can's, naming interface and channel) propagates, so bad parameters
        stop a node at start-up; later failures are retried."""
        def opener() -> can.BusABC:
            return open_bus(interface, channel, bitrate, **dict(kwargs))

        bus = opener() if require_open else None
        return cls(opener, bus=bus, initial_backoff=initial_backoff, max_backoff=max_backoff,
                   send_timeout=send_timeout,
                   description=description or f'{interface}:{channel}')

    # -- state ------------------------------------------------------------------------------
    @property
    def up(self) -> bool:
        return self._up

    @property
    def bus(self) -> can.BusABC | None:
        """The underlying python-can bus (None while down with an opener)."""
        return self._bus

    @property
    def backoff(self) -> float:
        """Delay [s] that the next failure will wait before reopening."""
        return self._backoff

    @property
    def next_attempt(self) -> float | None:
        """Time [s] of the next reopen attempt while down, else None."""
        return None if self._up else self._next_attempt

    @property
    def stats(self) -> dict[str, Any]:
        return {'bus_up': self._up, 'bus_send_errors': self.send_errors,
                'bus_recv_errors': self.recv_errors, 'bus_open_errors': self.open_errors,
                'bus_downs': self.downs, 'bus_reopens': self.reopens,
                'bus_last_error': self.last_error}

    # -- operations -------------------------------------------------------------------------
    def maintain(self, now: float) -> bool:
        """Reopen the bus if it is down and its back-off has expired. Returns `up`."""
        self._clock(now)
        if self._up:
            return True
        if self._next_attempt is not None and now < self._next_attempt:
            return False
        first_open = self._next_attempt is None and self.downs == 0
        if self._opener is not None:
            try:
                self._bus = self._opener()
            except BUS_ERRORS as e:
                self.open_errors += 1
                self.last_error = f'open: {e}'
                if not first_open:
                    self._backoff = min(2.0 * self._backoff, self.max_backoff)
                self._next_attempt = now + self._backoff
                return False
        self._up = True
        self._next_attempt = None
        if first_open:
            self._proven = True
        else:
            self.reopens += 1
        return True

    def send(self, msg: can.Message, now: float) -> bool:
        """Send `msg`; False (and the error counted) if the bus is down or the send fails."""
        if not self.maintain(now):
            return False
        try:
            self._bus.send(msg, timeout=self.send_timeout)
        except BUS_ERRORS as e:
            self.send_errors += 1
            self._mark_down(now, f'send: {e}')
            return False
        self._ok()
        return True

    def recv(self, now: float) -> can.Message | None:
        """One received frame without blocking, or None (nothing pending, or bus down)."""
        if not self.maintain(now):
            return None
        try:
            msg = self._bus.recv(timeout=0.0)
        except BUS_ERRORS as e:
            self.recv_errors += 1
            self._mark_down(now, f'recv: {e}')
            return None
        if msg is not None:
            self._ok()
        return msg

    def shutdown(self) -> None:
        """Release the underlying bus (if this wrapper opened it or was given it)."""
        if self._bus is not None:
            _shutdown(self._bus)
        self._up = False
        self._next_attempt = float('inf')

    # -- internals --------------------------------------------------------------------------
    def _ok(self) -> None:
        # The bus has carried a frame since it was (re)opened: start the next outage afresh.
        if not self._proven:
            self._proven = True
            self._backoff = self.initial_backoff

    def _mark_down(self, now: float, error: str) -> None:
        self.last_error = error
        self.downs += 1
        if not self._proven:
            # Failed again before carrying a frame: this reopen did not help, wait longer.
            self._backoff = min(2.0 * self._backoff, self.max_backoff)
        self._proven = False
        self._up = False
        self._next_attempt = now + self._backoff
        if self._opener is not None and self._bus is not None:
            _shutdown(self._bus)
            self._bus = None

    def _clock(self, now: float) -> None:
        # Sim time can restart (a new run, a rewound bag): don't wait out a back-off computed
        # on the old clock.
        if self._last_now is not None and now < self._last_now and \
                self._next_attempt is not None and self._next_attempt != float('inf'):
            self._next_attempt = min(self._next_attempt, now + self._backoff)
        self._last_now = now


def _shutdown(bus: can.BusABC) -> None:
    """Release `bus`, whatever state it is in. When the interface's own shutdown fails (the
    remote CAN server is gone: its socket is already closed), the base class still marks the
    bus shut down, so that its __del__ does not try again and raise in the collector."""
    try:
        bus.shutdown()
    except BUS_ERRORS:
        can.BusABC.shutdown(bus)


def as_reconnecting(bus: can.BusABC | ReconnectingBus, **kwargs: Any) -> ReconnectingBus:
    """`bus` itself if it is a ReconnectingBus, else a ReconnectingBus around it."""
    if isinstance(bus, ReconnectingBus):
        return bus
    if not isinstance(bus, can.BusABC):
        raise TypeError(f'bus must be a can.BusABC or a ReconnectingBus, got {type(bus)}')
    return ReconnectingBus(bus=bus, **kwargs)
