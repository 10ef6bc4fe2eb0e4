"""The whole node stack against the middleware floor: real-time factor, jitter, latency, memory.

`lancelet bench stack [--sim-seconds S] [--realtime-seconds S] [--json OUT]`, the five nodes
and the MCAP recorder as `lancelet sim` runs them (nodes/stack.py), default rates.

Figures that mean the same on any machine are ratios measured in the same run:

- rtf: sim seconds per wall second on sim time (lock step, as fast as it goes), after a
  warm-up (numba compilation, first allocations), recording to a temporary MCAP file, on a
  dive-and-hold mission (the closed loop runs throughout; the default mission ends at ~100 s).
- rtf_floor: the same for the middleware floor: the stack's message mix published and taken
  through the same rmw (rmw_fastrtps_cpp) and the same graph dispatcher, with no work in the
  callbacks. The mix is the real stack's: `MIX_WINDOW_S` of sim time of every message the
  recorder took (every topic but the graph's own /clock, which the floor's graph publishes as
  the stack's does), each replayed at the tick it was taken at, from a mirror of the stack:
  one node per stack node with the same publishers (topic, type, QoS), subscriptions (topic,
  type, QoS, raw for the recorder), timers (period, clock) and services, every callback empty.
  `floor` lists the topics, their rates and subscriptions, and the messages published and
  taken per sim second (about 3,000 with the recorder).
- rtf_fraction = rtf / rtf_floor: the floor's cost per sim second over the stack's, i.e. the
  share of the stack's time the middleware needs anyway (1 = the nodes' own work is free). The stack and the floor run in alternating
  chunks (`CHUNK_S`) on two ROS domains, so a change of the machine's load falls on both.
  `rtf_cpu`, `rtf_floor_cpu` and `rtf_fraction_cpu` are the same on the process's CPU time,
  which other processes on the machine change less than the wall time; `rtf_load` is the
  machine's load over the chunks (below).
- profile: after that run, `Graph.profile(--profile-seconds)` on the same mission: each
  callback's cost (ms per sim s, calls per sim s, us per call; the top ones), the part of it
  spent in its publishes (`publish_ms_per_sim_s`: serialization and the rmw, which the floor
  pays too) and the graph's own share (taking and deserializing messages, dispatch, clocks):
  where the RTF goes. `callbacks_own_ms_per_sim_s` is the callbacks' cost without their
  publishes: the nodes' own work.
- postprocess_fraction: `lancelet sim` on the default mission (sim time, in this process): the
  wall time of turning its recording into trial.csv, truth.csv, summary.json and plots.png
  (`postprocess_s`: its write_outputs, timed) over the run's own wall time (`run_wall_s`,
  summary.json's wall_s); `phases_s` says where it goes.
- rss_growth_mb: resident memory (/proc/self/statm) sampled every 10 s of sim time over the
  stack's chunks; the least-squares slope of RSS against sim time after the warm-up, times
  3600 s: the growth over one hour of sim time, EXTRAPOLATED from the run's length (in the JSON
  as `rss_method`, with the samples). The recording streams to disk in 1 MiB chunks, so
  anything that grows is a leak.
- one_process: on the wall clock (`Graph(sim_time=False)`, every node on the system clock, as
  `lancelet sim --realtime` runs, with the recorder), jitter_*: the period between successive
  control steps (main_control_node.on_step, perf_counter) minus the nominal 20 ms, absolute
  value, p50 and p99; latency_*: from the stamp of the IMU sample behind the estimate a control
  step used to the moment motor_driver_node has handed the MOTOR_COMMAND frame with that
  step's duties to the CAN bus (python-can virtual; SocketCAN would add the kernel's queue).
  Stamps are the plant's integration grid (plant time = system time in this mode), so the
  figure includes the plant's own timer lag, the board's 2 ms link latency, the estimator and
  the loop. `overruns` (timer ticks skipped because the machine was behind, Graph.timing),
  `late_ticks`, `worst_lateness_ms`. `without_recorder`: the same without the recorder.
  The top-level jitter_*/latency_*/overruns keys are one_process's (with the recorder).
- per_node_processes: the same jitter_*/latency_* keys with the stack as `lancelet launch
  --realtime --record` starts it, one process per node (and the recorder, and the CAN
  server: python-can-remote on 127.0.0.1), every node on the wall clock. Measured from a
  probe in this process: jitter from the arrivals of motor/duty, latency from the IMU stamp
  (control/wrench carries the estimate's stamp) to the arrival of the MOTOR_COMMAND frame
  with that step's duties at the probe's own client of the CAN server (`match_latencies`;
  a step with the previous step's duties is ambiguous and left out; `steps_with_thrust`
  counts the steps with a duty other than 0, and a `warning` says when there is none: the
  mission did not fly, e.g. a failsafe from the start). Both include one
  delivery to the probe more than one_process's in-process hooks (~0.1 ms each on an idle
  machine). `stack_cpus`: the CPU the stack's processes used; `other_processes_cpus` here
  excludes them. `without_recorder`: the same without the recorder's process.
  `floor`: the same keys for the stack's sensor-to-CAN path with no work in it, measured
  right after the stack the same way: every node's process replaced by a relay
  (bench/relay.py) that publishes what the node publishes on that path (the three truth
  messages on the plant's grid, the reading after the 2 ms link, the estimate, the duty and
  wrench, the MOTOR_COMMAND frame; the motor board's CAN frames), with the recorder and the
  CAN server as they are: what Python nodes of rclpy cost on this machine before any work.
  `jitter_p99_over_floor`, `latency_p50_over_floor`, `latency_p99_over_floor`: the stack's
  figure over the floor's (machine-free, as rtf_fraction).
  `--no-processes` skips it.
- load: wall-clock figures depend on what else the machine runs. Each phase carries
  `load_average` (os.getloadavg at its end: 1, 5, 15 min) and `other_processes_cpus`: the CPUs'
  worth of time the rest of the machine used during it (/proc/stat busy time minus this
  process's, over the wall time; 0 on an idle machine, up to cpu_count).
Targets (issues 3, 6 and 7): rtf_fraction >= 0.7, postprocess_fraction <= 0.1, p99 jitter <= 2
ms, p99 latency <= 5 ms (one_process and per_node_processes), RSS growth < 50 MB per hour of
sim time.

Domains: the stack runs on --domain-id (default: a free one claimed with the test suite's lock
files, counting down from 100, so another run on the machine never mixes with it), the floor
on another claimed one.
"""
from __future__ import annotations

import argparse
import collections
import math
import os
import resource
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from lancelet_ros.nodes.domains import DOMAINS, claim_domains

WARMUP_S = 60.0          # s of sim time before RTF and memory are measured
MIX_WINDOW_S = 10.0      # s of sim time of the stack's messages the floor replays
FLOOR_WARMUP_S = 5.0     # s of sim time of the floor before it is measured
CHUNK_S = 20.0           # s of sim time per alternating stack / floor chunk
# The RTF / memory run flies this (the default mission ends after ~100 s and then idles): the
# closed loop runs the whole time, the recorder records every topic.
HOLD_MISSION = '''name: bench_hold
segments:
  - name: dive
    setpoint: {depth: 1.0, heading_deg: 0.0, speed: 0.3}
    until: {depth_within: 0.05, for: 5.0}
    timeout: 90
  - name: hold
    setpoint: {depth: 1.0, heading_deg: 90.0, speed: 0.3}
    duration: 7200
'''
SAMPLE_EVERY_S = 10.0    # s of sim time between RSS samples
# services every rclpy node makes for its parameters (the floor's nodes have their own)
_PARAMETER_SERVICES = ('describe_parameters', 'get_parameter_types', 'get_parameters',
                       'get_type_description', 'list_parameters', 'set_parameters',
                       'set_parameters_atomically')
_NODE_OWN_TOPICS = ('/parameter_events', '/rosout')


def add_arguments(parser) -> None:
    parser.add_argument('--sim-seconds', type=float, default=240.0,
                        help='sim time of the RTF / memory run after the warm-up, and of the '
                             'floor (default 240)')
    parser.add_argument('--realtime-seconds', type=float, default=15.0,
                        help='wall time of each jitter / latency run, with and without the '
                             'recorder (default 15)')
    parser.add_argument('--profile-seconds', type=float, default=30.0,
                        help='sim time of the per-callback profile after the RTF run '
                             '(default 30; 0 = none)')
    parser.add_argument('--no-postprocess', action='store_true',
                        help='skip the lancelet sim run that measures postprocess_fraction')
    parser.add_argument('--no-processes', action='store_true',
                        help='skip per_node_processes (the stack as one process per node)')
    parser.add_argument('--vehicle', default='lancelet_4jet', help='vehicle file or name')
    parser.add_argument('--domain-id', type=int, default=None, metavar='N',
                        help='ROS domain of the stack (default: a free one, claimed)')


# ---- measuring helpers ----------------------------------------------------------------------

def _rss_mb() -> float:
    with open('/proc/self/statm') as f:
        pages = int(f.read().split()[1])
    return pages * resource.getpagesize() / 2**20


def _pct(x, q) -> float | None:
    x = np.asarray(x, dtype=float)
    return round(float(np.percentile(x, q)), 4) if x.size else None


class MachineLoad:
    """CPU time the rest of the machine used over an interval: /proc/stat's busy time of all
    CPUs minus this process's (/proc/self/stat), in CPUs' worth (0 .. cpu_count)."""

    def __init__(self):
        self._hz = os.sysconf('SC_CLK_TCK')
        self.start()

    @staticmethod
    def _busy_ticks() -> int:
        with open('/proc/stat') as f:
            v = [int(x) for x in f.readline().split()[1:]]
        # user nice system idle iowait irq softirq steal (guest time is inside user)
        return sum(v[:8]) - v[3] - v[4]

    @staticmethod
    def _own_ticks() -> int:
        with open('/proc/self/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return int(fields[11]) + int(fields[12])      # utime + stime

    def start(self) -> None:
        self._t0, self._busy0, self._own0 = time.monotonic(), self._busy_ticks(), \
            self._own_ticks()

    def report(self) -> dict:
        wall = time.monotonic() - self._t0
        others = (self._busy_ticks() - self._busy0) - (self._own_ticks() - self._own0)
        return {'load_average': [round(x, 2) for x in os.getloadavg()],
                'other_processes_cpus': round(max(0.0, others / self._hz) / wall, 2)
                if wall > 0 else None}


def _timed(run: Callable[[], Any]) -> tuple[Any, float]:
    """run() and the process CPU time it took (s)."""
    c0 = time.process_time()
    out = run()
    return out, time.process_time() - c0


# ---- the message mix and the floor ----------------------------------------------------------

def capture_mix(graph, stack, window_s: float) -> dict:
    """Run the stack `window_s` of sim time keeping every message its recorder takes (the raw
    CDR bytes, the tick it came at), and describe every node's entities: what the floor
    mirrors and replays."""
    from rclpy.clock_type import ClockType

    recorder = stack.recorder
    if recorder is None:
        raise ValueError('the message mix is the recorder\'s: build the stack with record=')
    period_ns = round(stack.plant.dt * 1e9)
    taken: list[tuple[int, str, bytes]] = []
    tick = [0]                       # driver ticks completed in the window

    def keeping(topic: str, record: Callable[[bytes], None]) -> Callable[[bytes], None]:
        def keep(data: bytes) -> None:
            taken.append((tick[0], topic, bytes(data)))
            record(data)
        return keep

    def count(_t_ns: int) -> None:
        tick[0] += 1

    subs = [(sub, sub.callback) for sub in recorder.subscriptions]
    for sub, record in subs:
        sub.callback = keeping(sub.topic_name, record)
    try:
        graph.run(window_s, on_tick=count)
    finally:
        for sub, record in subs:
            sub.callback = record
    nodes = []
    for node in graph.nodes:
        nodes.append({
            'name': node.get_name(),
            'publishers': [(p.topic_name, p.msg_type, p.qos_profile) for p in node.publishers
                           if p.topic_name not in _NODE_OWN_TOPICS],
            'subscriptions': [(s.topic_name, s.msg_type, s.qos_profile, s.raw)
                              for s in node.subscriptions],
            'timers': [(t.timer_period_ns, t.clock.clock_type == ClockType.STEADY_TIME,
                        t.is_canceled()) for t in node.timers],
            'services': [(s.srv_name, s.srv_type) for s in node.services
                         if s.srv_name.rsplit('/', 1)[-1] not in _PARAMETER_SERVICES]})
    types = {s.topic_name: s.msg_type for s in recorder.subscriptions}
    ticks = tick[0]
    return {'nodes': nodes, 'period_ns': period_ns, 'ticks': ticks, 'types': types,
            'messages': [(k, topic, data) for k, topic, data in taken
                         if topic != '/clock' and 0 <= k < ticks]}


def _nothing(*_args) -> None:
    return None


class Floor:
    """The stack's mirror in `graph`: its entities with empty callbacks, the driver step
    publishing the captured messages of each tick again (deserialized once, serialized at
    every publish as the nodes' are: nodes.cdr's packer, rclpy's serializer where it does not
    apply)."""

    def __init__(self, graph, mix: dict):
        from rclpy.clock import Clock
        from rclpy.clock_type import ClockType
        from rclpy.node import Node
        from rclpy.serialization import deserialize_message

        from lancelet_ros.nodes.cdr import fast_publish

        self.nodes = []
        pubs: dict[str, list] = collections.defaultdict(list)
        for i, spec in enumerate(mix['nodes']):
            node = graph.add(Node, spec['name'] + '_floor')   # a logger name of its own
            for topic, msg_type, qos in spec['publishers']:
                if topic == '/clock' and i == 0:
                    continue          # the graph's ClockPublisher makes the driver's
                pub = node.create_publisher(msg_type, topic, qos)
                fast_publish(pub)             # as graph.add does the stack nodes'
                pubs[topic].append(pub)
            for topic, msg_type, qos, raw in spec['subscriptions']:
                node.create_subscription(msg_type, topic, _nothing, qos, raw=raw)
            for period_ns, steady, canceled in spec['timers']:
                clock = Clock(clock_type=ClockType.STEADY_TIME) if steady else None
                timer = node.create_timer(period_ns * 1e-9, _nothing, clock=clock)
                if canceled:                  # a one-shot waiting to be armed
                    timer.cancel()
            for name, srv_type in spec['services']:
                node.create_service(srv_type, name, lambda req, resp: resp)
            self.nodes.append(node)
        self.ticks = mix['ticks']
        self.buckets: list[list] = [[] for _ in range(self.ticks)]
        turn: collections.Counter = collections.Counter()
        self.rates: collections.Counter = collections.Counter()
        for k, topic, data in mix['messages']:
            if topic not in pubs:
                raise RuntimeError(f'recorded topic {topic} has no publisher in the stack')
            # a topic with several publishers (/diagnostics): each in turn
            pub = pubs[topic][turn[topic] % len(pubs[topic])]
            turn[topic] += 1
            self.buckets[k].append((pub, deserialize_message(data, mix['types'][topic])))
            self.rates[topic] += 1
        self._k = 0
        graph.set_driver(self.nodes[0], self.step, mix['period_ns'] * 1e-9)
        self.window_s = self.ticks * mix['period_ns'] * 1e-9
        self.subscriptions = collections.Counter(
            t for spec in mix['nodes'] for t, *_ in spec['subscriptions'])

    def step(self, _t_ns: int) -> None:
        for pub, msg in self.buckets[self._k % self.ticks]:
            pub.publish(msg)
        self._k += 1

    def describe(self, clock_rate: float) -> dict:
        rates = {t: n / self.window_s for t, n in self.rates.items()}
        rates['/clock'] = clock_rate
        topics = {t: {'per_sim_s': round(r, 2), 'subscriptions': self.subscriptions[t]}
                  for t, r in sorted(rates.items())}
        return {'topics': topics,
                'messages_published_per_sim_s': round(sum(rates.values()), 1),
                'messages_taken_per_sim_s': round(
                    sum(r * self.subscriptions[t] for t, r in rates.items()), 1)}


# ---- the runs -------------------------------------------------------------------------------

def _profile(g, seconds: float, top: int = 12) -> dict:
    """Graph.profile, rounded, the `top` most expensive callbacks by name."""
    p = g.profile(seconds)
    costs = list(p['costs'].items())
    total = sum(c['ms_per_sim_s'] for _, c in costs)
    published = sum(c['publish_ms_per_sim_s'] for _, c in costs)
    return {'rtf': round(p['rtf'], 3), 'sim_s': round(p['sim_s'], 3),
            'graph_ms_per_sim_s': round(p['graph_ms_per_sim_s'], 2),
            'callbacks_ms_per_sim_s': round(total, 2),
            'callbacks_publish_ms_per_sim_s': round(published, 2),
            'callbacks_own_ms_per_sim_s': round(total - published, 2),
            'top': {name: {k: round(v, 2) for k, v in c.items()} for name, c in costs[:top]}}


def sim_run(vehicle: str, sim_seconds: float, tmp: str, profile_seconds: float = 0.0,
            domains: tuple[int, int] | None = None) -> dict:
    """The stack and its floor in alternating chunks (see the module docstring)."""
    from lancelet_ros.nodes.graph import Graph
    from lancelet_ros.nodes.stack import build_stack

    domain, floor_domain = domains or (None, None)
    mission = os.path.join(tmp, 'bench_hold.yaml')
    with open(mission, 'w') as f:
        f.write(HOLD_MISSION)
    with Graph(sim_time=True, fast_clock=True, domain_id=domain) as g, \
            Graph(sim_time=True, fast_clock=True, domain_id=floor_domain) as fg:
        stack = build_stack(g, vehicle=vehicle, mission=mission,
                            record=os.path.join(tmp, 'rtf.mcap'))
        samples = []

        def tick(t_ns: int) -> None:
            if t_ns % round(SAMPLE_EVERY_S * 1e9) == 0:
                samples.append((t_ns * 1e-9, _rss_mb()))
        g.run(WARMUP_S, on_tick=tick)
        mix = capture_mix(g, stack, MIX_WINDOW_S)
        floor = Floor(fg, mix)
        fg.run(FLOOR_WARMUP_S)
        n = max(1, math.ceil(sim_seconds / CHUNK_S))
        totals = {k: [0.0, 0.0, 0.0, 0] for k in ('stack', 'floor')}   # sim, wall, cpu, cbs
        load = MachineLoad()
        for _ in range(n):
            for name, graph, cb in (('stack', g, tick), ('floor', fg, None)):
                stats, cpu = _timed(lambda graph=graph, cb=cb: graph.run(sim_seconds / n,
                                                                          on_tick=cb))
                tot = totals[name]
                tot[0] += stats.sim_s
                tot[1] += stats.wall_s
                tot[2] += cpu
                tot[3] += stats.callbacks
        machine = load.report()
        profile = _profile(g, profile_seconds) if profile_seconds > 0 else None
        stack.close()
        mode = stack.main_control.control_status.mode
        floor_desc = floor.describe(1e9 / mix['period_ns'])
    t, rss = np.array(samples).T
    keep = t > WARMUP_S + MIX_WINDOW_S
    slope = float(np.polyfit(t[keep], rss[keep], 1)[0]) if keep.sum() >= 3 else float('nan')
    (s_sim, s_wall, s_cpu, s_cb), (f_sim, f_wall, f_cpu, f_cb) = totals['stack'], \
        totals['floor']
    rtf, rtf_floor = s_sim / s_wall, f_sim / f_wall
    rtf_cpu, rtf_floor_cpu = s_sim / s_cpu, f_sim / f_cpu
    floor_desc.update({'rtf': round(rtf_floor, 3), 'sim_s': round(f_sim, 3),
                       'wall_s': round(f_wall, 3),
                       'callbacks_per_sim_s': round(f_cb / f_sim, 1)})
    return {'rtf': round(rtf, 3), 'rtf_floor': round(rtf_floor, 3),
            'rtf_fraction': round(rtf / rtf_floor, 3),
            'rtf_cpu': round(rtf_cpu, 3), 'rtf_floor_cpu': round(rtf_floor_cpu, 3),
            'rtf_fraction_cpu': round(rtf_cpu / rtf_floor_cpu, 3),
            'rtf_chunks': n, 'rtf_sim_s': round(s_sim, 3), 'rtf_wall_s': round(s_wall, 3),
            'callbacks_per_sim_s': round(s_cb / s_sim, 1),
            'floor': floor_desc, 'rtf_load': machine,
            'mission_mode_at_end': mode,
            'rss_growth_mb': round(slope * 3600.0, 2),
            'rss_method': f'least-squares slope of RSS over {t[keep][0]:.0f}..{t[keep][-1]:.0f} '
                          f's of sim time (after a {WARMUP_S + MIX_WINDOW_S:.0f} s warm-up), '
                          'dive and hold at 1 m, recording to MCAP, the floor run between the '
                          'chunks, times 3600 s: extrapolated to one hour of sim time',
            'rss_change_in_window_mb': round(float(rss[keep][-1] - rss[keep][0]), 2),
            'rss_samples_mb': [[round(a, 1), round(b, 2)] for a, b in zip(t, rss)],
            'rss_start_mb': round(float(rss[keep][0]), 2),
            'rss_end_mb': round(float(rss[-1]), 2), 'profile': profile}


def realtime_run(vehicle: str, seconds: float, tmp: str, record: bool = True,
                 domain: int | None = None) -> dict:
    from lancelet_ros.nodes.graph import Graph
    from lancelet_ros.nodes.stack import build_stack

    steps: list[int] = []
    cause: dict[tuple, int] = {}
    latency_ns: list[int] = []
    with Graph(sim_time=False, domain_id=domain) as g:
        stack = build_stack(g, vehicle=vehicle,
                            record=os.path.join(tmp, 'rt.mcap') if record else None)
        control, driver = stack.main_control, stack.motor_driver

        def on_step(wall_ns: int, stamp_ns: int, duty: list) -> None:
            steps.append(wall_ns)
            if stamp_ns >= 0:
                cause[tuple(round(d, 9) for d in duty)] = stamp_ns
        control.on_step = on_step
        send = driver._command

        def command(duties, now):
            ok = send(duties, now)
            sent = time.time_ns()
            stamp = cause.pop(tuple(round(float(d), 9) for d in duties), None)
            if stamp is not None:
                latency_ns.append(sent - stamp)
            return ok
        driver._command = command
        g.run(2.0)                       # start-up: estimator initialisation, first frames
        steps.clear()
        latency_ns.clear()
        for tl in g.timing.values():     # lateness of the measured run only
            tl.reset()
        load = MachineLoad()
        stats = g.run(seconds)
        machine = load.report()
        stack.close()
    period_ns = control.period_ns
    jitter = np.abs(np.diff(np.array(steps, dtype=np.int64)) - period_ns) * 1e-6
    lat = np.array(latency_ns) * 1e-6
    timing = stats.timing or {}
    return {'jitter_p50_ms': _pct(jitter, 50), 'jitter_p99_ms': _pct(jitter, 99),
            'jitter_max_ms': round(float(jitter.max()), 3) if jitter.size else None,
            'control_steps': len(steps), 'control_rate_hz': round(
                len(steps) / stats.wall_s, 2) if stats.wall_s > 0 else None,
            'latency_p50_ms': _pct(lat, 50), 'latency_p99_ms': _pct(lat, 99),
            'latency_max_ms': round(float(lat.max()), 3) if lat.size else None,
            'latency_samples': int(lat.size), 'realtime_wall_s': round(stats.wall_s, 2),
            'overruns': timing.get('overruns'), 'late_ticks': timing.get('late_ticks'),
            'worst_lateness_ms': round(timing['worst_lateness_ms'], 3)
            if timing.get('worst_lateness_ms') is not None else None, **machine}


# ---- one process per node --------------------------------------------------------------------

def _proc_ticks(pid: int) -> int:
    """utime + stime of process `pid` (clock ticks); 0 once it is gone."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return 0
    return int(fields[11]) + int(fields[12])


def match_latencies(steps: list[tuple[int, tuple[float, ...]]],
                    frames: list[tuple[int, tuple[float, ...]]], resolution: float,
                    window_ns: int = 200_000_000) -> tuple[list[int], int]:
    """(latencies in ns, ambiguous steps) of the control steps whose MOTOR_COMMAND frame was
    seen. `steps`: (stamp of the estimate behind it, its duties) in step order; `frames`:
    (arrival, decoded duties) in arrival order, on the same clock. A step's frame is the first
    frame not taken yet that arrived after its stamp, within `window_ns`, carrying its duties
    to the DBC's `resolution`. A step with the same duties as the one before is left out
    (ambiguous: its frame and a repeat of the previous one look alike). Latency = arrival -
    stamp."""
    out: list[int] = []
    ambiguous = 0
    tol = 0.51 * resolution

    def same(a, b) -> bool:
        return len(a) == len(b) and all(abs(x - y) <= tol for x, y in zip(a, b))
    j = 0
    previous = None
    for stamp_ns, duties in steps:
        if previous is not None and same(duties, previous):
            ambiguous += 1
            continue
        previous = duties
        k = j
        while k < len(frames) and frames[k][0] < stamp_ns:
            k += 1
        while k < len(frames) and frames[k][0] <= stamp_ns + window_ns:
            if same(frames[k][1], duties):
                out.append(frames[k][0] - stamp_ns)
                j = k + 1
                break
            k += 1
    return out, ambiguous


def _measure(stack, ex, measuring, warmup: float, seconds: float):
    """Spin the probe through the warm-up, then `seconds` with `measuring` set: (wall s, the
    stack's CPUs, MachineLoad report, pids)."""
    t_end = time.monotonic() + warmup
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
        if (died := stack.poll()) is not None:
            raise RuntimeError(f'{died[0]} exited with status {died[1]} (log '
                               f'{stack.log_of(died[0])})')
    pids = [r.popen.pid for r in stack.running]
    load = MachineLoad()
    cpu0 = sum(_proc_ticks(p) for p in pids)
    wall0 = time.monotonic()
    measuring.set()
    while time.monotonic() - wall0 < seconds:
        ex.spin_once(timeout_sec=0.05)
    measuring.clear()
    wall = time.monotonic() - wall0
    stack_cpus = (sum(_proc_ticks(p) for p in pids) - cpu0) / os.sysconf('SC_CLK_TCK') / wall
    machine = load.report()
    if (died := stack.poll()) is not None:
        raise RuntimeError(f'{died[0]} exited with status {died[1]} during the run')
    return wall, stack_cpus, machine, pids


def _shutdown_bus(bus) -> None:
    from lancelet_ros.canbus.bus import BUS_ERRORS
    try:
        bus.shutdown()
    except BUS_ERRORS:
        pass


def relay_settings(settings):
    """`settings` with every node's process a relay of bench/relay.py (the same names,
    parameters and order; the recorder and the CAN server as they are)."""
    import dataclasses

    from lancelet_ros.cli.launch import NODES, Settings

    class RelaySettings(Settings):
        def processes(self):
            return [dataclasses.replace(p, module='lancelet_ros.bench.relay')
                    if p.name in NODES else p for p in super().processes()]
    fields = {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)}
    fields['params'] = {name: {'role': name} for name in NODES}
    return RelaySettings(**fields)


def processes_run(vehicle: str, seconds: float, tmp: str, domain: int | None = None,
                  warmup: float = 5.0, record: bool = True, floor: bool = False) -> dict:
    """The stack as `lancelet launch --realtime --record` starts it (one process per node,
    CAN over python-can-remote's server on 127.0.0.1), watched from this process: a probe
    node takes motor/duty and control/wrench (stamped with the estimate's IMU stamp), a CAN
    client on the server takes the MOTOR_COMMAND frames; every arrival is stamped with
    time.time_ns() as it is taken. jitter_*: the period between successive motor/duty
    arrivals minus the control period (includes DDS delivery to the probe, ~0.1 ms);
    latency_*: from the IMU stamp to the frame's arrival at the probe's CAN client (one server
    hop more than the driver's hand-over, ~0.1 ms; plant time = system time on the wall
    clock). `stack_cpus`: the CPU the stack's processes used over the run (CPUs' worth);
    `other_processes_cpus`: the rest of the machine's, neither this process's nor the
    stack's."""
    import threading

    import can
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from lancelet_ros.canbus.bus import open_bus
    from lancelet_ros.canbus.protocol import CommandFrame, FrameError, Protocol
    from lancelet_ros.cli.launch import CanChoice, Launch, Settings
    from lancelet_ros.nodes import qos
    from lancelet_ros.nodes.conversions import ns_from_stamp
    from lancelet_ros.nodes.stack import truth_rate_for

    settings = Settings(vehicle=vehicle, mission='default', realtime=True,
                        can=CanChoice('remote', serve=True),
                        record=os.path.join(tmp, 'pp.mcap') if record else None,
                        truth_rate=truth_rate_for(vehicle), domain_id=domain)
    if floor:
        settings = relay_settings(settings)
    protocol = Protocol()
    duties: list[tuple[int, tuple[float, ...]]] = []
    wrenches: list[tuple[int, int]] = []
    frames: list[tuple[int, tuple[float, ...]]] = []
    measuring = threading.Event()
    done = threading.Event()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node('bench_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    control_period_ns = 20_000_000

    def on_duty(msg) -> None:
        if measuring.is_set():
            duties.append((time.time_ns(), tuple(msg.data)))

    def on_wrench(msg) -> None:
        if measuring.is_set():
            wrenches.append((time.time_ns(), ns_from_stamp(msg.header.stamp)))

    node.create_subscription(Float64MultiArray, 'motor/duty', on_duty, qos.RELIABLE)
    node.create_subscription(WrenchStamped, 'control/wrench', on_wrench, qos.RELIABLE)

    def listen(bus: can.BusABC) -> None:
        while not done.is_set():
            msg = bus.recv(timeout=0.1)
            if msg is None or not measuring.is_set() or \
                    msg.arbitration_id != protocol.command_id:
                continue
            t = time.time_ns()
            try:
                frame = protocol.decode(msg)
            except FrameError:
                continue
            if isinstance(frame, CommandFrame):
                frames.append((t, tuple(frame.duties)))

    try:
        with tempfile.TemporaryDirectory(prefix='lancelet-bench-launch-') as logs, \
                Launch(settings, logs) as stack:
            bus = open_bus('remote', stack.can_channel)
            listener = threading.Thread(target=listen, args=(bus,), daemon=True)
            listener.start()
            try:
                wall, stack_cpus, machine, pids = _measure(stack, ex, measuring, warmup,
                                                           seconds)
            finally:
                # off the bus before the launch stops its server
                done.set()
                listener.join(2.0)
                _shutdown_bus(bus)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    # a step publishes its duty, then its wrench (the estimate's stamp): the first wrench
    # arriving from half a control period before a duty to a whole one after it is its
    # step's (a probe stalled between taking the two sees them over 10 ms apart)
    steps = []
    w = 0
    for rx, d in duties:
        while w < len(wrenches) and wrenches[w][0] < rx - control_period_ns // 2:
            w += 1
        if w < len(wrenches) and wrenches[w][0] < rx + control_period_ns:
            steps.append((wrenches[w][1], d))
            w += 1
    matched, ambiguous = match_latencies(steps, frames, protocol.duty_resolution)
    lat = np.array(matched) * 1e-6
    arrivals = np.array([rx for rx, _ in duties], dtype=np.int64)
    jitter = np.abs(np.diff(arrivals) - control_period_ns) * 1e-6
    machine['other_processes_cpus'] = round(max(0.0, machine['other_processes_cpus']
                                                - stack_cpus), 2)
    out = {'jitter_p50_ms': _pct(jitter, 50), 'jitter_p99_ms': _pct(jitter, 99),
           'jitter_max_ms': round(float(jitter.max()), 3) if jitter.size else None,
           'control_steps': len(duties), 'control_rate_hz': round(len(duties) / wall, 2),
           'latency_p50_ms': _pct(lat, 50), 'latency_p99_ms': _pct(lat, 99),
           'latency_min_ms': round(float(lat.min()), 3) if lat.size else None,
           'latency_max_ms': round(float(lat.max()), 3) if lat.size else None,
           'latency_samples': int(lat.size), 'ambiguous_steps': ambiguous,
           'unmatched_steps': len(steps) - ambiguous - int(lat.size),
           'steps_with_thrust': sum(1 for _, d in duties if any(d)),
           'realtime_wall_s': round(wall, 2), 'processes': len(pids),
           'stack_cpus': round(stack_cpus, 2), **machine,
           'method': f'lancelet launch --realtime{" --record" if record else ""} (CAN: '
                     'python-can-remote server); arrivals at a probe process: motor/duty for '
                     'jitter, MOTOR_COMMAND frames on the CAN server for latency'}
    if not out['steps_with_thrust']:
        # a failsafe from the start (a plant stall that tripped STATUS_LOST, say): every
        # duty is 0, no step can be told from the one before, the figures are of a vehicle
        # at rest
        out['warning'] = ('no control step commanded any thrust: the mission did not fly '
                          '(see main_control_node: status in /diagnostics)')
    return out


def postprocess_run(vehicle: str, tmp: str, domain: int | None = None) -> dict:
    """`lancelet sim` on the default mission (its `run`, in this process): the wall time of
    its `write_outputs` (recording -> CSVs, metrics, summary, plots) over the run's wall time
    (summary.json's wall_s), and where that time goes."""
    import json

    from lancelet_ros.cli import sim
    from lancelet_ros.trials import trial_csv

    parser = argparse.ArgumentParser()
    sim.add_arguments(parser)
    out = os.path.join(tmp, 'sim')
    argv = ['--vehicle', vehicle, '--out', out, '--quiet']
    if domain is not None:
        argv += ['--domain-id', str(domain)]
    phases: collections.Counter = collections.Counter()

    def timed(module, name: str, phase: str):
        fn = getattr(module, name)

        def wrapper(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                phases[phase] += time.perf_counter() - t
        return fn, wrapper

    patches = [(sim, 'write_outputs', 'total'), (sim, 'recorded_arrays', 'read_recording'),
               (sim, 'trial_and_truth', 'trial_and_truth'), (trial_csv, 'write_csv', 'csv'),
               (sim, 'tracking_errors', 'metrics'), (sim, 'estimator_errors', 'metrics'),
               (sim, '_topic_counts', 'metrics'), (sim, 'plot_run', 'plots')]
    originals = []
    load = MachineLoad()
    try:
        for module, name, phase in patches:
            fn, wrapper = timed(module, name, phase)
            originals.append((module, name, fn))
            setattr(module, name, wrapper)
        code = sim.run(parser.parse_args(argv))
    finally:
        for module, name, fn in originals:
            setattr(module, name, fn)
    machine = load.report()
    if code != 0:
        raise RuntimeError(f'lancelet sim {" ".join(argv)} failed (exit {code})')
    with open(os.path.join(out, 'summary.json')) as f:
        summary = json.load(f)
    post, wall = phases.pop('total'), summary['wall_s']
    phases['other'] = post - sum(phases.values())
    return {'postprocess_fraction': round(post / wall, 4),
            'postprocess': {'postprocess_s': round(post, 3), 'run_wall_s': wall,
                            'sim_s': summary['sim_s'], 'rtf': summary['rtf'],
                            'mission': summary['mission']['result'],
                            'phases_s': {k: round(v, 3) for k, v in phases.items()},
                            **machine}}


def run(args) -> dict:
    from lancelet_ros.errors import CommandError
    for name in ('sim_seconds', 'realtime_seconds'):
        v = getattr(args, name)
        if not v > 0:
            raise CommandError(f'--{name.replace("_", "-")} must be > 0 s, got {v}')
    if not args.profile_seconds >= 0:
        raise CommandError(f'--profile-seconds must be >= 0 s, got {args.profile_seconds}')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise CommandError(f'--domain-id must be in [0, 232], got {args.domain_id}')
    if args.domain_id is None:
        domain, floor_domain = claim_domains(2, order=reversed(DOMAINS))
    else:
        domain, floor_domain = args.domain_id, claim_domains(
            1, skip=(args.domain_id,), order=reversed(DOMAINS))[0]
    out: dict = {'vehicle': args.vehicle, 'domains': {'stack': domain, 'floor': floor_domain},
                 'targets': {'rtf_fraction': '>= 0.7', 'postprocess_fraction': '<= 0.1',
                             'jitter_p99_ms': '<= 2', 'latency_p99_ms': '<= 5',
                             'rss_growth_mb': '< 50 per hour of sim time'}}
    with tempfile.TemporaryDirectory(prefix='lancelet-bench-stack-') as tmp:
        out.update(sim_run(args.vehicle, args.sim_seconds, tmp, args.profile_seconds,
                           (domain, floor_domain)))
        if not args.no_postprocess:
            out.update(postprocess_run(args.vehicle, tmp, domain))
        one = realtime_run(args.vehicle, args.realtime_seconds, tmp, domain=domain)
        out['one_process'] = one
        # the top-level wall-clock keys of step 2 stay: one process, with the recorder
        out.update({k: v for k, v in one.items() if k not in ('load_average',
                                                               'other_processes_cpus')})
        # the same without the recorder in the executor: its chunk writes (zstd, 1 MiB) are
        # the longest callbacks of the graph
        bare = realtime_run(args.vehicle, args.realtime_seconds, tmp, record=False,
                            domain=domain)
        out['without_recorder'] = {k: bare[k] for k in (
            'jitter_p50_ms', 'jitter_p99_ms', 'latency_p50_ms', 'latency_p99_ms', 'overruns',
            'load_average', 'other_processes_cpus')}
        if not args.no_processes:
            keys = ('jitter_p50_ms', 'jitter_p99_ms', 'latency_p50_ms', 'latency_p99_ms',
                    'stack_cpus', 'load_average', 'other_processes_cpus')
            per = processes_run(args.vehicle, args.realtime_seconds, tmp, domain=domain)
            floor = processes_run(args.vehicle, args.realtime_seconds, tmp, domain=domain,
                                  floor=True)
            bare = processes_run(args.vehicle, args.realtime_seconds, tmp, domain=domain,
                                 record=False)
            per['without_recorder'] = {k: bare[k] for k in keys}
            per['floor'] = {k: floor[k] for k in keys}
            for k in ('jitter_p99_ms', 'latency_p50_ms', 'latency_p99_ms'):
                if per[k] is not None and floor[k]:
                    per[k.replace('_ms', '_over_floor')] = round(per[k] / floor[k], 3)
            out['per_node_processes'] = per
    out['cpu_count'] = os.cpu_count()
    out['load_average'] = [round(x, 2) for x in os.getloadavg()]
    out['load_average_1min'] = out['load_average'][0]
    return out
