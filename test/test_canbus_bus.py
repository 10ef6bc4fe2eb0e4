"""Opening buses from parameters, SocketCAN detection, and reopening with back-off."""
import socket

import can
import pytest

from lancelet_ros.canbus.bus import (
    ReconnectingBus,
    open_bus,
    socketcan_available,
    socketcan_unavailable_reason,
)


class FlakyBus(can.BusABC):
    """A bus whose next `fail_sends` sends (and `fail_recvs` receives) raise CanOperationError."""

    def __init__(self, fail_sends=0, fail_recvs=0):
        super().__init__(channel='flaky')
        self.fail_sends = fail_sends
        self.fail_recvs = fail_recvs
        self.sent = []
        self.send_calls = 0

    def send(self, msg, timeout=None):
        self.send_calls += 1
        if self.fail_sends > 0:
            self.fail_sends -= 1
            raise can.CanOperationError('Transmit buffer full')
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        if self.fail_recvs > 0:
            self.fail_recvs -= 1
            raise can.CanOperationError('Network is down', 100)
        return None, False


def _msg(i=0):
    return can.Message(arbitration_id=0x100, data=[i] * 8, is_extended_id=False)


def test_virtual_pair_from_params(channel):
    a = open_bus('virtual', channel)
    b = open_bus('virtual', channel)
    try:
        a.send(_msg(7))
        got = b.recv(timeout=1.0)
        assert got is not None and bytes(got.data) == bytes([7] * 8)
        assert b.recv(timeout=0) is None
    finally:
        a.shutdown()
        b.shutdown()


def test_unknown_interface_names_interface_and_channel():
    with pytest.raises(can.CanInterfaceNotImplementedError,
                       match="interface='no_such_iface' channel='x0'"):
        open_bus('no_such_iface', 'x0')


def test_missing_socketcan_channel_is_a_can_error_naming_it():
    # Here SocketCAN is missing altogether; on a CAN kernel the channel is missing. Either
    # way the user sees python-can's error type and which bus failed.
    with pytest.raises(can.CanError, match="interface='socketcan' channel='lancelet_nope0'"):
        open_bus('socketcan', 'lancelet_nope0')


@pytest.mark.parametrize('kwargs,match', [
    ({'interface': '', 'channel': 'a'}, 'interface'),
    ({'interface': 'virtual', 'channel': 'a', 'bitrate': 0}, 'bitrate'),
    ({'interface': 'virtual', 'channel': 'a', 'bitrate': 5e5}, 'bitrate'),
])
def test_bad_parameters_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        open_bus(**kwargs)


def test_socketcan_detection_is_consistent():
    reason = socketcan_unavailable_reason()
    if not hasattr(socket, 'AF_CAN'):
        assert 'AF_CAN' in reason
    assert socketcan_available() == (reason is None)
    # A missing interface is never available; where SocketCAN works the reason names it.
    missing = socketcan_unavailable_reason('lancelet_nope0')
    assert missing is not None
    if reason is None:
        assert 'lancelet_nope0' in missing


def test_send_failure_is_counted_and_reopened_after_backoff():
    flaky = FlakyBus(fail_sends=1)
    bus = ReconnectingBus(bus=flaky, initial_backoff=1.0, max_backoff=8.0)
    assert bus.send(_msg(), now=10.0) is False          # fails: no exception
    assert not bus.up and bus.send_errors == 1 and bus.next_attempt == 11.0
    assert bus.send(_msg(), now=10.9) is False          # still backing off: bus not touched
    assert flaky.send_calls == 1
    assert bus.send(_msg(), now=11.0) is True           # reopened after 1 s
    assert bus.up and bus.reopens == 1 and len(flaky.sent) == 1


def test_backoff_doubles_to_the_cap_then_resets_after_success():
    flaky = FlakyBus(fail_sends=5)
    bus = ReconnectingBus(bus=flaky, initial_backoff=1.0, max_backoff=4.0)
    attempts = []
    t = 0.0
    while t < 20.0 and not flaky.sent:
        before = flaky.send_calls
        bus.send(_msg(), now=t)
        if flaky.send_calls > before:
            attempts.append(t)
        t = round(t + 0.25, 2)
    # Fail at 0, reopen and fail at 1 (+1), 3 (+2), 7 (+4), 11 (+4: cap), succeed at 15.
    assert attempts == [0.0, 1.0, 3.0, 7.0, 11.0, 15.0]
    assert bus.send_errors == 5 and bus.reopens == 5
    # The reopened bus carried a frame, so the next outage starts at 1 s again.
    flaky.fail_sends = 1
    bus.send(_msg(), now=16.0)
    assert bus.next_attempt == 17.0


def test_failing_opener_backs_off_and_never_raises():
    clock = {'now': 0.0}
    opens = []
    good = FlakyBus()

    def opener():
        opens.append(clock['now'])
        if len(opens) < 4:
            raise can.CanInitializationError('No such device')
        return good

    bus = ReconnectingBus(opener, initial_backoff=1.0, max_backoff=30.0)
    t = 0.0
    while t <= 10.0:
        clock['now'] = t
        bus.send(_msg(), now=t)
        t = round(t + 0.5, 2)
    # First open at 0 fails (retry after 1 s), then 1 (+2), 3 (+4), 7 succeeds.
    assert opens == [0.0, 1.0, 3.0, 7.0]
    assert bus.open_errors == 3 and bus.up and 'No such device' in bus.stats['bus_last_error']
    assert good.sent


def test_recv_failure_is_counted_not_raised():
    flaky = FlakyBus(fail_recvs=1)
    bus = ReconnectingBus(bus=flaky, initial_backoff=0.5)
    assert bus.recv(now=0.0) is None
    assert bus.recv_errors == 1 and not bus.up
    assert bus.recv(now=0.5) is None and bus.up


def test_from_params_refuses_bad_interface_at_start_up():
    with pytest.raises(can.CanInterfaceNotImplementedError, match='no_such_iface'):
        ReconnectingBus.from_params('no_such_iface', 'x0')


def test_from_params_lazy_open_retries_without_raising():
    bus = ReconnectingBus.from_params('no_such_iface', 'x0', require_open=False)
    assert bus.send(_msg(), now=0.0) is False
    assert bus.open_errors == 1 and 'no_such_iface' in bus.last_error


def test_reconnecting_virtual_pair(channel):
    a = ReconnectingBus.from_params('virtual', channel)
    b = ReconnectingBus.from_params('virtual', channel)
    try:
        assert a.send(_msg(3), now=0.0)
        got = b.recv(now=0.0)
        assert got is not None and got.data[0] == 3
        assert b.recv(now=0.0) is None
    finally:
        a.shutdown()
        b.shutdown()


@pytest.mark.skipif(not socketcan_available('vcan0'),
                    reason=socketcan_unavailable_reason('vcan0') or '')
def test_socketcan_vcan0_back_to_back():
    a = ReconnectingBus.from_params('socketcan', 'vcan0')
    b = ReconnectingBus.from_params('socketcan', 'vcan0')
    try:
        assert a.send(_msg(5), now=0.0)
        got = None
        for _ in range(1000):
            got = b.recv(now=0.0)
            if got is not None and got.arbitration_id == 0x100:
                break
        assert got is not None and bytes(got.data) == bytes([5] * 8)
    finally:
        a.shutdown()
        b.shutdown()
