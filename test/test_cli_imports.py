"""The `lancelet` parser is cheap to build: the subcommands import their heavy dependencies
when they run, so `lancelet model compose` of one configuration takes well under 1 s."""
import subprocess
import sys

HEAVY = ('numba', 'scipy', 'matplotlib', 'rclpy', 'cantools', 'mcap', 'dask', 'can')


def test_building_the_parser_imports_no_heavy_dependency():
    # a fresh interpreter: this one has them all loaded by other tests
    code = ('import sys\n'
            'from lancelet_ros.cli.main import build_parser\n'
            'build_parser().parse_args(["model", "compose", "--sections", "A1,M1,B1",\n'
            '                           "--out", "x.yaml"])\n'
            f'print(",".join(m for m in {HEAVY!r} if m in sys.modules))\n')
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       check=True, timeout=120)
    assert p.stdout.strip() == ''


def test_a_benchmark_adds_its_arguments_when_it_is_parsed():
    from lancelet_ros.bench import compose

    from lancelet_ros.cli.main import build_parser
    args = build_parser().parse_args(['bench', 'compose', '--no-report', '--json', 'o.json'])
    assert args.bench_run is compose.run
    assert args.no_report and args.json == 'o.json' and args.sections == 'A2,M1,B2'


def test_the_identify_segment_default_is_that_of_the_replay():
    from lancelet_ros.cli import identify
    from lancelet_ros.ident.replay import DEFAULT_SEGMENT
    assert identify.DEFAULT_SEGMENT == DEFAULT_SEGMENT
