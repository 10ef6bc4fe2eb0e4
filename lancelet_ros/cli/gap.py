"""Sim-to-real gap: where the model departs from trial logs, which effect explains it.

    lancelet gap diagnose --vehicle FILE --trial T [--trial T2 ...] [--group]
                          [--reference R ...] [--map MAP] [--jobs N] [--scheduler ADDRESS]
                          --out DIR [--json FILE]
    lancelet gap bench --cases N --seed S [--jobs N] [--json OUT]

`diagnose` writes DIR/report.md, DIR/report.html and DIR/diagnosis.json (and FILE with
--json), prints a line per trial and a summary, and exits 0 when every trial was diagnosed,
1 when some could not be (their error entries say why), 2 on bad arguments.
"""
from __future__ import annotations

import json
import os
import sys
import time


def add_arguments(parser):
    sub = parser.add_subparsers(dest='gap_command', required=True)
    d = sub.add_parser('diagnose', help='diagnose trial logs against the nominal model')
    d.add_argument('--vehicle', required=True, metavar='FILE',
                   help='nominal vehicle file, or a bare name in config/vehicles/')
    d.add_argument('--trial', required=True, action='append', metavar='T',
                   help='trial file (trial CSV, other CSV through --map, lancelet sim MCAP) or '
                        'folder of them (with subfolders); repeatable')
    d.add_argument('--group', action='store_true',
                   help='all trials are one condition: diagnose them together')
    d.add_argument('--reference', action='append', default=[], metavar='R',
                   help='calibrate the nominal model on these trials first (file or folder, '
                        'repeatable; cached, see --no-cache)')
    d.add_argument('--map', metavar='MAP',
                   help='column map for CSVs in another layout: YAML file or a name in '
                        'config/trials/ (e.g. haizhe)')
    d.add_argument('--jobs', type=int, default=1, metavar='N',
                   help='worker processes (default 1: this process)')
    d.add_argument('--scheduler', metavar='ADDRESS',
                   help='run the diagnoses on a Dask cluster (tcp://host:8786); its workers '
                        'need lancelet_ros and the files at the same paths')
    d.add_argument('--no-cache', action='store_true',
                   help='calibrate again even when the cache has this calibration (and '
                        'cache the new one)')
    d.add_argument('--out', required=True, metavar='DIR', help='report folder')
    d.add_argument('--json', metavar='FILE', help='also write the diagnosis JSON here')
    d.set_defaults(gap_run=run_diagnose)

    b = sub.add_parser('bench', help='score the diagnosis on cases with a hidden effect')
    b.add_argument('--cases', type=int, required=True, metavar='N', help='cases to draw')
    b.add_argument('--seed', type=int, default=0, metavar='S', help='draw seed (default 0)')
    b.add_argument('--jobs', type=int, default=1, metavar='N',
                   help='worker processes for the diagnoses (default 1)')
    b.add_argument('--json', metavar='OUT', help='also write the scores here')
    b.set_defaults(gap_run=run_bench)


def run(args) -> int:
    return args.gap_run(args)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _check(args):
    """The resolved vehicle path and column map path; CommandError for a bad value."""
    from lancelet_ros.cli.main import CommandError
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.paths import vehicle_path
    if args.jobs < 1:
        raise CommandError(f'--jobs must be >= 1, got {args.jobs}')
    vehicle = vehicle_path(args.vehicle)
    load_vehicle(vehicle)                   # a bad vehicle file fails here, not per trial
    column_map = None
    if args.map:
        from lancelet_ros.trials.column_map import load_column_map
        column_map = load_column_map(args.map).source
    return vehicle, column_map


def _calibrate(args, vehicle: str, column_map: str | None) -> tuple[dict, dict]:
    """(calibrated vehicle doc, the JSON's calibration record)."""
    from lancelet_ros.gap import batch, cache
    references = batch.trial_files(args.reference, what='reference')
    t0 = time.perf_counter()
    path = cache.cache_file(vehicle, references, column_map)
    if args.no_cache or not os.path.exists(path):
        _stderr(f'gap diagnose: calibrating on {len(references)} reference trial(s)')
    doc, info, hit = cache.calibrate_cached(vehicle, references, column_map, args.jobs,
                                            refresh=args.no_cache)
    _stderr(f'gap diagnose: calibration {"from the cache" if hit else "cached in"} {path}')
    record = {'references': references, 'cached': hit is not None, 'cache_file': path,
              'seconds': time.perf_counter() - t0, 'info': info}
    return doc, record


def run_diagnose(args) -> int:
    from lancelet_ros.gap import batch, report
    vehicle, column_map = _check(args)
    trials = batch.trial_files(args.trial)       # a path that is not there: exit 2
    from lancelet_ros.gap.diagnose import DiagnoseOptions
    t0 = time.perf_counter()
    calibration, record = (None, None)
    if args.reference:
        calibration, record = _calibrate(args, vehicle, column_map)
    if record is not None:
        from lancelet_ros.gap.calibrate import options_from
        options = options_from(record['info'], column_map=column_map, group=args.group,
                               calibration=calibration)
    else:
        options = DiagnoseOptions(column_map=column_map, group=args.group)
    units = batch.units_of(trials, args.group)
    _stderr(f'gap diagnose: {len(units)} unit(s) of {len(trials)} trial file(s), '
            + (f'on the Dask cluster at {args.scheduler}' if args.scheduler
               else f'{args.jobs} process(es)'))
    entries = batch.run(units, vehicle, options, jobs=args.jobs, scheduler=args.scheduler,
                        progress=_stderr)
    doc = batch.plain(batch.document(vehicle, record, entries, time.perf_counter() - t0))
    os.makedirs(args.out, exist_ok=True)
    text = json.dumps(doc, indent=1, allow_nan=False) + '\n'
    json_paths = [os.path.join(args.out, 'diagnosis.json')] + ([args.json] if args.json else [])
    for path in json_paths:
        with open(path, 'w') as f:
            f.write(text)
    files = report.write_report(doc, args.out, jobs=args.jobs if not args.scheduler else 1)

    for entry in entries:
        print(f'{report.trial_label(entry)}: {report.verdict_text(entry)}')
    summary = doc['summary']
    counts = ', '.join(f'{k} {n}' for k, n in summary['verdicts'].items()) or 'no verdict'
    print(f'{len(entries)} diagnosed in {summary["seconds"]:.1f} s: {counts}'
          + (f'; {summary["errors"]} error(s)' if summary['errors'] else ''))
    print(f'report: {files["html"]}, {files["md"]}; JSON: {", ".join(json_paths)}')
    if summary['errors']:
        _stderr(f'lancelet gap: {summary["errors"]} of {len(entries)} could not be diagnosed '
                '(their error entries in the report and the JSON say why)')
        return 1
    return 0


def run_bench(args) -> int:
    from lancelet_ros.cli.main import CommandError
    from lancelet_ros.gap.withheld import run_bench as bench
    if args.cases < 1:
        raise CommandError(f'--cases must be >= 1, got {args.cases}')
    if args.jobs < 1:
        raise CommandError(f'--jobs must be >= 1, got {args.jobs}')
    result = bench(args.cases, args.seed, args.jobs, _stderr)
    text = json.dumps(result, indent=1, default=float)
    if args.json:
        with open(args.json, 'w') as f:
            f.write(text + '\n')
    keys = ('cases', 'top1', 'false_alarm_rate', 'median_shrink_right',
            'median_magnitude_error_right', 'errors', 'seconds_per_case')
    print(json.dumps({k: result[k] for k in keys if k in result}, indent=1))
    return 0
