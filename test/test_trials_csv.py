"""Trial and truth CSV files: what is written reads back, and a broken file gets an error that
names the column, the row, or the cut-off line."""
import numpy as np
import pytest

from lancelet_ros.trials.trial_csv import (
    MEASURED_CHANNELS,
    TrialFileError,
    read_csv,
    read_trial_csv,
    read_truth_csv,
    trial_columns,
    truth_columns,
    write_csv,
)


def _write(path, text):
    with open(path, 'w') as f:
        f.write(text)


def _trial(n=50, actuators=('jet1', 'jet2')):
    t = np.arange(n) * 0.02
    cols = {'t': t}
    for a in actuators:
        cols['cmd_' + a] = np.full(n, 0.25)
    rng = np.random.default_rng(0)
    for c in MEASURED_CHANNELS:
        cols[c] = rng.standard_normal(n)
    return cols


def test_columns_follow_design_section_6():
    assert trial_columns(['jet1', 'jet2'])[:3] == ['t', 'cmd_jet1', 'cmd_jet2']
    assert trial_columns(['a'])[2:] == list(MEASURED_CHANNELS)
    assert truth_columns(['jet1']) == (['t', 'x', 'y', 'z', 'depth', 'qw', 'qx', 'qy', 'qz', 'roll', 'pitch', 'yaw', 'u', 'v', 'w', 'p', 'q', 'r'] + ['thrust_jet1'])


def test_write_then_read_round_trip(tmp_path):
    cols = _trial()
    path = write_csv(str(tmp_path / 'trial.csv'), cols, trial_columns(['jet1', 'jet2']))
    log = read_trial_csv(path)
    assert log.names == trial_columns(['jet1', 'jet2'])
    assert log.actuators == ['jet1', 'jet2']
    assert log.commands.shape == (50, 2)
    for c in cols:
        # 10 significant digits in the file
        np.testing.assert_allclose(log[c], cols[c], rtol=1e-9, atol=1e-12)
    assert not log.warnings


def test_missing_column_is_named(tmp_path):
    cols = _trial()
    del cols['pitch']
    path = write_csv(str(tmp_path / 'trial.csv'), cols)
    with pytest.raises(TrialFileError, match='missing column.*pitch'):
        read_trial_csv(path)
    with pytest.raises(TrialFileError, match='missing column.*qw'):
        read_truth_csv(path)


def test_no_command_column(tmp_path):
    cols = _trial(actuators=())
    path = write_csv(str(tmp_path / 'trial.csv'), cols)
    with pytest.raises(TrialFileError, match='cmd_'):
        read_trial_csv(path)


def test_truncated_last_line_is_dropped_with_a_warning(tmp_path):
    path = write_csv(str(tmp_path / 'trial.csv'), _trial())
    with open(path) as f:
        text = f.read()
    cut = text[:len(text) - 1 - len(text.splitlines()[-1]) // 2]   # half the last line, no \n
    _write(path, cut)
    with pytest.warns(UserWarning, match='truncated'):
        log = read_trial_csv(path)
    assert len(log) == 49 and log.warnings
    assert log.t[-1] == pytest.approx(48 * 0.02)


def test_short_last_line_with_newline_is_also_truncation(tmp_path):
    path = str(tmp_path / 'x.csv')
    _write(path, 't,cmd_a,depth\n0,0,1\n0.02,0,1.1\n0.04,0\n')
    with pytest.warns(UserWarning, match='line 4'):
        log = read_csv(path, required=('t', 'depth'))
    assert len(log) == 2


def test_non_numeric_value_names_row_and_column(tmp_path):
    path = str(tmp_path / 'x.csv')
    _write(path, 't,cmd_a,depth\n0,0,1\n0.02,0,oops\n0.04,0,1\n')
    with pytest.raises(TrialFileError, match=r'line 3, column `depth`.*oops'):
        read_csv(path)


def test_short_row_in_the_middle_is_an_error(tmp_path):
    path = str(tmp_path / 'x.csv')
    _write(path, 't,cmd_a,depth\n0,0,1\n0.02,0\n0.04,0,1\n')
    with pytest.raises(TrialFileError, match='line 3 has 2 values'):
        read_csv(path)


def test_time_must_increase(tmp_path):
    path = str(tmp_path / 'x.csv')
    _write(path, 't,cmd_a,depth\n0,0,1\n0.02,0,1\n0.02,0,1\n')
    with pytest.raises(TrialFileError, match='line 4.*must increase'):
        read_csv(path)


def test_empty_and_missing_files(tmp_path):
    path = str(tmp_path / 'x.csv')
    _write(path, '')
    with pytest.raises(TrialFileError, match='empty'):
        read_csv(path)
    with pytest.raises(FileNotFoundError, match='nope.csv'):
        read_csv(str(tmp_path / 'nope.csv'))
