"""Identification speed and accuracy: 6 parameters of the Lancelet from one 60 s trial.

`lancelet bench identify [--duration S] [--rate HZ] [--seed N] [--json OUT]` makes a zigzag
trial of lancelet_4jet with `lancelet trial --inject` effects (trials.runner.run_trial: the
plant, the manoeuvre closed over the true state, the sensor models and the onboard attitude
filter) and identifies the six parameters those effects change, starting from the nominal
file:

    hydrodynamics.scales.drag        drag_scale=1.3
    mass.buoyancy_offset             buoyancy_offset=-0.05 (N)
    thrusters.defaults.time_constant thruster_lag=0.25 (s)
    thrusters.units.jet2.gain        thrust_loss:jet2=0.2 (gain 0.8)
    hydrodynamics.scales.added_mass  added_mass_scale=1.2
    mass.r_G.2                       cg_offset=0,0,-0.001 (CG z -0.003 m)

Figures: `seconds` (the identification's wall time: the whole `ident.identify` call, nominal
fit figures included), `replay_seconds` (one plain replay of the same trial: Vehicle.simulate
of its commands, best of `--replays`, measured before and after in the same run),
`replay_equivalents` = seconds / replay_seconds (machine-free; target <= 100),
`simulated_replays` (the kernel's work alone: trial replays simulated over all batch calls,
independent of the machine's load), `n_params`,
`iterations`, `max_rel_error` (estimates against the truth, target <= 0.05), and per
parameter the estimate, its Cramer-Rao standard error and (estimate - truth) / stderr.
Wall-clock figures: other work on the machine slows them (`load_average_1min`).
"""
from __future__ import annotations

import os
import time

import numpy as np

TRUTH = {
    'hydrodynamics.scales.drag': (1.3, 'drag_scale=1.3'),
    'mass.buoyancy_offset': (-0.05, 'buoyancy_offset=-0.05'),
    'thrusters.defaults.time_constant': (0.25, 'thruster_lag=0.25'),
    'thrusters.units.jet2.gain': (0.8, 'thrust_loss:jet2=0.2'),
    'hydrodynamics.scales.added_mass': (1.2, 'added_mass_scale=1.2'),
    'mass.r_G.2': (-0.003, 'cg_offset=0,0,-0.001'),
}


def add_arguments(parser) -> None:
    parser.add_argument('--vehicle', default='lancelet_4jet', help='vehicle (default '
                        'lancelet_4jet)')
    parser.add_argument('--duration', type=float, default=60.0, help='trial length, s')
    parser.add_argument('--rate', type=float, default=100.0, help='log rate, Hz')
    parser.add_argument('--seed', type=int, default=1, help='sensor noise seed')
    parser.add_argument('--replays', type=int, default=5,
                        help='plain replays timed before and after (best of them)')


def _replay_seconds(doc: dict, log, repeats: int) -> float:
    from lancelet_ros.model.params import vehicle_from_dict
    from lancelet_ros.model.vehicle import Vehicle
    v = Vehicle(vehicle_from_dict(doc))
    U = log.commands
    x0 = v.initial_state(position=(0.0, 0.0, -float(log['depth'][0])))
    dt = float(np.median(np.diff(log.t)))
    v.simulate(x0, U, dt)                     # compiled
    best = float('inf')
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        v.simulate(x0, U, dt)
        best = min(best, time.perf_counter() - t0)
    return best


def run(args) -> dict:
    import yaml

    from lancelet_ros.ident.output_error import identify
    from lancelet_ros.ident.replay import DEFAULT_SEGMENT
    from lancelet_ros.paths import vehicle_path
    from lancelet_ros.trials.runner import run_trial
    from lancelet_ros.trials.trial_csv import TrialLog
    path = vehicle_path(args.vehicle)
    with open(path) as f:
        doc = yaml.safe_load(f)
    names = list(TRUTH)
    t0 = time.perf_counter()
    trial = run_trial(path, 'zigzag', duration=args.duration, seed=args.seed, rate=args.rate,
                      inject=[spec for _v, spec in TRUTH.values()])
    t_trial = time.perf_counter() - t0
    log = TrialLog(dict(trial.trial), source=f'zigzag {args.duration:g} s, seed {args.seed}')
    # numba compiles on first use: one short identification first, not timed
    identify(doc, [TrialLog({k: v[:400] for k, v in log.columns.items()}, source='warm-up')],
             names[:2], source=path, max_iterations=2)
    before = _replay_seconds(doc, log, args.replays)
    t0 = time.perf_counter()
    res = identify(doc, [log], names, source=path)
    seconds = time.perf_counter() - t0
    replay = min(before, _replay_seconds(doc, log, args.replays))
    truth = np.array([TRUTH[n][0] for n in names])
    rel = np.abs(res.estimate - truth) / np.abs(truth)
    import numba
    return {
        'vehicle': os.path.basename(path), 'trial_seconds': float(args.duration),
        'rate_hz': float(args.rate), 'samples': len(log), 'trial_build_seconds': t_trial,
        'seconds': seconds, 'replay_seconds': replay,
        'replay_equivalents': seconds / replay, 'n_params': len(names),
        # the batch kernel's share, machine-free: trial replays simulated (rows x steps)
        'simulated_replays': res.replays,
        'iterations': res.iterations, 'converged': res.converged,
        'max_rel_error': float(np.max(rel)),
        'params': {n: {'truth': float(t), 'nominal': float(a), 'estimate': float(b),
                       'stderr': float(s), 'z': float((b - t) / s) if s > 0 else None,
                       'rel_error': float(r)}
                   for n, t, a, b, s, r in zip(names, truth, res.nominal, res.estimate,
                                               res.stderr, rel)},
        'segment_length_s': DEFAULT_SEGMENT, 'fitted_channels': sorted(res.noise_std),
        'noise_std': res.noise_std, 'warnings': res.fit_warnings,
        'numba_threads': numba.get_num_threads(),
        'load_average_1min': os.getloadavg()[0],
    }
