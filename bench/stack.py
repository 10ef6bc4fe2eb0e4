"""The whole node stack: real-time factor, control-loop jitter, sensor-to-CAN latency, memory.

`lancelet bench stack [--sim-seconds S] [--realtime-seconds S] [--json OUT]`, the five nodes
and the MCAP recorder as `lancelet sim` runs them (nodes/stack.py), default rates, default
mission:

- rtf: sim seconds per wall second on sim time (lock step, as fast as it goes), measured after
  a warm-up (numba compilation, first allocations), recording to a temporary MCAP file, on a
  dive-and-hold mission (the closed loop runs throughout; the default mission ends at ~100 s).
- profile: after that run, `Graph.profile(--profile-seconds)` on the same mission: each
  callback's cost (ms per sim s, calls per sim s, us per call; the top ones) and the graph's
  own share (taking and deserializing messages, dispatch, clocks): where the RTF goes.
- rss_growth_mb: resident memory (/proc/self/statm) sampled every 10 s of sim time over the
  same run; the least-squares slope of RSS against sim time after the warm-up, times 3600 s:
  the growth over one hour of sim time, EXTRAPOLATED from the run's length (in the JSON as
  `rss_method`, with the samples). The recording streams to disk in 1 MiB chunks, so anything
  that grows is a leak.
- jitter_*: on the wall clock (`Graph(sim_time=False)`, every node on the system clock), the
  period between successive control steps (main_control_node.on_step, perf_counter) minus
  the nominal 20 ms, absolute value, p50 and p99.
- latency_*: on the wall clock, from the stamp of the IMU sample behind the estimate a control
  step used to the moment motor_driver_node has handed the MOTOR_COMMAND frame with that
  step's duties to the CAN bus (python-can virtual; SocketCAN would add the kernel's queue).
  Stamps are the plant's integration grid (plant time = system time in this mode), so the
  figure includes the plant's own timer lag, the board's 2 ms link latency, the estimator and
  the loop. p50 and p99. Measured with the recorder (as `lancelet sim --realtime` runs) and,
  under `without_recorder`, without it. Wall-clock figures depend on what else the machine
  runs: the JSON carries the CPU count and the load average.
Targets (issue 3): rtf >= 10, p99 jitter <= 2 ms, p99 latency <= 5 ms, RSS growth < 50 MB/h.
"""
from __future__ import annotations

import os
import resource
import tempfile
import time

import numpy as np

WARMUP_S = 60.0          # s of sim time before RTF and memory are measured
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


def add_arguments(parser) -> None:
    parser.add_argument('--sim-seconds', type=float, default=240.0,
                        help='sim time of the RTF / memory run after the warm-up (default 240)')
    parser.add_argument('--realtime-seconds', type=float, default=15.0,
                        help='wall time of each jitter / latency run, with and without the '
                             'recorder (default 15)')
    parser.add_argument('--profile-seconds', type=float, default=30.0,
                        help='sim time of the per-callback profile after the RTF run '
                             '(default 30; 0 = none)')
    parser.add_argument('--vehicle', default='lancelet_4jet', help='vehicle file or name')


def _rss_mb() -> float:
    with open('/proc/self/statm') as f:
        pages = int(f.read().split()[1])
    return pages * resource.getpagesize() / 2**20


def _pct(x, q) -> float | None:
    x = np.asarray(x, dtype=float)
    return round(float(np.percentile(x, q)), 4) if x.size else None


def _profile(g, seconds: float, top: int = 12) -> dict:
    """Graph.profile, rounded, the `top` most expensive callbacks by name."""
    p = g.profile(seconds)
    costs = list(p['costs'].items())
    return {'rtf': round(p['rtf'], 3), 'sim_s': round(p['sim_s'], 3),
            'graph_ms_per_sim_s': round(p['graph_ms_per_sim_s'], 2),
            'callbacks_ms_per_sim_s': round(sum(c['ms_per_sim_s'] for _, c in costs), 2),
            'top': {name: {k: round(v, 2) for k, v in c.items()} for name, c in costs[:top]}}


def sim_run(vehicle: str, sim_seconds: float, tmp: str, profile_seconds: float = 0.0) -> dict:
    from lancelet_ros.nodes.graph import Graph
    from lancelet_ros.nodes.stack import build_stack

    mission = os.path.join(tmp, 'bench_hold.yaml')
    with open(mission, 'w') as f:
        f.write(HOLD_MISSION)
    with Graph(sim_time=True, fast_clock=True) as g:
        stack = build_stack(g, vehicle=vehicle, mission=mission,
                            record=os.path.join(tmp, 'rtf.mcap'))
        samples = []

        def tick(t_ns: int) -> None:
            if t_ns % round(SAMPLE_EVERY_S * 1e9) == 0:
                samples.append((t_ns * 1e-9, _rss_mb()))
        g.run(WARMUP_S, on_tick=tick)
        stats = g.run(sim_seconds, on_tick=tick)
        callbacks = stats.callbacks
        profile = _profile(g, profile_seconds) if profile_seconds > 0 else None
        stack.close()
        mode = stack.main_control.control_status.mode
    t, rss = np.array(samples).T
    keep = t > WARMUP_S
    slope = float(np.polyfit(t[keep], rss[keep], 1)[0]) if keep.sum() >= 3 else float('nan')
    return {'rtf': round(stats.rtf, 3), 'rtf_sim_s': round(stats.sim_s, 3),
            'rtf_wall_s': round(stats.wall_s, 3),
            'callbacks_per_sim_s': round(callbacks / stats.sim_s, 1),
            'mission_mode_at_end': mode,
            'rss_growth_mb': round(slope * 3600.0, 2),
            'rss_method': f'least-squares slope of RSS over {t[keep][0]:.0f}..{t[keep][-1]:.0f} '
                          f's of sim time (after a {WARMUP_S:.0f} s warm-up), dive and hold '
                          'at 1 m, recording to MCAP, times 3600 s: extrapolated to one hour '
                          'of sim time',
            'rss_change_in_window_mb': round(float(rss[keep][-1] - rss[keep][0]), 2),
            'rss_samples_mb': [[round(a, 1), round(b, 2)] for a, b in zip(t, rss)],
            'rss_start_mb': round(float(rss[keep][0]), 2),
            'rss_end_mb': round(float(rss[-1]), 2), 'profile': profile}


def realtime_run(vehicle: str, seconds: float, tmp: str, record: bool = True) -> dict:
    from lancelet_ros.nodes.graph import Graph
    from lancelet_ros.nodes.stack import build_stack

    steps: list[int] = []
    cause: dict[tuple, int] = {}
    latency_ns: list[int] = []
    with Graph(sim_time=False) as g:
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
            send(duties, now)
            sent = time.time_ns()
            stamp = cause.pop(tuple(round(float(d), 9) for d in duties), None)
            if stamp is not None:
                latency_ns.append(sent - stamp)
        driver._command = command
        g.run(2.0)                       # start-up: estimator initialisation, first frames
        steps.clear()
        latency_ns.clear()
        stats = g.run(seconds)
        stack.close()
    period_ns = control.period_ns
    jitter = np.abs(np.diff(np.array(steps, dtype=np.int64)) - period_ns) * 1e-6
    lat = np.array(latency_ns) * 1e-6
    return {'jitter_p50_ms': _pct(jitter, 50), 'jitter_p99_ms': _pct(jitter, 99),
            'jitter_max_ms': round(float(jitter.max()), 3) if jitter.size else None,
            'control_steps': len(steps), 'control_rate_hz': round(
                len(steps) / stats.wall_s, 2) if stats.wall_s > 0 else None,
            'latency_p50_ms': _pct(lat, 50), 'latency_p99_ms': _pct(lat, 99),
            'latency_max_ms': round(float(lat.max()), 3) if lat.size else None,
            'latency_samples': int(lat.size), 'realtime_wall_s': round(stats.wall_s, 2)}


def run(args) -> dict:
    from lancelet_ros.errors import CommandError
    for name in ('sim_seconds', 'realtime_seconds'):
        v = getattr(args, name)
        if not v > 0:
            raise CommandError(f'--{name.replace("_", "-")} must be > 0 s, got {v}')
    if not args.profile_seconds >= 0:
        raise CommandError(f'--profile-seconds must be >= 0 s, got {args.profile_seconds}')
    out: dict = {'vehicle': args.vehicle, 'targets': {
        'rtf': '>= 10', 'jitter_p99_ms': '<= 2', 'latency_p99_ms': '<= 5',
        'rss_growth_mb': '< 50 per hour of sim time'}}
    with tempfile.TemporaryDirectory(prefix='lancelet-bench-stack-') as tmp:
        out.update(sim_run(args.vehicle, args.sim_seconds, tmp, args.profile_seconds))
        out.update(realtime_run(args.vehicle, args.realtime_seconds, tmp))
        # the same without the recorder in the executor: its chunk writes (zstd, 1 MiB) are
        # the longest callbacks of the graph
        bare = realtime_run(args.vehicle, args.realtime_seconds, tmp, record=False)
        out['without_recorder'] = {k: bare[k] for k in ('jitter_p50_ms', 'jitter_p99_ms',
                                                        'latency_p50_ms', 'latency_p99_ms')}
    out['cpu_count'] = os.cpu_count()
    out['load_average_1min'] = round(os.getloadavg()[0], 2)
    return out
