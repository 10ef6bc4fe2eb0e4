"""Identify vehicle-file parameters from trial logs, or thruster curves from a bench test.

    lancelet identify --vehicle FILE --trial T [--trial T2 ...] [--validate V ...] [--map MAP]
                      [--params NAME,...] [--prior empirical] [--method output-error|least-squares]
                      [--jobs N] [--segment S] --out DIR
    lancelet identify thruster --bench CSV --vehicle FILE [--thruster NAME] --out DIR

Parameters are dotted paths into the vehicle file (`hydrodynamics.scales.drag`,
`mass.buoyancy_offset`, `thrusters.units.jet2.gain`, `coefficients.Z_ww`, ...); without
--params, the file's own top-level `identify:` list. Trials and validation trials are files or
folders (trial CSV, `lancelet sim` MCAP, any CSV through --map). Writes DIR/result.json,
DIR/vehicle.yaml (the input file with the estimates written in, comments kept) and the fit
plots; progress per iteration on stderr.
"""
from __future__ import annotations

import os
import sys
import time

# s: ident.replay.DEFAULT_SEGMENT, repeated here because importing that module compiles the
# numba kernels, and building the `lancelet` parser must not (test_cli_imports checks the two)
DEFAULT_SEGMENT = 2.0


def add_arguments(parser):
    parser.add_argument('what', nargs='?', choices=('thruster',),
                        help='`thruster`: fit thruster curves from a bench CSV (--bench)')
    parser.add_argument('--vehicle', required=True, metavar='FILE',
                        help='vehicle file, or a bare name in config/vehicles/')
    parser.add_argument('--trial', action='append', default=[], metavar='T',
                        help='training trial file or folder (repeat for more)')
    parser.add_argument('--validate', action='append', default=[], metavar='V',
                        help='validation trial file or folder: not fitted, its fit reported')
    parser.add_argument('--map', metavar='MAP',
                        help='column map for CSVs in another layout (config/trials/ name or '
                             'YAML path)')
    parser.add_argument('--params', action='append', metavar='NAME,...',
                        help='parameter paths to identify (default: the file\'s identify: '
                             'list)')
    parser.add_argument('--prior', choices=('none', 'empirical'), default='none',
                        help='empirical: the geometry estimate of the hull terms as a prior '
                             '(added mass 10%%, damping 30%% relative standard deviation)')
    parser.add_argument('--method', choices=('output-error', 'least-squares'),
                        default='output-error',
                        help='output-error (maximum likelihood, thesis 4.1; default) or '
                             'least-squares (vertical-plane Z/M derivatives, 4.4)')
    parser.add_argument('--jobs', type=int, metavar='N',
                        help='threads of the batch kernel (default: all cores)')
    parser.add_argument('--segment', type=float, default=DEFAULT_SEGMENT, metavar='S',
                        help=f'multiple-shooting segment length, s (default {DEFAULT_SEGMENT})')
    parser.add_argument('--channels', metavar='A,B',
                        help='channels to fit (default: depth, rates, speed, accelerations; '
                             'roll/pitch/yaw only when the log has no gyro rates)')
    parser.add_argument('--depth-at', choices=('cb', 'port'), default='cb',
                        help='the depth channel is of the CB (a trial CSV; default) or of the '
                             'static port itself')
    parser.add_argument('--max-iterations', type=int, default=30, metavar='N')
    parser.add_argument('--bench', metavar='CSV', help='bench test CSV (identify thruster)')
    parser.add_argument('--thruster', metavar='NAME',
                        help='unit of a bench CSV without a thruster column')
    parser.add_argument('--no-plot', action='store_true', help='skip the fit plots')
    parser.add_argument('--out', required=True, metavar='DIR', help='output folder')


def _progress(h: dict) -> None:
    stage = f' ({h["stage"]})' if h.get('stage') else ''
    print(f'iteration {h["iteration"]}{stage}: cost {h["cost"]:.6g}, step {h["step"]:.3g} '
          f'standard errors, lambda {h["lambda"]:.1e}', file=sys.stderr, flush=True)


def run(args) -> int:
    from lancelet_ros.cli.main import CommandError
    from lancelet_ros.model.params import VehicleFileError
    from lancelet_ros.paths import read_yaml, vehicle_path
    if args.jobs is not None:
        import numba
        if args.jobs < 1:
            raise CommandError(f'--jobs must be >= 1, got {args.jobs}')
        numba.set_num_threads(min(args.jobs, numba.config.NUMBA_NUM_THREADS))
    path = vehicle_path(args.vehicle)
    doc = read_yaml(path, 'vehicle file', VehicleFileError)
    if not isinstance(doc, dict):
        raise CommandError(f'{path}: a vehicle file is a YAML mapping')
    if args.what == 'thruster':
        return _run_thruster(args, doc, path)
    if args.bench:
        raise CommandError('--bench is for `lancelet identify thruster`')
    if not args.trial:
        raise CommandError('give at least one --trial')
    from lancelet_ros.ident.trials import read_trials, without_outliers
    train = without_outliers(read_trials(args.trial, args.map))
    held = without_outliers(read_trials(args.validate, args.map)) if args.validate else []
    if args.method == 'least-squares':
        return _run_least_squares(args, doc, path, train, held)
    return _run_output_error(args, doc, path, train, held)


def _names(args, doc, path) -> list[str]:
    from lancelet_ros.cli.main import CommandError
    from lancelet_ros.ident.parameters import default_parameters, split_names
    names = split_names(args.params) or default_parameters(doc, path)
    if not names:
        raise CommandError(f'no parameters: give --params, or an `identify:` list in {path}')
    return names


def _run_output_error(args, doc, path, train, held) -> int:
    from lancelet_ros.ident.output_error import identify
    from lancelet_ros.ident.parameters import split_names
    from lancelet_ros.ident.prior import empirical_prior
    from lancelet_ros.ident.report import summary, write_outputs
    names = _names(args, doc, path)
    prior = empirical_prior(doc, names, path) if args.prior == 'empirical' else None
    if args.prior == 'empirical':
        if not prior:
            print('note: --prior empirical: none of the parameters is a hull term with a '
                  'geometry estimate', file=sys.stderr)
        for n, (m, s) in (prior or {}).items():
            print(f'prior: {n} = {m:.5g} +- {s:.3g} (geometry)', file=sys.stderr)
    channels = split_names(args.channels) or None
    result = identify(doc, train, names, source=path, validate=held, prior=prior,
                      segment_length=args.segment, channels=channels,
                      depth_at=args.depth_at, max_iterations=args.max_iterations,
                      progress=_progress)
    files = write_outputs(result, path, args.out, [t.source for t in train],
                          plot=not args.no_plot)
    print(summary(result))
    for w in result.warnings:
        print(f'warning: {w}')
    for key, p in files.items():
        print(f'{key:>10s}: {p}')
    return 0


def _run_least_squares(args, doc, path, train, held) -> int:
    import numpy as np

    from lancelet_ros.cli.main import CommandError
    from lancelet_ros.ident.least_squares import identified_document, regress_vertical_plane
    from lancelet_ros.ident.output_error import IdentResult, fit_report
    from lancelet_ros.ident.parameters import split_names
    from lancelet_ros.ident.report import summary, write_outputs
    terms = None
    if args.params:
        names = split_names(args.params)
        bad = [n for n in names if not n.startswith('coefficients.')]
        if bad:
            raise CommandError(f'--method least-squares regresses `coefficients.<term>` '
                               f'parameters, not {", ".join(bad)}')
        terms = [n.split('.', 1)[1] for n in names]
    t0 = time.perf_counter()
    regs = regress_vertical_plane(doc, train, path, terms=terms)
    out_doc, values = identified_document(doc, regs, path)
    names = list(values)
    nominal = np.concatenate([r.current for r in regs])
    estimate = np.concatenate([r.estimate for r in regs])
    stderr = np.concatenate([r.stderr for r in regs])
    corr = np.zeros((len(names), len(names)))
    k = 0
    for r in regs:
        n = len(r.names)
        corr[k:k + n, k:k + n] = r.correlation
        k += n
    warn = [f'{r.equation}: {", ".join(r.dropped)} not excited by the trials (left out)'
            for r in regs if r.dropped]
    for r in regs:
        for i in range(len(r.names)):
            for j in range(i + 1, len(r.names)):
                if abs(r.correlation[i, j]) > 0.95:
                    warn.append(f'`coefficients.{r.names[i]}` and `coefficients.{r.names[j]}` '
                                f'are correlated (rho = {r.correlation[i, j]:+.3f})')
    fit, validation, traces, vtraces = fit_report(doc, out_doc, path, names, nominal,
                                                  estimate, train, held, args.segment,
                                                  args.depth_at)
    result = IdentResult(names=names, nominal=nominal, estimate=estimate, stderr=stderr,
                         correlation=corr, fit=fit, validation=validation, warnings=warn,
                         converged=True, iterations=1, doc=out_doc, method='least-squares',
                         seconds=time.perf_counter() - t0,
                         traces=traces, validation_traces=vtraces,
                         trial_names=[t.source for t in train],
                         validation_names=[t.source for t in held])
    files = write_outputs(result, path, args.out, [t.source for t in train],
                          plot=not args.no_plot)
    print(summary(result))
    for r in regs:
        print(f'{r.equation}: NRMS of the regressed force {r.nrms:.3g} over {r.n_samples} '
              'samples')
    for w in warn:
        print(f'warning: {w}')
    for key, p in files.items():
        print(f'{key:>10s}: {p}')
    return 0


def _run_thruster(args, doc, path) -> int:
    from lancelet_ros.cli.main import CommandError
    from lancelet_ros.ident.thruster_bench import bench_document, fit_bench, read_bench_csv
    from lancelet_ros.ident.vehicle_file import write_vehicle_file
    from lancelet_ros.model.params import vehicle_from_dict
    if not args.bench:
        raise CommandError('`lancelet identify thruster` needs --bench CSV')
    if args.trial or args.validate:
        raise CommandError('`lancelet identify thruster` takes --bench, not --trial')
    params = vehicle_from_dict(doc, path)
    fits = fit_bench(read_bench_csv(args.bench), params, args.bench, args.thruster)
    out_doc, values = bench_document(doc, fits, path)
    os.makedirs(args.out, exist_ok=True)
    header = ['thruster curves fitted by `lancelet identify thruster` from '
              + os.path.basename(args.bench)]
    for f in fits:
        for side in ('forward', 'reverse'):
            s = getattr(f, side)
            if s is not None:
                header.append(f'  {f.name} {side}: dead zone {s.dead_zone:.3f}, max '
                              f'{s.curve[-1, 1]:.4g} N, rms {s.rms:.3g} N over {s.n} readings')
        if f.asymmetry is not None:
            header.append(f'  {f.name} reverse/forward thrust {f.asymmetry:.3f}')
    header.append('')
    vpath = write_vehicle_file(path, out_doc, values, os.path.join(args.out, 'vehicle.yaml'),
                               header)
    for line in header[:-1]:
        print(line.strip())
    for f in fits:
        for n in f.notes:
            print(f'note: {n}')
        if f.position is not None:
            print(f'  {f.name}: position {f.position.round(4).tolist()} m, reaction torque '
                  f'{f.reaction_torque:.4g} N m/N (moment rms {f.moment_rms:.3g} N m)')
    print(f'   vehicle: {vpath}')
    return 0
