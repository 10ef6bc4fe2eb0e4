"""Run an offline trial (plant, manoeuvre, sensors; no ROS) and write its CSVs and plot.

    lancelet trial --vehicle FILE --maneuver NAME [--duration S] [--seed N]
                   [--inject SPEC]... [--rate HZ] --out DIR
"""
import time

from lancelet_ros.control.maneuvers import BUILTIN
from lancelet_ros.gap.effects import KINDS


def add_arguments(parser):
    parser.add_argument('--vehicle', required=True, metavar='FILE',
                        help='vehicle file, or a bare name in config/vehicles/')
    parser.add_argument('--maneuver', required=True, metavar='NAME',
                        help=f'built-in ({", ".join(BUILTIN)}) or a manoeuvre YAML file')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='seconds (default: the manoeuvre\'s own)')
    parser.add_argument('--seed', type=int, default=0, help='sensor noise seed (default 0)')
    parser.add_argument('--inject', action='append', default=[], metavar='SPEC',
                        help='change the truth only, EFFECT[:TARGET]=V[,V..]; effects: '
                             + ', '.join(KINDS))
    parser.add_argument('--rate', type=float, default=50.0, metavar='HZ',
                        help='rows per second in trial.csv and truth.csv (default 50)')
    parser.add_argument('--no-plot', action='store_true', help='skip trial.png')
    parser.add_argument('--out', required=True, metavar='DIR', help='output folder')


def run(args) -> int:
    from lancelet_ros.trials.runner import run_trial, write_trial
    t0 = time.perf_counter()
    result = run_trial(args.vehicle, args.maneuver, duration=args.duration, seed=args.seed,
                       inject=args.inject, rate=args.rate)
    t1 = time.perf_counter()
    paths = write_trial(result, args.out, plot=not args.no_plot)
    t2 = time.perf_counter()
    for key in ('trial', 'truth', 'png', 'json'):
        if key in paths:
            print(f'{key:>6}: {paths[key]}')
    print(result.summary())
    print(f'  simulated in {t1 - t0:.2f} s, files written in {t2 - t1:.2f} s')
    return 0
