"""The `lancelet` command itself: every subcommand and benchmark has working help, a tiny
benchmark runs through the CLI, the project's own errors are one line with exit status 2, and
anything else (a bug) keeps its traceback; a subcommand whose module is missing is an import
error, not a silently missing command."""
import json
import subprocess
import sys

import pytest

from lancelet_ros.cli import bench as bench_cli
from lancelet_ros.cli import main as cli_main
from lancelet_ros.cli.main import main as lancelet
from lancelet_ros.control.maneuvers import ManeuverError
from lancelet_ros.errors import CommandError, InputError
from lancelet_ros.gap.effects import EffectError
from lancelet_ros.ident.parameters import ParameterError
from lancelet_ros.model.params import VehicleFileError
from lancelet_ros.model.types import SimulationError
from lancelet_ros.sensors.noise import SensorSpecError
from lancelet_ros.trials.trial_csv import TrialFileError


def _help(argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        lancelet(argv)
    assert e.value.code == 0, argv
    return capsys.readouterr().out


def test_bench_help_lists_every_benchmark_with_its_summary(capsys):
    out = _help(['bench', '--help'], capsys)
    for name in bench_cli.BENCHMARKS:
        assert name in out, name
    # the first line of each module's docstring, not a Python list
    assert 'Plant speed' in out and "['" not in out
    for name in bench_cli.BENCHMARKS:
        assert '--json OUT' in _help(['bench', name, '--help'], capsys), name


def test_every_subcommand_has_help(capsys):
    top = _help(['--help'], capsys)
    for name in cli_main.SUBCOMMANDS:
        assert name in top
        assert 'usage: lancelet ' + name in _help([name, '--help'], capsys)


def test_a_tiny_benchmark_runs_through_the_cli(tmp_path, capsys):
    out = tmp_path / 'control.json'
    assert lancelet(['bench', 'control', '--steps', '20', '--json', str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == printed
    assert printed['steps'] == 20 and printed['vehicle'] == 'lancelet_4jet'
    assert printed['allocation']['inside_reach']['us_per_call'] > 0
    assert printed['main_control']['us_per_update_p50'] > 0


def test_a_bad_benchmark_argument_is_a_one_line_user_error(capsys):
    assert lancelet(['bench', 'estimator', '--repeats', '0']) == 2
    err = capsys.readouterr().err
    assert err.strip() == 'lancelet bench: error: --repeats must be >= 1, got 0'


@pytest.mark.parametrize('cls', [InputError, CommandError, VehicleFileError, TrialFileError,
                                 ManeuverError, EffectError, ParameterError, SensorSpecError])
def test_project_errors_are_one_line_with_status_2(monkeypatch, capsys, cls):
    def run(args):
        raise cls('the bad value, named')
    monkeypatch.setattr('lancelet_ros.cli.model.run', run)
    assert issubclass(cls, InputError) and issubclass(cls, ValueError)
    assert lancelet(['model', 'coefficients', '--vehicle', 'lancelet_4jet']) == 2
    assert capsys.readouterr().err == 'lancelet model: error: the bad value, named\n'


def test_a_simulation_error_is_a_user_error_naming_the_state():
    assert issubclass(SimulationError, InputError)
    e = SimulationError('diverging state', 1.5, [0.0, 1.0])
    assert 't = 1.5 s' in str(e) and 'state x' in str(e)


def test_a_missing_file_is_a_user_error(capsys):
    assert lancelet(['model', 'coefficients', '--vehicle', '/nonexistent/v.yaml']) == 2
    assert '/nonexistent/v.yaml' in capsys.readouterr().err


@pytest.mark.parametrize('exc', [ValueError('an internal bug'), KeyError('x'),
                                 ZeroDivisionError('division by zero')])
def test_other_exceptions_keep_their_traceback(monkeypatch, exc):
    def run(args):
        raise exc
    monkeypatch.setattr('lancelet_ros.cli.model.run', run)
    with pytest.raises(type(exc)):
        lancelet(['model', 'coefficients', '--vehicle', 'lancelet_4jet'])


def test_the_command_line_shows_the_traceback_of_a_bug(tmp_path):
    # a plain ValueError from inside the code, through the real entry point: not 'error: ...'
    code = ('import sys, lancelet_ros.cli.model as m\n'
            'def run(args):\n'
            '    raise ValueError("an internal bug")\n'
            'm.run = run\n'
            'from lancelet_ros.cli.main import main\n'
            'sys.exit(main(["model", "coefficients", "--vehicle", "lancelet_4jet"]))\n')
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=False,
                       timeout=120)
    assert p.returncode == 1
    assert 'Traceback' in p.stderr and 'ValueError: an internal bug' in p.stderr


@pytest.mark.parametrize('where, table', [(cli_main, 'SUBCOMMANDS'),
                                          (bench_cli, 'BENCHMARKS')])
def test_a_missing_subcommand_module_is_an_import_error(monkeypatch, where, table):
    monkeypatch.setitem(getattr(where, table), 'nothing', 'no_such_module')
    with pytest.raises(ModuleNotFoundError, match='no_such_module'):
        cli_main.build_parser()
