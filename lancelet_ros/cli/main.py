"""The `lancelet` command: one subcommand a module in this folder."""
import argparse
import importlib
import os
import sys

from lancelet_ros.errors import CommandError, InputError

__all__ = ['CommandError', 'build_parser', 'main']

# subcommand -> module in lancelet_ros.cli; each module has add_arguments(parser) and run(args)
SUBCOMMANDS = {
    'model': 'model',
    'trial': 'trial',
    'bench': 'bench',
    'sim': 'sim',
    'launch': 'launch',
    'identify': 'identify',
    'gap': 'gap',
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='lancelet', description='Lancelet micro AUV: model, trials, stack, sim-to-real gap.')
    sub = parser.add_subparsers(dest='command', required=True)
    for name, module in SUBCOMMANDS.items():
        mod = importlib.import_module(f'lancelet_ros.cli.{module}')
        p = sub.add_parser(name, help=mod.__doc__.strip().splitlines()[0] if mod.__doc__ else '')
        mod.add_arguments(p)
        p.set_defaults(run=mod.run)
    return parser


def main(argv=None) -> int:
    # DDS discovery stays on this machine unless the user says otherwise (DESIGN.md 5).
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    args = build_parser().parse_args(argv)
    try:
        return args.run(args) or 0
    except (InputError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        # the project's own errors (CommandError among them) and a path that cannot be read
        # or written name what is wrong: one line. Anything else is a bug: its traceback.
        print(f'lancelet {args.command}: error: {e}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
