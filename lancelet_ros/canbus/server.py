"""A CAN bus between processes where the kernel has no SocketCAN: python-can-remote's server.

    with CanServer() as server:          # can_remote's server, virtual bus, on 127.0.0.1
        bus = open_bus('remote', server.url)          # ws://127.0.0.1:PORT/

The server process holds one python-can virtual bus per client, all on one channel, so every
frame a client sends reaches every other client (not itself), as on a real bus. It listens on
127.0.0.1 only: nothing outside this machine can reach the motors.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from typing import IO, Self

HOST = '127.0.0.1'
START_TIMEOUT = 10.0     # s for the server to accept connections
STOP_TIMEOUT = 10.0      # s after SIGINT before it is killed (as lancelet launch gives a node)


class CanServerError(RuntimeError):
    """The CAN server did not start (its exit status and log say why)."""


def parent_death_signal() -> Callable[[], None] | None:
    """A `preexec_fn` for a child process: SIGTERM when the process that started it dies, even
    by SIGKILL (Linux prctl PR_SET_PDEATHSIG), so no server or node outlives its launcher.
    Resolved here, in the parent: the child only calls into libc (no import, no lock). None
    where there is no prctl."""
    try:
        import ctypes
        prctl = ctypes.CDLL('libc.so.6', use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    return lambda: prctl(1, signal.SIGTERM)          # 1: PR_SET_PDEATHSIG


def free_port(host: str = HOST) -> int:
    """A TCP port nothing listens on now (the kernel's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _check_free(port: int, host: str = HOST) -> None:
    # a listener already there would answer the readiness check in the new server's place
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            raise CanServerError(f'CAN server port {host}:{port} is taken: {e}') from e


def server_command(port: int, host: str = HOST) -> list[str]:
    """The server's command line: a virtual bus, channel 0, on host:port (`main` below)."""
    if not 0 < port < 65536:
        raise ValueError(f'CAN server port must be in 1..65535, got {port}')
    return [sys.executable, '-m', 'lancelet_ros.canbus.server', host, str(port)]


def main(argv: list[str] | None = None) -> int:
    """python-can-remote's server on a virtual bus, channel 0, at HOST PORT, as `python -m
    can_remote` runs it, except how it stops: SIGINT or SIGTERM end it at once (status 0),
    without waiting for the clients' threads. can_remote's own main stops on SIGINT only
    (SIGTERM kills it) and joins those threads on close; under a loaded test suite it was
    seen still running STOP_TIMEOUT after SIGINT, both clients gone."""
    import logging

    from can_remote.server import RemoteServer
    host, port = (argv if argv is not None else sys.argv[1:])
    logging.basicConfig(level=logging.INFO, format='%(asctime)s %(message)s')
    server = RemoteServer(host, int(port), bustype='virtual', channel='0')
    server.block_on_close = False        # the clients' threads are daemons: none to wait for
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)        # KeyboardInterrupt
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    logging.getLogger('lancelet_ros.canbus.server').info('closing the CAN server on %s:%s',
                                                        host, port)
    server.server_close()
    return 0


def url_of(port: int, host: str = HOST) -> str:
    """The clients' channel: interface='remote', channel=url_of(port)."""
    return f'ws://{host}:{port}/'


def wait_until_listening(port: int, process: subprocess.Popen | None = None,
                         timeout: float = START_TIMEOUT, host: str = HOST) -> None:
    """Return once host:port accepts a TCP connection; CanServerError if `process` exits first
    or `timeout` [s] passes."""
    deadline = time.monotonic() + timeout
    while True:
        if process is not None and process.poll() is not None:
            raise CanServerError(f'CAN server on {host}:{port} exited with status '
                                 f'{process.returncode} before it listened')
        try:
            socket.create_connection((host, port), timeout=0.2).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise CanServerError(f'CAN server on {host}:{port} not listening after '
                                     f'{timeout:g} s') from None
            time.sleep(0.05)


class CanServer:
    """python-can-remote's server as a child process on 127.0.0.1 (a free port unless given).

    `log`: a file for its output (default: discarded). `stop()` (or leaving the `with`) sends
    SIGINT, then kills it after STOP_TIMEOUT.
    """

    def __init__(self, port: int | None = None, log: IO | None = None,
                 env: dict[str, str] | None = None, start_timeout: float = START_TIMEOUT):
        self.port = port
        self._log = log
        self._env = env
        self._start_timeout = start_timeout
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        if self.port is None:
            raise RuntimeError('CAN server not started')
        return url_of(self.port)

    def start(self) -> Self:
        # a free port can be taken between the check and the server's bind: try another
        attempts = 1 if self.port is not None else 3
        for attempt in range(attempts):
            port = self.port if self.port is not None else free_port()
            if self.port is not None:
                _check_free(port)
            out = self._log if self._log is not None else subprocess.DEVNULL
            self.process = subprocess.Popen(
                server_command(port), stdin=subprocess.DEVNULL, stdout=out,
                stderr=subprocess.STDOUT, env=self._env, start_new_session=True,
                preexec_fn=parent_death_signal())  # noqa: PLW1509 (libc only, see there)
            try:
                wait_until_listening(port, self.process, self._start_timeout)
            except CanServerError:
                self.stop()
                if attempt == attempts - 1:
                    raise
                continue
            self.port = port
            return self
        raise AssertionError('unreachable')

    def stop(self) -> int | None:
        """Stop the server; its exit status (None if it never started)."""
        p = self.process
        if p is None:
            return None
        if p.poll() is None:
            os.kill(p.pid, signal.SIGINT)
            try:
                p.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        return p.returncode

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


if __name__ == '__main__':
    sys.exit(main())
