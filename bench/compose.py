"""Modular composition speed: one configuration, and the whole `--report` verification.

`lancelet bench compose [--sections A2,M1,B2] [--repeats N] [--no-report] [--json OUT]`

1. `compose_cold_seconds`: the first `modular.compose.compose` of the sections in a fresh
   process (its imports excluded, the section files read); `compose_seconds`: the best of
   `--repeats` more (the library read again each time), geometry only; the same with the
   report's reference file (`compose_reference_seconds`, cold included in the first).
   `cli_seconds`: `lancelet model compose --sections ... --out` as a user runs it, in a
   subprocess: wall time of the whole command (Python start and the `lancelet` parser's imports
   included), the best of `--repeats` runs (each in `cli_runs_seconds`); `cli_cpu_seconds`: its
   user + sys CPU time, which other work on the machine does not inflate. Target: under 1 s.
2. `report_seconds`: `lancelet model compose --report` in this process: four configurations,
   their synthetic trials (plant, sensors, attitude filter), five identifications, the open-
   loop replays and the figures. Target: under 300 s on two cores. Its summary: the largest
   relative error of the predicted and of the geometry-only coefficients against the
   identified ones, per configuration.
Wall-clock figures: other work on the machine slows them (`load_average_1min`).
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time


def add_arguments(parser) -> None:
    parser.add_argument('--sections', default='A2,M1,B2', help='configuration to compose')
    parser.add_argument('--repeats', type=int, default=5, help='warm composes timed')
    parser.add_argument('--no-report', action='store_true', help='skip the --report run')


def _fresh_compose(sections: str, reference: str | None) -> dict:
    """compose() timed in a new interpreter (imports timed apart)."""
    code = ('import time, json, sys\n'
            't0 = time.perf_counter()\n'
            'from lancelet_ros.modular.compose import compose\n'
            't1 = time.perf_counter()\n'
            f'compose({sections!r}, reference={reference!r})\n'
            't2 = time.perf_counter()\n'
            'print(json.dumps({"import": t1 - t0, "compose": t2 - t1}))\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       check=True)
    import json
    return json.loads(r.stdout.strip().splitlines()[-1])


def _command(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + sys) seconds of one run of a command in a subprocess."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run(args) -> dict:
    from lancelet_ros.cli.compose_report import relative_errors, run_report
    from lancelet_ros.modular.compose import compose
    out = {'sections': args.sections}
    cold = _fresh_compose(args.sections, None)
    out['compose_cold_seconds'] = cold['compose']
    out['compose_import_seconds'] = cold['import']
    compose(args.sections)
    best = float('inf')
    for _ in range(max(1, args.repeats)):
        t0 = time.perf_counter()
        compose(args.sections)
        best = min(best, time.perf_counter() - t0)
    out['compose_seconds'] = best
    lancelet = os.path.join(os.path.dirname(sys.executable), 'lancelet')
    with tempfile.TemporaryDirectory() as tmp:
        argv = [lancelet, 'model', 'compose', '--sections', args.sections, '--out',
                os.path.join(tmp, 'v.yaml')]
        runs = [_command(argv) for _ in range(max(1, args.repeats))]
        out['cli_runs_seconds'] = [wall for wall, _cpu in runs]
        out['cli_seconds'], out['cli_cpu_seconds'] = min(runs)
        if not args.no_report:
            t0 = time.perf_counter()
            rep = run_report(os.path.join(tmp, 'report'))
            out['report_seconds'] = time.perf_counter() - t0
            ref = os.path.join(tmp, 'report', 'reference', 'vehicle.yaml')
            out['compose_reference_cold_seconds'] = _fresh_compose(args.sections,
                                                                   ref)['compose']
            best = float('inf')
            for _ in range(max(1, args.repeats)):
                t0 = time.perf_counter()
                compose(args.sections, reference=ref)
                best = min(best, time.perf_counter() - t0)
            out['compose_reference_seconds'] = best
            err = relative_errors(rep)
            out['max_abs_rel_error'] = {
                cfg: {'predicted': max(abs(p) for p, _g in e.values()),
                      'geometry': max(abs(g) for _p, g in e.values())}
                for cfg, e in err.items()}
    import numba
    out['numba_threads'] = numba.get_num_threads()
    out['cpus'] = os.cpu_count()
    out['load_average_1min'] = os.getloadavg()[0]
    return out
