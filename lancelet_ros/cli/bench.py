"""Benchmarks: timings and accuracy figures as JSON (the code lives in bench/)."""
import argparse
import ast
import importlib
import importlib.util
import json
import sys
import tokenize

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
    'haizhe-spread': 'haizhe_spread',
}


class _BenchmarkParser(argparse.ArgumentParser):
    """A benchmark's parser that imports its module (numba, scipy, rclpy at the top of some)
    and adds its arguments only when it parses or shows its help, so that building the
    `lancelet` parser imports none of them."""

    def __init__(self, *args, module: str | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._module = module

    def _load(self) -> None:
        if self._module is None:
            return
        mod = importlib.import_module(self._module)
        self._module = None
        self.add_argument('--json', metavar='OUT', help='also write the figures to this file')
        mod.add_arguments(self)
        self.set_defaults(bench_run=mod.run)

    def parse_known_args(self, args=None, namespace=None):
        self._load()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self._load()
        return super().format_usage()

    def format_help(self) -> str:
        self._load()
        return super().format_help()


def _docstring(name: str) -> str:
    """The module's docstring read from its source, without importing it (its first token)."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ModuleNotFoundError(f'No module named {name!r}', name=name)
    with tokenize.open(spec.origin) as f:
        for tok in tokenize.generate_tokens(f.readline):
            if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE):
                continue
            return ast.literal_eval(tok.string) if tok.type == tokenize.STRING else ''
    return ''


def add_arguments(parser):
    sub = parser.add_subparsers(dest='benchmark', required=True,
                                parser_class=_BenchmarkParser)
    for name, module in BENCHMARKS.items():
        full = f'lancelet_ros.bench.{module}'
        doc = _docstring(full).strip()
        sub.add_parser(name, help=doc.splitlines()[0] if doc else None, module=full)


def run(args):
    result = args.bench_run(args)
    text = json.dumps(result, indent=2, sort_keys=True)
    print(text)
    if args.json:
        with open(args.json, 'w') as f:
            f.write(text + '\n')
    sys.stdout.flush()
    return 0
