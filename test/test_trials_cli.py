"""`lancelet trial`: the command users and scripts call (names, flags, files, errors)."""
import json
import os

from lancelet_ros.cli.main import main
from lancelet_ros.trials.trial_csv import read_trial_csv, read_truth_csv


def test_trial_command_writes_the_files(tmp_path, capsys):
    out = str(tmp_path / 'trial')
    rc = main(['trial', '--vehicle', 'lancelet_4jet', '--maneuver', 'surge', '--duration', '3',
               '--seed', '1', '--inject', 'buoyancy_offset=-0.1',
               '--inject', 'sensor_bias:depth=0.02', '--out', out])
    assert rc == 0
    text = capsys.readouterr().out
    for name in ('trial.csv', 'truth.csv', 'trial.png', 'trial.json'):
        assert os.path.getsize(os.path.join(out, name)) > 0
        assert os.path.join(out, name) in text
    assert 'final depth' in text and 'max |pitch|' in text
    with open(os.path.join(out, 'trial.json')) as f:
        meta = json.load(f)
    assert meta['injections'] == ['buoyancy_offset=-0.1', 'sensor_bias:depth=0.02']
    assert meta['seed'] == 1 and meta['rate_hz'] == 50.0 and meta['vehicle'] == 'lancelet_4jet'
    assert read_trial_csv(os.path.join(out, 'trial.csv')).t[-1] == 3.0
    read_truth_csv(os.path.join(out, 'truth.csv'))


def test_rate_flag_sets_the_rows(tmp_path):
    out = str(tmp_path / 't')
    assert main(['trial', '--vehicle', 'lancelet_4jet', '--maneuver', 'turn_in_place',
                 '--duration', '1', '--rate', '10', '--no-plot', '--out', out]) == 0
    log = read_trial_csv(os.path.join(out, 'trial.csv'))
    assert len(log) == 11 and abs(log.t[1] - 0.1) < 1e-12


def test_user_errors_exit_2_with_the_reason(tmp_path, capsys):
    base = ['trial', '--vehicle', 'lancelet_4jet', '--out', str(tmp_path / 'x')]
    cases = [
        (['--maneuver', 'surge', '--inject', 'thrust_loss:jet7=0.2'], 'jet7'),
        (['--maneuver', 'surge', '--inject', 'sensor_bias:altitude=1'], 'altitude'),
        (['--maneuver', 'surge', '--inject', 'drag_scale=nan'], 'finite'),
        (['--maneuver', 'loop_the_loop'], 'loop_the_loop'),
        (['--maneuver', 'surge', '--rate', '33'], '--rate'),
    ]
    for extra, word in cases:
        assert main(base + extra) == 2
        err = capsys.readouterr().err
        assert word in err, (extra, err)
    assert main(['trial', '--vehicle', 'no_such_boat', '--maneuver', 'surge',
                 '--out', str(tmp_path / 'y')]) == 2
    assert 'no_such_boat' in capsys.readouterr().err
