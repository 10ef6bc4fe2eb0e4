"""Gap diagnosis speed: one 60 s Lancelet trial, and the Haizhe blind trials after calibration.

`lancelet bench gap [--duration S] [--haizhe DIR] [--haizhe-trials N] [--jobs N] [--json OUT]`

1. A 60 s zigzag of lancelet_4jet with a hidden `drag_scale=1.5` (trials.runner.run_trial) is
   diagnosed in this process. `seconds_per_trial` is its wall time, `replay_seconds` one plain
   replay of the same trial (Vehicle.simulate of its commands, best of 5, measured in the
   same run), `replay_equivalents_per_trial` their ratio (machine-free; target <= 300);
   `cpu_seconds_per_trial` the process's CPU time in it (numba's threads summed),
   `warm_seconds_per_trial` (`warm_replay_equivalents_per_trial`) a second diagnosis of the
   same trial, without the first call's one-time costs, and `simulated_replays_per_trial`
   the diagnosis's simulation counted in replays of the trial (its `timing.replays`: the
   kernel's share of the work, whatever the machine; the rest is Python around it).
2. The Haizhe vehicle is calibrated on `reference/` (`calibration_seconds`, not cached here),
   then the `blind/` trials (all 245, or the first `--haizhe-trials`) are diagnosed with
   `--jobs` processes: `haizhe_seconds_per_trial` (wall time over trials: with 2 jobs, half
   the time one trial takes) and `haizhe_replay_equivalents_per_trial` against one plain
   replay of a Haizhe trial (`haizhe_simulated_replays_per_trial`: the mean simulation, as
   above). The verdicts are counted, never scored: blind/ has no labels.
Wall-clock figures: other work on the machine slows them (`load_average_1min`).
"""
from __future__ import annotations

import glob
import os
import time

import numpy as np

HAIZHE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), '..',
                      'shared', 'data', 'haizhe')


def add_arguments(parser) -> None:
    parser.add_argument('--duration', type=float, default=60.0, help='Lancelet trial, s')
    parser.add_argument('--haizhe', default=HAIZHE, help='Haizhe data folder (reference/, '
                        'blind/); skipped when missing')
    parser.add_argument('--haizhe-trials', type=int, default=None, metavar='N',
                        help='diagnose only the first N blind trials (default: all)')
    parser.add_argument('--jobs', type=int, default=2, help='processes for the Haizhe batch')


def replay_seconds(doc: dict, log, repeats: int = 5) -> float:
    """Best wall time of one plain replay of a trial's commands (compiled beforehand)."""
    from lancelet_ros.model.params import vehicle_from_dict
    from lancelet_ros.model.vehicle import Vehicle
    v = Vehicle(vehicle_from_dict(doc))
    U = log.commands
    x0 = v.initial_state(position=(0.0, 0.0, -float(log['depth'][0])))
    dt = float(np.median(np.diff(log.t)))
    v.simulate(x0, U[:10], dt)
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        v.simulate(x0, U, dt)
        best = min(best, time.perf_counter() - t0)
    return best


def run(args) -> dict:
    from lancelet_ros.gap.diagnose import DiagnoseOptions, diagnose
    from lancelet_ros.paths import read_yaml, vehicle_path
    from lancelet_ros.trials.runner import run_trial
    from lancelet_ros.trials.trial_csv import TrialLog
    if not args.duration > 0:
        raise ValueError(f'--duration must be > 0 s, got {args.duration}')
    vpath = vehicle_path('lancelet_4jet')
    doc = read_yaml(vpath, 'vehicle file')
    r = run_trial(vpath, 'zigzag', duration=args.duration, seed=1, inject=['drag_scale=1.5'])
    log = TrialLog(r.trial, source='zigzag drag_scale=1.5')
    rep0 = replay_seconds(doc, log)
    t0, c0 = time.perf_counter(), time.process_time()
    entry = diagnose([log], doc, DiagnoseOptions(), source=vpath)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    # the same diagnosis again: without the first call's one-time costs (numba's cache
    # loaded, modules imported), as every trial after the first of a batch
    t1 = time.perf_counter()
    diagnose([log], doc, DiagnoseOptions(), source=vpath)
    warm = time.perf_counter() - t1
    rep = min(rep0, replay_seconds(doc, log))
    out = {'seconds_per_trial': seconds, 'replay_seconds': rep,
           'replay_equivalents_per_trial': seconds / rep,
           'cpu_seconds_per_trial': cpu, 'warm_seconds_per_trial': warm,
           'simulated_replays_per_trial': entry['timing']['replays'],
           'warm_replay_equivalents_per_trial': warm / rep,
           'lancelet_verdict': {k: entry['verdict'][k] for k in ('effect', 'params', 'shrink')},
           'load_average_1min': os.getloadavg()[0],
           'targets': {'replay_equivalents_per_trial': '<= 300',
                       'haizhe_replay_equivalents_per_trial': '<= 300'}}
    ref = sorted(glob.glob(os.path.join(args.haizhe, 'reference', '*.csv')))
    blind = sorted(glob.glob(os.path.join(args.haizhe, 'blind', '*.csv')))
    if ref and blind:
        out.update(_haizhe(ref, blind[:args.haizhe_trials], args.jobs))
    return out


def _haizhe(ref: list[str], blind: list[str], jobs: int) -> dict:
    from lancelet_ros.gap import batch
    from lancelet_ros.gap.calibrate import calibrate, options_from
    from lancelet_ros.paths import config_path, vehicle_path
    from lancelet_ros.trials.reader import read_trial
    vpath = vehicle_path('haizhe')
    cmap = config_path('trials', 'haizhe.yaml')
    t0 = time.perf_counter()
    doc, info = calibrate(vpath, ref, cmap, jobs)
    calibration = time.perf_counter() - t0
    opt = options_from(info, column_map=cmap, calibration=doc)
    first = read_trial(blind[0], cmap)
    # the replay before and after the batch, the faster: right after it the pool's workers
    # may still be ending, and a 0.4 ms replay measured then came out 0.66 ms
    rep0 = replay_seconds(doc, first)
    t1 = time.perf_counter()
    entries = batch.run([[p] for p in blind], vpath, opt, jobs=jobs)
    per_trial = (time.perf_counter() - t1) / len(blind)
    rep = min(rep0, replay_seconds(doc, first))
    counts: dict[str, int] = {}
    work = [e['timing']['replays'] for e in entries if 'timing' in e]
    for e in entries:
        key = e['verdict']['effect'] if 'verdict' in e else 'error'
        counts[key] = counts.get(key, 0) + 1
    return {'calibration_seconds': calibration, 'haizhe_trials': len(blind),
            'haizhe_seconds_per_trial': per_trial, 'haizhe_replay_seconds': rep,
            'haizhe_replay_equivalents_per_trial': per_trial / rep,
            'haizhe_simulated_replays_per_trial': float(np.mean(work)) if work else None,
            'haizhe_verdict_counts': counts, 'haizhe_jobs': jobs}
