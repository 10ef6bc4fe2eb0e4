"""Start the node stack as separate processes, as a launch file would: one node a process.

    lancelet launch [--vehicle V] [--mission M] [--duration S] [--ns NAME]
                    [--can auto|remote|remote:ws://127.0.0.1:PORT/|socketcan:vcan0|IFACE:CHANNEL]
                    [--nodes NODE ...] [--record FILE] [--realtime] [--param NODE:NAME:=VALUE]

Every process is `python -m <module> --ros-args ...` with the shared settings: namespace
(`-r __ns:=/NAME`), vehicle, mission, sensor seed, the CAN bus of the plant and the motor
driver, and the clock. On sim time (default) plant_node owns the clock (drive sim, paced at
its real_time_factor, 1 by default) and publishes /clock; the others run with use_sim_time.
With --realtime every node is on the wall clock and the plant follows it (drive clock).

CAN: separate processes need a bus that crosses them. `auto` (default) is SocketCAN on vcan0
where it exists, else `remote`: python-can-remote's server (canbus/server.py) started here on
127.0.0.1 and a free port, the nodes its clients. python-can's virtual bus is refused (it
reaches only its own process).

Each process's output goes to a log file of its own (printed at the start, default
out/launch/<time>/). SIGINT or SIGTERM (or --duration, in wall seconds from the start) stops
them all: the nodes first, then the recorder, then the CAN server. A process that exits on
its own stops the rest, and the command exits 1 naming it. Exit 0 after a clean stop.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import IO, Self

from lancelet_ros.errors import CommandError

# ---- the table of processes -----------------------------------------------------------------


@dataclass(frozen=True)
class Process:
    """One process of the stack: its name (the node's), module, the shared settings it takes
    as parameters, and `ready`: a text its log shows once it is up, awaited before the next
    process of the table starts."""
    name: str
    module: str
    takes: tuple[str, ...]
    ready: str | None = None


# Started in this order: the recorder first, so it hears everyone from the start; the plant,
# which starts sim time, last, once the motor driver is on the bus (its start-up line names
# the bus), so no frame either sends goes to a bus the other has not joined yet. Stopped by
# kinds: the nodes, then the recorder, then the CAN server.
PROCESSES = (
    Process('recorder', 'lancelet_ros.nodes.recorder', ('record', 'clock')),
    Process('sensor_board_node', 'lancelet_ros.nodes.sensor_board_node',
            ('vehicle', 'seed', 'clock')),
    Process('estimator_node', 'lancelet_ros.nodes.estimator_node', ('vehicle', 'clock')),
    Process('main_control_node', 'lancelet_ros.nodes.main_control_node',
            ('vehicle', 'mission', 'clock')),
    Process('motor_driver_node', 'lancelet_ros.nodes.motor_driver_node',
            ('vehicle', 'can', 'clock'), ready=' on CAN '),
    Process('plant_node', 'lancelet_ros.nodes.plant_node',
            ('vehicle', 'can', 'truth_rate', 'plant_clock')),
)
NODES = tuple(p.name for p in PROCESSES if p.name != 'recorder')
TRUTH_FOLLOWERS = ('recorder', 'sensor_board_node')     # the processes subscribing truth/odom
SERVER = 'can_server'
STOP_TIMEOUT = 10.0      # s a process has after SIGINT before it is killed
# which then first writes every thread's Python stack to its log (nodes.run.STACKS_SIGNAL,
# not imported: that module brings rclpy), given this long
STACKS_SIGNAL = signal.SIGUSR1
STACKS_WAIT = 1.0        # s
READY_TIMEOUT = 60.0     # s a process with `ready` has to show it
_NAMESPACE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')


@dataclass(frozen=True)
class CanChoice:
    """The bus of plant_node and motor_driver_node; `serve`: start a CAN server for it."""
    interface: str
    channel: str = ''
    serve: bool = False

    def describe(self) -> str:
        return f'{self.interface} {self.channel}'.strip() + (' (server started here)'
                                                             if self.serve else '')


def parse_can(text: str) -> CanChoice:
    """--can: auto, remote, remote:URL, socketcan:CHANNEL or INTERFACE:CHANNEL."""
    from lancelet_ros.canbus.bus import socketcan_available
    from lancelet_ros.nodes.can_link import INTERFACES

    if text == 'auto':
        return CanChoice('socketcan', 'vcan0') if socketcan_available('vcan0') \
            else CanChoice('remote', serve=True)
    interface, _, channel = text.partition(':')
    if interface == 'virtual':
        raise CommandError(f"--can {text}: python-can's virtual bus reaches only its own "
                           'process; separate processes need socketcan:vcan0 or remote')
    if interface not in INTERFACES:
        raise CommandError(f'--can {text}: interface {interface!r} is not one of '
                           f'{", ".join(i for i in INTERFACES if i != "virtual")} (or auto)')
    if interface == 'remote':
        if not channel:
            return CanChoice('remote', serve=True)
        if not channel.startswith(('ws://', 'wss://')):
            raise CommandError(f'--can {text}: a remote channel is a ws://HOST:PORT/ URL, '
                               f'got {channel!r}')
        return CanChoice('remote', channel)
    if not channel:
        raise CommandError(f'--can {text}: {interface} needs a channel, e.g. {interface}:vcan0')
    return CanChoice(interface, channel)


@dataclass
class Settings:
    """What every process of one launch shares."""
    vehicle: str = 'lancelet_4jet'
    mission: str = 'default'
    seed: int = 0
    namespace: str = ''
    can: CanChoice = field(default_factory=lambda: CanChoice('remote', serve=True))
    nodes: tuple[str, ...] = NODES
    record: str | None = None
    realtime: bool = False
    truth_rate: float | None = None
    params: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    domain_id: int | None = None

    def processes(self) -> list[Process]:
        return [p for p in PROCESSES if (p.name == 'recorder' and self.record is not None)
                or p.name in self.nodes]

    @property
    def needs_server(self) -> bool:
        return self.can.serve and any('can' in p.takes for p in self.processes())


def parameters(proc: Process, s: Settings, can_channel: str) -> list[tuple[str, str]]:
    """(name, value) of `-p name:=value` for `proc` under `s` (values as rcl reads them)."""
    sim = 'false' if s.realtime else 'true'
    followers = sum('clock' in p.takes for p in s.processes())
    truth_followers = sum(p.name in TRUTH_FOLLOWERS for p in s.processes())
    shared = {
        'vehicle': [('vehicle', s.vehicle)],
        'mission': [('mission', s.mission if s.mission else "''")],
        'seed': [('seed', str(s.seed))],
        'record': [('path', os.path.abspath(s.record or ''))],
        'can': [('interface', s.can.interface), ('channel', can_channel)],
        'truth_rate': [('truth_rate', repr(float(s.truth_rate)))] if s.truth_rate else [],
        'clock': [('use_sim_time', sim)],
        # the plant owns sim time (and publishes /clock), or follows the wall clock
        # owning it, it holds sim time at 0 until every process on sim time follows /clock;
        # following it, it starts once the truth's subscribers have matched (plant_node)
        'plant_clock': [('drive', 'clock'), ('use_sim_time', 'false'),
                        ('truth_subscribers', str(truth_followers))] if s.realtime
        else [('drive', 'sim'), ('clock_subscribers', str(followers))],
    }
    out = [kv for key in proc.takes for kv in shared[key]]
    out += list(s.params.get(proc.name, {}).items())
    return out


def command(proc: Process, s: Settings, can_channel: str) -> list[str]:
    """The process's command line."""
    argv = [sys.executable, '-m', proc.module, '--ros-args']
    if s.namespace:
        argv += ['-r', f'__ns:={s.namespace}']
    for name, value in parameters(proc, s, can_channel):
        argv += ['-p', f'{name}:={value}']
    return argv


def child_env(s: Settings) -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'               # a log line is in the file when it happens
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if s.domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(s.domain_id)
    return env


# ---- running them ---------------------------------------------------------------------------


class ProcessDied(RuntimeError):
    """A process of the launch exited (or never came up) while the others were meant to run."""

    def __init__(self, name: str, status: int | None, log: str, why: str = ''):
        self.name, self.status, self.log = name, status, log
        why = why or f'exited with status {status} on its own'
        super().__init__(f'{name} {why} (log {log}); stopped the others. Its last lines:\n'
                         f'{tail(log)}')


@dataclass
class Running:
    name: str
    popen: subprocess.Popen
    log_path: str
    log: IO


class Launch:
    """The processes of `settings`, each logging to `log_dir/<name>.log`.

        with Launch(settings, log_dir) as launch:     # start(): server, then the table
            died = launch.poll()                      # (name, status) of one that exited
        # stop(): SIGINT to the nodes, then the recorder, then the server; killed after
        # STOP_TIMEOUT
    """

    def __init__(self, settings: Settings, log_dir: str,
                 on_start: Callable[[Running], None] | None = None,
                 cancel: threading.Event | None = None):
        self.settings = settings
        self.log_dir = log_dir
        self._on_start = on_start or (lambda _r: None)
        self._cancel = cancel or threading.Event()
        self.running: list[Running] = []
        self.can_channel = settings.can.channel
        self._server = None
        self.stopped: dict[str, int] = {}
        self.killed: list[str] = []

    def _open_log(self, name: str) -> tuple[str, IO]:
        path = os.path.join(self.log_dir, f'{name}.log')
        return path, open(path, 'w')  # closed in stop()

    def start(self) -> Self:
        from lancelet_ros.canbus.server import CanServer, parent_death_signal

        os.makedirs(self.log_dir, exist_ok=True)
        env = child_env(self.settings)
        die_with_parent = parent_death_signal()
        try:
            if self.settings.needs_server:
                path, log = self._open_log(SERVER)
                self._server = CanServer(log=log, env=env).start()
                self.can_channel = self._server.url
                self.running.append(Running(SERVER, self._server.process, path, log))
                self._on_start(self.running[-1])
            for proc in self.settings.processes():
                if self._cancel.is_set():
                    break                      # a signal during the start: start no more
                path, log = self._open_log(proc.name)
                argv = command(proc, self.settings, self.can_channel)
                log.write('$ ' + ' '.join(argv) + '\n')
                log.flush()
                # a session of its own: a Ctrl-C in the terminal reaches this command only,
                # which then stops the processes in order (not all at once, twice)
                popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log,
                                         stderr=subprocess.STDOUT, env=env,
                                         start_new_session=True,
                                         preexec_fn=die_with_parent)  # noqa: PLW1509
                self.running.append(Running(proc.name, popen, path, log))
                self._on_start(self.running[-1])
                if proc.ready is not None and proc is not self.settings.processes()[-1]:
                    self._wait_ready(self.running[-1], proc.ready)
        except BaseException:
            self.stop()
            raise
        return self

    def _wait_ready(self, r: Running, text: str, timeout: float = READY_TIMEOUT) -> None:
        deadline = time.monotonic() + timeout
        while text not in tail(r.log_path, 50) and not self._cancel.is_set():
            died = self.poll()
            if died is not None:
                raise ProcessDied(*died, log=self.log_of(died[0]))
            if time.monotonic() > deadline:
                raise ProcessDied(r.name, None, log=r.log_path,
                                  why=f'not up after {timeout:g} s (no {text.strip()!r} in its '
                                      'log)')
            time.sleep(0.05)

    def log_of(self, name: str) -> str:
        return next(r.log_path for r in self.running if r.name == name)

    def poll(self) -> tuple[str, int] | None:
        """(name, exit status) of the first process that has exited, else None."""
        for r in self.running:
            code = r.popen.poll()
            if code is not None and r.name not in self.stopped:
                return r.name, code
        return None

    def stop(self, timeout: float = STOP_TIMEOUT) -> dict[str, int]:
        """Stop everything still running; every process's exit status by name (negative: the
        signal that ended it; the ones killed after `timeout` are named in `killed`, and a
        node's log gets its threads' Python stacks before it is killed)."""
        nodes = [r for r in self.running if r.name not in ('recorder', SERVER)]
        for group in (nodes, [r for r in self.running if r.name == 'recorder'],
                      [r for r in self.running if r.name == SERVER]):
            for r in group:
                if r.popen.poll() is None:
                    os.kill(r.popen.pid, signal.SIGINT)
            deadline = time.monotonic() + timeout
            for r in group:
                try:
                    r.popen.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    self.killed.append(r.name)
                    if r.name != SERVER:
                        self._dump_stacks(r, timeout)
                    r.popen.kill()
                    r.popen.wait()
                self.stopped.setdefault(r.name, r.popen.returncode)
        for r in self.running:
            r.log.close()
        return dict(self.stopped)

    @staticmethod
    def _dump_stacks(r: Running, timeout: float) -> None:
        """Have a process that did not stop write its threads' Python stacks to its log
        (nodes.run.run_node registers them on STACKS_SIGNAL), before it is killed."""
        r.log.write(f'--- {r.name} did not stop {timeout:g} s after SIGINT: its threads\n')
        r.log.flush()
        os.kill(r.popen.pid, STACKS_SIGNAL)
        try:
            r.popen.wait(STACKS_WAIT)
        except subprocess.TimeoutExpired:
            pass

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def tail(path: str, lines: int = 8) -> str:
    try:
        with open(path, errors='replace') as f:
            return ''.join(f.readlines()[-lines:])
    except OSError:
        return ''


# ---- the command ----------------------------------------------------------------------------


def add_arguments(parser) -> None:
    parser.add_argument('--vehicle', default='lancelet_4jet',
                        help='vehicle file: a name in config/vehicles or a path')
    parser.add_argument('--mission', default='default',
                        help="mission: a name in config/missions or a path; '' for none")
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='stop after S s of wall time (default: run until SIGINT/SIGTERM)')
    parser.add_argument('--ns', default='', metavar='NAME',
                        help='namespace of every node (-r __ns:=/NAME), e.g. auv1')
    parser.add_argument('--can', default='auto', metavar='BUS',
                        help='auto (socketcan:vcan0 if it exists, else remote), remote (a CAN '
                             'server started on 127.0.0.1), remote:ws://127.0.0.1:PORT/ (a '
                             'running one), socketcan:CHANNEL, INTERFACE:CHANNEL')
    parser.add_argument('--nodes', nargs='+', default=list(NODES), metavar='NODE',
                        help=f'the nodes to start (default all: {" ".join(NODES)})')
    parser.add_argument('--record', default=None, metavar='FILE',
                        help='also start the recorder, writing this MCAP file')
    parser.add_argument('--realtime', action='store_true',
                        help='every node on the wall clock (the plant follows it) instead of '
                             "the plant's sim time")
    parser.add_argument('--seed', type=int, default=0, help='sensor noise seed (default 0)')
    parser.add_argument('--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help='one more parameter of one process, e.g. '
                             'plant_node:real_time_factor:=2 (repeat for more)')
    parser.add_argument('--domain-id', type=int, default=None, metavar='N',
                        help='ROS domain of the processes (default: ROS_DOMAIN_ID)')
    parser.add_argument('--log-dir', default=None, metavar='DIR',
                        help="the processes' logs (default out/launch/<date-time>)")


def settings_from(args) -> Settings:
    """The launch's settings from its arguments, each bad one named."""
    from lancelet_ros.nodes.stack import truth_rate_for
    from lancelet_ros.paths import vehicle_path

    if args.duration is not None and not args.duration > 0:
        raise CommandError(f'--duration must be > 0 s, got {args.duration}')
    namespace = ''
    if args.ns:
        namespace = '/' + args.ns.strip('/')
        if not _NAMESPACE.match(namespace):
            raise CommandError(f'--ns {args.ns!r} is not a ROS namespace (letters, digits and '
                               '_, each part starting with a letter or _)')
    unknown = [n for n in args.nodes if n not in NODES]
    if unknown:
        raise CommandError(f'--nodes: unknown node(s) {", ".join(unknown)} (known: '
                           f'{", ".join(NODES)})')
    params: dict[str, dict[str, str]] = {}
    names = [p.name for p in PROCESSES]
    for spec in args.param:
        node, sep, rest = spec.partition(':')
        name, sep2, value = rest.partition(':=')
        if not sep or not sep2 or not name:
            raise CommandError(f'--param {spec!r}: expected NODE:NAME:=VALUE')
        if node not in names:
            raise CommandError(f'--param {spec!r}: unknown process {node!r} (known: '
                               f'{", ".join(names)})')
        params.setdefault(node, {})[name] = value
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise CommandError(f'--domain-id must be in [0, 232], got {args.domain_id}')
    try:
        vehicle_file = vehicle_path(args.vehicle)
        truth_rate = truth_rate_for(vehicle_file)
    except (OSError, ValueError) as e:
        raise CommandError(f'--vehicle {args.vehicle!r}: {e}') from e
    # the nodes resolve names in config/vehicles themselves; a path is made absolute here
    vehicle = args.vehicle if not os.path.exists(args.vehicle) else os.path.abspath(args.vehicle)
    mission = args.mission
    if mission and os.path.exists(mission):
        mission = os.path.abspath(mission)
    return Settings(vehicle=vehicle, mission=mission, seed=args.seed, namespace=namespace,
                    can=parse_can(args.can), nodes=tuple(dict.fromkeys(args.nodes)),
                    record=args.record, realtime=args.realtime, truth_rate=truth_rate,
                    params=params, domain_id=args.domain_id)


def run(args) -> int:
    s = settings_from(args)
    log_dir = args.log_dir or os.path.join('out', 'launch', time.strftime('%Y%m%d-%H%M%S'))
    stop = threading.Event()
    got: list[int] = []

    def on_signal(signum, _frame):
        got.append(signum)
        stop.set()

    def started(r: Running) -> None:
        print(f'  {r.name:<18} pid {r.popen.pid:<8} log {r.log_path}', flush=True)

    clock = 'wall clock' if s.realtime else "sim time (plant_node's /clock)"
    domain = os.environ.get('ROS_DOMAIN_ID', '0') if s.domain_id is None else s.domain_id
    can = s.can.describe() if any('can' in p.takes for p in s.processes()) else 'not used'
    print(f'lancelet launch: namespace {s.namespace or "/"}, CAN {can}, {clock}, '
          f'ROS domain {domain}', flush=True)
    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    launch = Launch(s, log_dir, on_start=started, cancel=stop)
    died: ProcessDied | None = None
    try:
        try:
            launch.start()
            if launch.can_channel != s.can.channel:
                print(f'  CAN server: interface remote, channel {launch.can_channel}', flush=True)
            deadline = None if args.duration is None else time.monotonic() + args.duration
            while not stop.is_set():
                if (d := launch.poll()) is not None:
                    raise ProcessDied(*d, log=launch.log_of(d[0]))
                if deadline is not None and time.monotonic() >= deadline:
                    break
                stop.wait(0.1)
        except ProcessDied as e:
            died = e
    finally:
        codes = launch.stop()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if died is not None:
        print(f'lancelet launch: {died}', file=sys.stderr, flush=True)
        return 1
    bad = {n: c for n, c in codes.items() if c != 0}
    if bad:
        print('lancelet launch: not a clean stop: ' + ', '.join(
            f'{n} exited with status {c}' + (' (killed)' if n in launch.killed else '')
            for n, c in bad.items()) + f' (logs in {log_dir})', file=sys.stderr, flush=True)
        return 1
    why = f'signal {signal.Signals(got[0]).name}' if got else 'duration over'
    print(f'lancelet launch: {why}; all {len(codes)} processes stopped cleanly (logs in '
          f'{log_dir})', flush=True)
    return 0
