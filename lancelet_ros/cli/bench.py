"""Benchmarks: timings and accuracy figures as JSON (the code lives in bench/)."""
import importlib
import json
import sys

# benchmark name -> module in lancelet_ros.bench (the repository's bench/ folder);
# each module has add_arguments(parser) and run(args) -> dict
BENCHMARKS = {
    'plant': 'plant',
    'estimator': 'estimator',
    'stack': 'stack',
    'control': 'control',
    'identify': 'identify',
    'gap': 'gap',
    'compose': 'compose',
}


def add_arguments(parser):
    sub = parser.add_subparsers(dest='benchmark', required=True)
    for name, module in BENCHMARKS.items():
        mod = importlib.import_module(f'lancelet_ros.bench.{module}')
        doc = (mod.__doc__ or '').strip()
        p = sub.add_parser(name, help=doc.splitlines()[0] if doc else None)
        p.add_argument('--json', metavar='OUT', help='also write the figures to this file')
        mod.add_arguments(p)
        p.set_defaults(bench_run=mod.run)


def run(args):
    result = args.bench_run(args)
    text = json.dumps(result, indent=2, sort_keys=True)
    print(text)
    if args.json:
        with open(args.json, 'w') as f:
            f.write(text + '\n')
    sys.stdout.flush()
    return 0
