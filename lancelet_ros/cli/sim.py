"""Run the whole node stack on a mission: trial.mcap, trial.csv, summary.json, plots.png.

    lancelet sim [--vehicle FILE] [--mission NAME] [--duration S] [--realtime] [--seed N] --out DIR

The five nodes (plant, sensor board, estimator, main control, motor driver; CAN over a private
python-can virtual bus) and the MCAP recorder run in one process (`nodes/stack.py`), on sim time
as fast as the CPU allows, or on the wall clock with --realtime. The run ends when the mission
is done or aborted (plus 1 s), when a failsafe has held the vehicle surfaced for 3 s, after
--duration, or on SIGINT/SIGTERM: the MCAP file then keeps everything up to the signal and the
other files are written from what was recorded.

Outputs in DIR:
  trial.mcap    every topic (ROS 2 MCAP: ros2 bag, Foxglove, mcap_ros2, rosbags)
  trial.csv     the trial CSV (trials/trial_csv.py) on the control-period grid: t (s from the
                start), cmd_<jet> (motor/duty), and the measured channels built from the
                recorded sensor topics only: depth (static port), roll/pitch/yaw (estimator
                imu/data), p/q/r and ax/ay/az (imu/data_raw), u (pitot), mx/my/mz, p_static,
                p_pitot, voltage (motor board status on /diagnostics)
  truth.csv     the true state on the same grid (truth/odom, truth/jets)
  summary.json  mission result and segments, real-time factor, tracking errors, estimator
                errors against truth, CAN frame counts and errors, messages per topic
  plots.png     depth, attitude, speed, jet thrust and duty: truth against estimate

The files are built from the recording by lancelet_ros.trials (recording, metrics, plots),
which `lancelet_ros.trials.reader.read_trial` also uses to read a trial.mcap back.
"""
from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from collections.abc import Sequence

import numpy as np

from lancelet_ros.trials.metrics import estimator_errors, tracking_errors
from lancelet_ros.trials.plots import plot_run
from lancelet_ros.trials.plots import preload as preload_plotting
from lancelet_ros.trials.recording import recorded_arrays, trial_and_truth

CONTROL_DIAG_PERIOD = 0.1     # s: main_control_node's /diagnostics in a sim (tracking errors)
DONE_TAIL = 1.0               # s recorded after the mission ends
SURFACED_HOLD = 3.0           # s surfaced under a failsafe before the run ends
PROGRESS_EVERY = 2.0          # s of wall time between progress lines


def add_arguments(parser) -> None:
    parser.add_argument('--vehicle', default='lancelet_4jet',
                        help='vehicle file: a name in config/vehicles or a path '
                             '(default lancelet_4jet)')
    parser.add_argument('--mission', default='default',
                        help='mission: a name in config/missions or a path (default default)')
    parser.add_argument('--duration', type=float, default=None,
                        help="longest run in s (default: the mission's length)")
    parser.add_argument('--realtime', action='store_true',
                        help='run on the wall clock instead of sim time as fast as possible')
    parser.add_argument('--seed', type=int, default=0, help='sensor noise seed (default 0)')
    parser.add_argument('--inject', action='append', default=[], metavar='SPEC',
                        help='a plant effect the truth has and the onboard nodes do not know '
                             '(gap.effects vocabulary, e.g. buoyancy_offset=-0.1; repeat for '
                             'more), for `lancelet gap diagnose` to find in the recording')
    parser.add_argument('--out', required=True, metavar='DIR', help='output folder')
    parser.add_argument('--domain-id', type=int, default=None, metavar='N',
                        help='ROS domain of the run (default: ROS_DOMAIN_ID); two runs at once '
                             'on one machine need different domains, or their topics mix')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')


# ---- the mission's length -------------------------------------------------------------------

def mission_length(mission, params) -> float:
    """Upper bound of a mission's duration (s): each segment's duration, timeout or manoeuvre
    length, whichever ends it first at the latest."""
    from lancelet_ros.control.maneuvers import make_maneuver
    total = 0.0
    for s in mission.segments:
        ends = []
        if s.duration is not None:
            ends.append(s.duration)
        if s.until:
            ends.append(s.timeout)
        if s.kind == 'maneuver' and not s.until:
            ends.append(make_maneuver(s.maneuver, params, s.maneuver_duration).duration)
        total += min(ends) if ends else 0.0
    return total


# ---- running --------------------------------------------------------------------------------

class _Watch:
    """Per-tick bookkeeping: segment transitions, mission end, progress lines (cheap)."""

    def __init__(self, graph, stack, t0_ns: int, duration: float, quiet: bool):
        self.graph, self.stack, self.t0_ns = graph, stack, t0_ns
        self.duration, self.quiet = duration, quiet
        self.segments: list[dict] = []
        self.failsafe: dict | None = None
        self.end: dict | None = None
        self._surfaced_since: float | None = None
        self._wall0 = self._wall_last = time.perf_counter()
        self._last_key = None
        self.t = 0.0

    def __call__(self, t_ns: int) -> None:
        t = (t_ns - self.t0_ns) * 1e-9
        self.t = t
        st = self.stack.main_control.control_status
        if st is not None:
            key = (st.mode, st.segment)
            if key != self._last_key:
                self._last_key = key
                self.segments.append({'t': round(t, 4), 'mode': st.mode,
                                      'segment': st.segment or None})
            if st.failsafe.tripped and self.failsafe is None:
                self.failsafe = {'t': round(t, 4), 'code': st.failsafe.code,
                                 'reason': st.failsafe.reason}
            if self.end is None and st.mode in ('done', 'aborted'):
                self.end = {'t': t, 'result': st.mode, 'note': st.message}
            if st.recovery == 'surfaced':
                if self._surfaced_since is None:
                    self._surfaced_since = t
                if self.end is None and t - self._surfaced_since >= SURFACED_HOLD:
                    self.end = {'t': t, 'result': 'failsafe', 'note': st.message}
            else:
                self._surfaced_since = None
            if self.end is not None and t - self.end['t'] >= DONE_TAIL:
                self.graph.stop('mission ' + self.end['result'])
        wall = time.perf_counter()
        if not self.quiet and wall - self._wall_last >= PROGRESS_EVERY:
            self._wall_last = wall
            self.progress(t, wall)

    def progress(self, t: float, wall: float) -> None:
        st = self.stack.main_control.control_status
        est = self.stack.main_control.estimate
        rtf = t / (wall - self._wall0) if wall > self._wall0 else float('nan')
        what = f'{st.mode} {st.segment}'.strip() if st is not None else 'waiting'
        depth = f'  depth {est.depth:5.2f} m' if est is not None else ''
        late = ''
        if not self.graph.sim_time:
            timing = self.graph.timing_summary()
            if timing['late_ticks']:
                late = (f'  LATE {timing["late_ticks"]} ticks ({timing["overruns"]} skipped, '
                        f'worst {timing["worst_lateness_ms"]:.0f} ms)')
        print(f'sim {t:7.1f} / {self.duration:.0f} s  RTF {rtf:5.1f}  {what}{depth}{late}',
              file=sys.stderr, flush=True)


def _check_inputs(args):
    from lancelet_ros.control.mission import load_mission
    from lancelet_ros.errors import CommandError, InputError
    from lancelet_ros.gap.effects import parse_effects
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.paths import vehicle_path

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CommandError(f'--duration must be a positive number of seconds, '
                           f'got {args.duration}')
    if args.seed < 0:
        raise CommandError(f'--seed must be >= 0, got {args.seed}')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise CommandError(f'--domain-id must be in [0, 232], got {args.domain_id}')
    try:
        vpath = vehicle_path(args.vehicle)
        params = load_vehicle(vpath)
    except (OSError, InputError) as e:
        raise CommandError(f'--vehicle {args.vehicle}: {e}') from None
    try:
        mission = load_mission(args.mission, params=params)
    except (OSError, InputError) as e:
        raise CommandError(f'--mission {args.mission}: {e}') from None
    try:
        effects = parse_effects(args.inject, params)
    except InputError as e:
        raise CommandError(f'--inject: {e}') from None
    sensor = [str(e) for e in effects if e.is_sensor]
    if sensor:
        raise CommandError(f'--inject {", ".join(sensor)}: the node stack takes plant effects '
                           'only (the sensor board has no channel faults); use lancelet trial')
    return vpath, params, mission


def run(args) -> int:
    # SIGTERM outside Graph.run (set-up, read-back) must still end in closed files
    def _terminate(*_):
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, _terminate) if _is_main_thread() else None
    try:
        return _run(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _is_main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _run(args) -> int:
    vpath, params, mission = _check_inputs(args)
    preload_plotting()          # matplotlib imports while the stack is built, not after the run
    from lancelet_ros.nodes.graph import Graph, GraphRunError
    from lancelet_ros.nodes.stack import build_stack

    out = args.out
    os.makedirs(out, exist_ok=True)
    mcap_path = os.path.join(out, 'trial.mcap')
    length = mission_length(mission, params)
    duration = args.duration if args.duration is not None else length + 2.0 * DONE_TAIL
    graph = Graph(sim_time=not args.realtime, fast_clock=True, domain_id=args.domain_id)
    stack = None
    stopped = None      # what ended the run when Graph.run did not return its stats
    error = None
    try:
        stack = build_stack(graph, vehicle=vpath, mission=mission.source, seed=args.seed,
                            record=mcap_path, overrides={
                                'plant_node': {'inject': list(args.inject)},
                                'main_control_node': {
                                'diagnostics_period': CONTROL_DIAG_PERIOD}})
        t0_ns = stack.plant.now_ns
        # trial.csv's grid is the control period: main control's `rate` parameter
        period = 1.0 / float(stack.main_control.get_parameter('rate').value)
        watch = _Watch(graph, stack, t0_ns, duration, args.quiet)
        if not args.quiet:
            print(f'lancelet sim: {params.name}, mission {mission.name} (up to {length:.0f} s), '
                  f'{"wall clock" if args.realtime else "sim time"}, seed {args.seed} -> {out}',
                  file=sys.stderr, flush=True)
        try:
            stats = graph.run(duration, on_tick=watch)
        except KeyboardInterrupt:
            stopped, stats = 'SIGINT', None
        except GraphRunError as e:
            # the recording up to the error is still turned into the run's files
            stopped, stats, error = 'error', e.stats, str(e)
            print(f'lancelet sim: the run stopped on an error: {e}', file=sys.stderr,
                  flush=True)
        if not args.quiet:
            watch.progress(watch.t, time.perf_counter())
        can_stats = _can_stats(stack)
        stack.close()                      # the MCAP file is complete from here on
    finally:
        if stack is not None:
            stack.close()
        graph.shutdown()
    summary = write_outputs(out, mcap_path, params, mission, args, stats, watch, can_stats,
                            t0_ns, period, stopped, error, sorted(graph.name_clashes))
    if not args.quiet:
        m = summary['mission']
        print(f'lancelet sim: mission {m["result"]} at {summary["sim_s"]:.1f} s, RTF '
              f'{summary["rtf"]:.1f}, stopped by {summary["stopped_by"]}; files in {out}',
              file=sys.stderr, flush=True)
    if summary.get('name_clashes'):
        print(f'lancelet sim: another run on this ROS domain had nodes named '
              f'{", ".join(summary["name_clashes"])}: its messages mixed into this one '
              '(give each run its own --domain-id)', file=sys.stderr, flush=True)
    return 1 if error else 0


def _can_stats(stack) -> dict:
    from lancelet_ros.canbus.protocol import FRAME_ERROR_KINDS
    d = dict(stack.motor_driver.driver.stats)
    b = dict(stack.plant.board.stats)
    for s in (d, b):
        s['rx_malformed'] = sum(s.get(f'rx_{k}', 0) for k in FRAME_ERROR_KINDS)
    return {'motor_driver': d, 'motor_board': b}


# ---- outputs --------------------------------------------------------------------------------

def _topic_counts(mcap_path: str) -> dict:
    from mcap.reader import make_reader
    with open(mcap_path, 'rb') as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        return {}
    topics = {c.id: c.topic for c in summary.channels.values()}
    return {topics[k]: int(v) for k, v in
            sorted(summary.statistics.channel_message_counts.items(), key=lambda kv: topics[kv[0]])}


def write_outputs(out: str, mcap_path: str, params, mission, args, stats, watch, can_stats,
                  t0_ns: int, period: float, stopped: str | None = None,
                  error: str | None = None, name_clashes: Sequence[str] = ()) -> dict:
    """trial.csv, truth.csv, summary.json and plots.png from the finished recording, the CSVs
    on the grid of `period` (s, the control period).

    `stopped` overrides `stats.stopped_by` (a SIGINT outside the run, an error); `error` is
    the message of the error that ended the run; `name_clashes` the stack's nodes that
    another node on the ROS domain was named as (Graph.name_clashes: its messages mixed in)."""
    from lancelet_ros.trials.trial_csv import write_csv
    jets = [th.name for th in params.thrusters]
    a = recorded_arrays(mcap_path, t0_ns, jets)
    trial, truth, notes = trial_and_truth(a, params, args.seed, period)
    files = {'mcap': mcap_path}
    if trial:
        files['csv'] = write_csv(os.path.join(out, 'trial.csv'), trial)
        files['truth_csv'] = write_csv(os.path.join(out, 'truth.csv'), truth)
    stopped = stopped or (stats.stopped_by if stats else 'SIGINT')
    if watch.end is not None:
        result = watch.end['result']
    elif stopped == 'error':
        result = 'error'
    elif stopped in ('SIGINT', 'SIGTERM'):
        result = 'interrupted'
    elif watch.failsafe is not None:
        result = 'failsafe'
    else:
        result = 'incomplete'
    sim_s = stats.sim_s if stats is not None else watch.t
    wall_s = stats.wall_s if stats is not None else float('nan')
    summary = {
        'vehicle': params.name, 'vehicle_file': params.source,
        'mission': {'name': mission.name, 'file': mission.source, 'result': result,
                    'note': watch.end['note'] if watch.end else '',
                    'segments_planned': [s.name for s in mission.segments],
                    'segments': watch.segments, 'failsafe': watch.failsafe},
        'seed': args.seed, 'clock': 'wall' if args.realtime else 'sim',
        'inject': list(args.inject),
        'stopped_by': stopped, 'sim_s': round(sim_s, 4), 'wall_s': round(wall_s, 3),
        'rtf': round(sim_s / wall_s, 3) if wall_s and wall_s > 0 else None,
        'tracking': tracking_errors(a, watch.segments),
        'estimator': estimator_errors(a),
        'can': can_stats,
        'messages': _topic_counts(mcap_path),
        'csv_notes': notes, 'files': files,
    }
    if error:
        summary['error'] = error
    if name_clashes:
        summary['name_clashes'] = list(name_clashes)
    if stats is not None and stats.timing is not None:
        # wall clock: achieved timer rates, late and skipped ticks, worst lateness, per node
        summary['timing'] = stats.timing
        summary['overruns'] = stats.timing['overruns']
        summary['worst_lateness_ms'] = round(stats.timing['worst_lateness_ms'], 3)
    if stats is not None:
        summary['ticks_after_stop'] = stats.ticks_after_stop
    if args.realtime:
        summary['t0_epoch_s'] = t0_ns * 1e-9
    if trial:
        files['plots'] = plot_run(os.path.join(out, 'plots.png'), a, trial, truth, watch.segments,
                                  f'{params.name}, mission {mission.name}, seed {args.seed}: '
                                  f'{result} at {sim_s:.1f} s')
    files['summary'] = os.path.join(out, 'summary.json')
    with open(files['summary'], 'w') as f:
        json.dump(summary, f, indent=2, default=_json_default)
        f.write('\n')
    return summary


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)
