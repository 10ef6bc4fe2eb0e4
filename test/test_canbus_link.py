"""Main board (MotorDriver) and motor board (MotorBoardEmulator) back to back on a virtual bus.

Each test gets its own virtual channel; a third bus on it injects or sniffs raw frames.
"""
import itertools
import math

import can
import pytest

from lancelet_ros.canbus.board import MotorBoardEmulator
from lancelet_ros.canbus.bus import ReconnectingBus
from lancelet_ros.canbus.driver import MotorDriver
from lancelet_ros.canbus.protocol import Fault, NodeState, Protocol, frame_checksum

_ids = itertools.count()
DT = 0.01  # timer period of the loops below [s]


@pytest.fixture(scope='module')
def proto():
    return Protocol()


@pytest.fixture
def buses(request):
    """Three virtual buses on a channel of this test only: driver, board, raw tap."""
    channel = f'{request.node.name}-{next(_ids)}'
    made = [can.Bus(interface='virtual', channel=channel) for _ in range(3)]
    yield made
    for bus in made:
        bus.shutdown()


def _drain(bus):
    out = []
    while (msg := bus.recv(timeout=0)) is not None:
        out.append(msg)
    return out


def _ticks(start, stop):
    n = round((stop - start) / DT)
    return [round(start + k * DT, 6) for k in range(n + 1)]


def test_command_reaches_the_board(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    duties = (0.25, -0.5, 0.75, -1.0)
    assert driver.command(duties, now=0.0)
    board.poll(0.0)
    assert board.duties == pytest.approx(duties, abs=1e-12)
    assert board.stats['rx_commands'] == 1 and not board.watchdog_tripped


def test_three_jet_vehicle(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=3)
    board = MotorBoardEmulator(buses[1], proto, n_jets=3)
    driver.command([0.1, -0.2, 0.3], now=0.0)
    board.poll(0.0)
    assert board.duties == pytest.approx((0.1, -0.2, 0.3), abs=1e-12)
    board.send_status(0.0, [100, 200, 300], [0.5, 1.0, 1.5], 12.0)
    driver.poll(0.0)
    assert [m.speed_rpm for m in driver.motor_state] == [100, 200, 300]
    with pytest.raises(ValueError, match='expected 3 duties'):
        driver.command([0.1, 0.2, 0.3, 0.4], now=0.01)


def test_status_reaches_the_driver(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    driver.command([0.5] * 4, now=1.0)
    board.poll(1.0)
    faults = [Fault.NONE, Fault.STALL, Fault.NONE, Fault.OVERCURRENT | Fault.OVERTEMPERATURE]
    assert board.send_status(1.0, [3000, -1500, 0, 12000], [1.25, -0.5, 0.0, 9.99], 14.8,
                             faults) == 4
    assert driver.poll(1.005) == 4
    states = driver.motor_state
    assert [m.speed_rpm for m in states] == [3000, -1500, 0, 12000]
    assert [m.current_a for m in states] == pytest.approx([1.25, -0.5, 0.0, 9.99], abs=1e-9)
    assert all(m.voltage_v == pytest.approx(14.8, abs=1e-9) for m in states)
    assert [m.faults for m in states] == faults
    assert all(m.stamp == 1.005 for m in states)
    assert driver.faults == Fault.STALL | Fault.OVERCURRENT | Fault.OVERTEMPERATURE


def test_status_is_sent_at_the_dbc_period(buses, proto):
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    sent = sum(board.send_status(t, [0] * 4, [0] * 4, 12.0) for t in _ticks(0.0, 0.99))
    # 20 ms period over [0, 1) s: 50 rounds of 4 frames.
    assert sent == 50 * 4
    assert len(_drain(buses[2])) == sent


def test_heartbeats_both_ways(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    for t in _ticks(0.0, 0.5):
        driver.command([0.1] * 4, t)
        driver.tick(t)
        board.poll(t)
        board.tick(t)
        driver.poll(t)
    assert board.main_state == NodeState.ACTIVE
    assert driver.board_state == NodeState.ACTIVE
    assert driver.board_heartbeat_age(0.5) <= proto.heartbeat_period
    # 0.5 s at 10 Hz: 6 beats (t = 0, 0.1, ..., 0.5) each way.
    assert driver.stats['tx_heartbeats'] == 6 and board.stats['tx_heartbeats'] == 6


def test_counter_wraps_without_errors(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    for k in range(40):  # the 4-bit counter wraps twice
        driver.command([k / 100] * 4, now=k * 0.02)
        board.poll(k * 0.02)
    assert board.stats['rx_commands'] == 40
    assert board.stats['rx_counter_jump'] == 0 and board.stats['rx_counter_repeat'] == 0
    assert board.duties == pytest.approx([0.39] * 4, abs=1e-12)


def test_lost_command_is_a_counter_jump_on_the_board(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    driver.command([0.1] * 4, now=0.00)
    board.poll(0.00)
    driver.command([0.2] * 4, now=0.02)
    assert board.bus.recv(0.02) is not None   # lost before the board decodes it
    driver.command([0.3] * 4, now=0.04)
    board.poll(0.04)
    # The frame after the gap is refused: the board keeps the last good duty and flags it.
    assert board.stats['rx_counter_jump'] == 1
    assert board.duties == pytest.approx([0.1] * 4, abs=1e-12)
    assert board.faults(0.04) & Fault.COMMAND_ERROR
    driver.command([0.4] * 4, now=0.06)
    board.poll(0.06)
    assert board.duties == pytest.approx([0.4] * 4, abs=1e-12)
    board.send_status(0.06, [0] * 4, [0] * 4, 12.0)
    driver.poll(0.06)
    assert all(m.faults & Fault.COMMAND_ERROR for m in driver.motor_state)
    # The flag clears once commands have been good for the hold time.
    assert not board.faults(0.04 + board.command_error_hold + 0.01) & Fault.COMMAND_ERROR


def test_lost_status_is_a_counter_jump_on_the_driver(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    board.send_status(0.00, [100] * 4, [1] * 4, 12.0)
    driver.poll(0.00)
    board.send_status(0.02, [200] * 4, [1] * 4, 12.0)
    _drain_n(driver, 4, 0.02)                  # a whole round lost
    board.send_status(0.04, [300] * 4, [1] * 4, 12.0)
    driver.poll(0.04)
    assert driver.stats['rx_counter_jump'] == 4
    assert [m.speed_rpm for m in driver.motor_state] == [100] * 4
    board.send_status(0.06, [400] * 4, [1] * 4, 12.0)
    driver.poll(0.06)
    assert [m.speed_rpm for m in driver.motor_state] == [400] * 4


def _drain_n(driver, n, now):
    for _ in range(n):
        assert driver.bus.recv(now) is not None


def _raw(aid, data, **kw):
    return can.Message(arbitration_id=aid, data=data, is_extended_id=kw.pop('ext', False), **kw)


def test_malformed_burst_is_counted_per_kind_and_ignored(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    tap = buses[2]
    good = bytes(proto.encode_status(1, 777, 2.0, 12.0, Fault.NONE, 0).data)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    for _ in range(20):
        tap.send(_raw(0x555, bytes(8)))                 # unknown id
        tap.send(_raw(0x110, good, ext=True))           # extended id
        tap.send(_raw(0x111, good[:4]))                 # short DLC
        tap.send(_raw(0x111, bad_crc))                  # bad checksum
    tap.send(proto.encode_command([0.9] * 4, 0))        # a second main board on the bus
    board.send_status(0.0, [1000, 2000, 3000, 4000], [1, 2, 3, 4], 12.5)
    assert driver.poll(0.0) == 81 + 4
    s = driver.stats
    assert (s['rx_unknown_id'], s['rx_length'], s['rx_checksum']) == (40, 20, 20)
    assert s['rx_unexpected'] == 1 and s['rx_counter_jump'] == 0
    # The good frames after the burst are decoded.
    assert [m.speed_rpm for m in driver.motor_state] == [1000, 2000, 3000, 4000]
    assert s['rx_status'] == 4


def test_malformed_commands_are_refused_by_the_board(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    tap = buses[2]
    driver.command([0.2] * 4, now=0.0)
    board.poll(0.0)
    data = bytearray(proto.encode_command([1.0] * 4, 1).data)
    data[0] ^= 0x10  # corrupt a duty bit
    tap.send(_raw(0x100, data))
    tap.send(_raw(0x100, bytes(data)[:6]))
    # A well-formed frame whose duty is out of range (raw 2047 = 1.0235) with a valid CRC.
    payload = (0x7FF).to_bytes(7, 'little')
    tap.send(_raw(0x100, payload + bytes([frame_checksum(0x100, payload)])))
    board.poll(0.01)
    s = board.stats
    assert (s['rx_checksum'], s['rx_length'], s['rx_range']) == (1, 1, 1)
    assert s['commands_refused'] == 3
    assert board.duties == pytest.approx([0.2] * 4, abs=1e-12)
    assert board.faults(0.01) == Fault.COMMAND_ERROR


def test_driver_watchdog_sends_zero_within_its_timeout(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4, watchdog_timeout=0.2)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4, watchdog_timeout=0.2)
    last_command = 1.0
    tripped_at = zero_at_board = None
    for t in _ticks(0.0, 2.0):
        if t <= last_command:
            driver.command([0.6, -0.6, 0.6, -0.6], t)
        if driver.tick(t) and tripped_at is None:
            tripped_at = t
        board.poll(t)
        if zero_at_board is None and t > last_command and board.duties == (0.0,) * 4:
            zero_at_board = t
    assert tripped_at is not None and zero_at_board is not None
    assert last_command + 0.2 < tripped_at <= last_command + 0.2 + DT + 1e-9
    assert zero_at_board <= last_command + 0.2 + DT + 1e-9
    assert driver.duties == (0.0,) * 4 and driver.stats['watchdog_trips'] == 1
    # The driver keeps sending explicit zeros, so the board's own watchdog is not needed.
    assert not board.watchdog_tripped and board.stats['rx_counter_jump'] == 0
    assert driver.state == NodeState.WATCHDOG_STOP
    # A new command lifts the watchdog at once.
    driver.command([0.3] * 4, 2.01)
    assert not driver.tick(2.01)
    board.poll(2.01)
    assert board.duties == pytest.approx([0.3] * 4, abs=1e-12)


def test_board_watchdog_when_the_main_board_goes_silent(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4, watchdog_timeout=0.2)
    last_command = 0.5
    zero_at = None
    for t in _ticks(0.0, 1.0):
        if t <= last_command:   # afterwards the main board is dead: no command, no tick
            driver.command([0.8] * 4, t)
        board.poll(t)
        board.tick(t)
        board.send_status(t, [5000] * 4, [3.0] * 4, 12.0)
        if zero_at is None and t > last_command and board.duties == (0.0,) * 4:
            zero_at = t
    assert last_command + 0.2 < zero_at <= last_command + 0.2 + DT + 1e-9
    assert board.state == NodeState.WATCHDOG_STOP and board.stats['watchdog_trips'] == 1
    driver.poll(1.0)
    assert all(m.faults & Fault.WATCHDOG_TIMEOUT for m in driver.motor_state)
    assert driver.board_state == NodeState.WATCHDOG_STOP


@pytest.mark.parametrize('bad', [[math.nan, 0, 0, 0], [0, math.inf, 0, 0], [0, 0, 1.5, 0],
                                 [0, 0, 0, -math.inf]])
def test_bad_duty_raises_and_sends_nothing(buses, proto, bad):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    with pytest.raises(ValueError, match='duty of jet'):
        driver.command(bad, now=0.0)
    assert _drain(buses[2]) == []
    # The refused command does not feed the watchdog.
    assert driver.tick(0.21) is True
    frames = [proto.decode(m) for m in _drain(buses[2])]
    assert any(getattr(f, 'duties', None) == (0.0,) * 4 for f in frames)


class BreakableBus(can.BusABC):
    """A virtual bus whose sends raise CanOperationError while `broken`."""

    def __init__(self, channel):
        super().__init__(channel=channel)
        self.inner = can.Bus(interface='virtual', channel=channel)
        self.broken = False

    def send(self, msg, timeout=None):
        if self.broken:
            raise can.CanOperationError('Transmit buffer full', 105)
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        return self.inner.recv(timeout), False

    def shutdown(self):
        self.inner.shutdown()
        super().shutdown()


def test_bus_error_reopened_after_backoff_driver_never_raises(proto, request):
    channel = f'{request.node.name}-{next(_ids)}'
    raw = BreakableBus(channel)
    board_bus = can.Bus(interface='virtual', channel=channel)
    try:
        link = ReconnectingBus(bus=raw, initial_backoff=1.0, max_backoff=8.0)
        driver = MotorDriver(link, proto, n_jets=4)
        board = MotorBoardEmulator(board_bus, proto, n_jets=4)
        board_zero_during_outage = False
        for t in _ticks(0.0, 3.0):
            raw.broken = 0.5 <= t < 1.2
            driver.command([0.4] * 4, t)      # must never raise
            driver.tick(t)
            driver.poll(t)
            board.poll(t)
            if 1.0 < t < 1.5 and board.duties == (0.0,) * 4:
                board_zero_during_outage = True
        s = driver.stats
        # Fails at 0.5, retry at 1.5 (after 1.2, so it works): one error, one reopen.
        assert s['bus_send_errors'] == 1 and s['bus_reopens'] == 1 and s['bus_up']
        assert s['tx_failed'] > 0
        assert board_zero_during_outage            # the board's watchdog held zero meanwhile
        assert board.duties == pytest.approx([0.4] * 4, abs=1e-12)
    finally:
        raw.shutdown()
        board_bus.shutdown()


def test_heartbeat_period_holds_over_many_ticks(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    beats_at = []
    for t in _ticks(0.0, 2.0):
        driver.tick(t)
        beats_at += [t for m in _drain(buses[2]) if m.arbitration_id == proto.main_heartbeat_id]
    # 10 Hz on a 100 Hz timer: exactly every 10th tick, no drift from summing 0.1 s.
    assert beats_at == pytest.approx([k * 0.1 for k in range(21)], abs=1e-9)


def test_sim_time_restart_restarts_the_watchdog(buses, proto):
    driver = MotorDriver(buses[0], proto, n_jets=4)
    board = MotorBoardEmulator(buses[1], proto, n_jets=4)
    for t in _ticks(5.0, 5.1):
        driver.command([0.5] * 4, t)
        driver.tick(t)
        board.poll(t)
    # The clock jumps back to 0 (a new sim run): commands keep flowing, nobody trips.
    for t in _ticks(0.0, 0.5):
        driver.command([0.5] * 4, t)
        assert driver.tick(t) is False
        board.poll(t)
        assert not board.watchdog_tripped
    assert board.duties == pytest.approx([0.5] * 4, abs=1e-12)
    assert driver.tick(0.75) is True
