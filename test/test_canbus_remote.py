"""The CAN bus between processes: python-can-remote's server on 127.0.0.1, its clients."""
import contextlib
import os
import signal
import time

import can
import pytest

from lancelet_ros.canbus.board import MotorBoardEmulator
from lancelet_ros.canbus.bus import ReconnectingBus, open_bus
from lancelet_ros.canbus.driver import MotorDriver
from lancelet_ros.canbus.protocol import Protocol
from lancelet_ros.canbus.server import CanServer, CanServerError, server_command


@pytest.fixture
def server(tmp_path):
    with open(tmp_path / 'can_server.log', 'w') as log, CanServer(log=log) as s:
        yield s


def _recv_all(bus, n, timeout=2.0):
    out = []
    while len(out) < n:
        msg = bus.recv(timeout=timeout)
        if msg is None:
            break
        out.append(msg)
    return out


def test_frames_cross_between_clients_in_order_and_not_back_to_the_sender(server):
    a, b, c = (open_bus('remote', server.url) for _ in range(3))
    try:
        for i in range(200):
            a.send(can.Message(arbitration_id=0x100 + i % 3, data=[i % 256, i // 256],
                               is_extended_id=False))
        for bus in (b, c):
            got = _recv_all(bus, 200)
            assert [(m.arbitration_id, m.data[0] + 256 * m.data[1]) for m in got] == \
                [(0x100 + i % 3, i) for i in range(200)]
        assert a.recv(timeout=0.2) is None            # a real bus does not echo by default
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_motor_driver_and_board_over_the_server(server):
    proto = Protocol()
    driver = MotorDriver(ReconnectingBus.from_params('remote', server.url), proto, n_jets=4)
    board = MotorBoardEmulator(ReconnectingBus.from_params('remote', server.url), proto,
                               n_jets=4)
    try:
        duties = (0.25, -0.5, 0.75, -1.0)
        assert driver.command(duties, now=0.0)
        board_bus = board.bus.bus
        # wait for the frame itself (recv(timeout=0) in poll never blocks)
        msg = board_bus.recv(timeout=2.0)
        assert msg is not None
        board._handle(msg, 0.0)
        assert board.duties == pytest.approx(duties, abs=1e-3)
        assert board.stats['rx_commands'] == 1
    finally:
        driver.bus.shutdown()
        board.bus.shutdown()


def _listening_addresses(port):
    """Local addresses of the LISTEN sockets on `port` (/proc/net/tcp and tcp6)."""
    found = []
    for name in ('/proc/net/tcp', '/proc/net/tcp6'):
        try:
            with open(name) as f:
                rows = f.read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            local, state = row.split()[1], row.split()[3]
            addr, p = local.rsplit(':', 1)
            if int(p, 16) == port and state == '0A':
                found.append(addr)
    return found


def test_server_listens_on_loopback_only(server):
    # 0100007F is 127.0.0.1 in /proc/net/tcp's byte order; 00000000 would be every address
    assert _listening_addresses(server.port) == ['0100007F']


def test_client_reopens_after_the_server_restarts(tmp_path):
    with open(tmp_path / 'log', 'w') as log:
        first = CanServer(log=log).start()
        port = first.port
        rx = None
        tx = ReconnectingBus.from_params('remote', first.url, initial_backoff=0.1,
                                         max_backoff=0.1)
        try:
            first.stop()
            # the server is gone: sends fail, are counted, and never raise
            now = 0.0
            while tx.up and now < 5.0:
                tx.send(can.Message(arbitration_id=0x10, data=[1]), now)
                now += 0.05
            assert not tx.up and tx.send_errors >= 1
            second = CanServer(port=port, log=log).start()
            try:
                rx = open_bus('remote', second.url)
                for _ in range(100):
                    now += 0.05
                    if tx.send(can.Message(arbitration_id=0x11, data=[2]), now):
                        break
                assert tx.up and tx.reopens == 1
                msg = rx.recv(timeout=2.0)
                assert msg is not None and msg.arbitration_id == 0x11
            finally:
                if rx is not None:
                    rx.shutdown()
                second.stop()
        finally:
            tx.shutdown()


def test_no_server_is_an_initialization_error_naming_the_channel():
    from lancelet_ros.canbus.server import free_port, url_of
    url = url_of(free_port())
    with pytest.raises(can.CanInitializationError, match=url):
        open_bus('remote', url)


def test_a_taken_port_is_a_server_error(server):
    with pytest.raises(CanServerError, match=str(server.port)):
        CanServer(port=server.port, start_timeout=5.0).start()


@pytest.mark.parametrize('port', [0, -1, 70000])
def test_bad_port_is_refused(port):
    with pytest.raises(ValueError, match=str(port)):
        server_command(port)


@pytest.mark.parametrize('sig', ['SIGINT', 'SIGTERM'])
def test_the_server_stops_at_once_on_a_signal_even_with_a_client_still_on(tmp_path, sig):
    # can_remote's own main would wait for this client's thread (it joins them on close)
    with open(tmp_path / 'can_server.log', 'w') as log:
        server = CanServer(log=log).start()
        bus = open_bus('remote', server.url)
        try:
            bus.send(can.Message(arbitration_id=0x10, data=b'\x01', is_extended_id=False))
            t0 = time.monotonic()
            os.kill(server.process.pid, getattr(signal, sig))
            assert server.process.wait(5.0) == 0
            assert time.monotonic() - t0 < 2.0
        finally:
            with contextlib.suppress(OSError):     # its server is gone: the close fails
                bus.shutdown()
            server.stop()
    assert 'closing the CAN server' in (tmp_path / 'can_server.log').read_text()
