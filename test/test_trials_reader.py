"""The trial reader: trial CSV, `lancelet sim` MCAP and column-mapped CSV give one vocabulary,
and each bad input gets its own error or report (the file named, nothing dropped or kept
silently)."""
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lancelet_ros.cli.main import main as lancelet
from lancelet_ros.trials.column_map import ColumnMapError, column_map_from_dict, load_column_map
from lancelet_ros.trials.reader import read_trial, read_trials
from lancelet_ros.trials.trial_csv import (
    MEASURED_CHANNELS,
    TrialFileError,
    trial_columns,
    write_csv,
)

HAIZHE = Path(__file__).parent / 'data' / 'haizhe'
DEG = math.pi / 180.0


def _trial(n=200, dt=0.02, seed=0):
    """A synthetic trial CSV's columns: a dive to 1 m (ramp, then hold) with 5 mm of noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    cols = {'t': t, 'cmd_jet1': np.full(n, 0.3), 'cmd_jet2': np.full(n, 0.3)}
    for c in MEASURED_CHANNELS:
        cols[c] = 0.01 * rng.standard_normal(n)
    cols['depth'] = np.minimum(t, 1.0) + 0.005 * rng.standard_normal(n)
    cols['p_static'] = 101325.0 + 1025.0 * 9.81 * cols['depth']
    return cols


def _write_trial(path, cols):
    return write_csv(str(path), cols, trial_columns(['jet1', 'jet2']))


def _write(path, text):
    Path(path).write_text(text)
    return str(path)


# ---- trial CSV ------------------------------------------------------------------------------

def test_trial_csv_reads_with_nothing_to_report(tmp_path):
    cols = _trial()
    log = read_trial(_write_trial(tmp_path / 'trial.csv', cols))
    assert log.names == trial_columns(['jet1', 'jet2']) and log.actuators == ['jet1', 'jet2']
    np.testing.assert_allclose(log['depth'], cols['depth'], rtol=1e-9, atol=1e-12)
    assert log.nan_rows == 0 and log.outliers == {} and log.warnings == []


def test_missing_column_is_named(tmp_path):
    cols = _trial()
    del cols['pitch']
    path = write_csv(str(tmp_path / 'trial.csv'), cols)
    with pytest.raises(TrialFileError, match=r'trial\.csv: missing column.*pitch'):
        read_trial(path)


def test_time_going_back_is_an_error_naming_the_line(tmp_path):
    cols = _trial()
    cols['t'][50] = cols['t'][48]           # line 52 (header is line 1, t[0] on line 2)
    path = _write_trial(tmp_path / 'trial.csv', cols)
    with pytest.raises(TrialFileError, match=r'trial\.csv: line 52: `t` must increase'):
        read_trial(path)


def test_empty_and_header_only_files_are_errors_naming_the_file(tmp_path):
    with pytest.raises(TrialFileError, match=r'empty\.csv: empty file'):
        read_trial(_write(tmp_path / 'empty.csv', ''))
    header = ','.join(trial_columns(['jet1'])) + '\n'
    with pytest.raises(TrialFileError, match=r'header\.csv: no data rows'):
        read_trial(_write(tmp_path / 'header.csv', header))
    with pytest.raises(FileNotFoundError, match='nope.csv'):
        read_trial(str(tmp_path / 'nope.csv'))


def test_truncated_last_line_is_dropped_and_reported(tmp_path):
    path = _write_trial(tmp_path / 'trial.csv', _trial(n=100))
    text = Path(path).read_text()
    _write(path, text[:len(text) - 1 - len(text.splitlines()[-1]) // 2])   # half a line
    with pytest.warns(UserWarning, match='truncated'):
        log = read_trial(path)
    assert len(log) == 99
    assert any('line 101 is truncated' in w and 'trial.csv' in w for w in log.warnings)


def test_a_file_cut_in_its_first_data_line_is_an_error_naming_it(tmp_path):
    header = ','.join(trial_columns(['jet1']))
    path = _write(tmp_path / 'cut.csv', header + '\n0,0.1,0.')       # cut, no newline
    with pytest.warns(UserWarning, match='truncated'), \
            pytest.raises(TrialFileError, match=r'cut\.csv: no data rows'):
        read_trial(path)


def test_nan_rows_are_skipped_and_counted(tmp_path):
    cols = _trial()
    cols['depth'][[10, 11]] = np.nan
    cols['q'][150] = np.nan
    cols['mx'][:] = np.nan                  # a channel this vehicle has no sensor for
    path = _write_trial(tmp_path / 'trial.csv', cols)
    text = Path(path).read_text().splitlines()
    text[31] = ','.join(c if j != 3 else '' for j, c in enumerate(text[31].split(',')))
    _write(path, '\n'.join(text) + '\n')    # an empty cell (row 30, `depth`) is NaN too
    log = read_trial(path)
    assert log.nan_rows == 4 and len(log) == 196
    assert not np.any(np.isnan(log['depth'])) and not np.any(np.isnan(log['q']))
    assert np.all(np.isnan(log['mx']))      # kept, and not a reason to drop every row
    note = next(w for w in log.warnings if 'row(s) with NaN' in w)
    assert 'trial.csv: skipped 4 row(s)' in note and 'line(s) 12, 13, 32, 152' in note
    assert 'depth' in note and 'q' in note
    assert any('mx' in w and 'NaN throughout' in w for w in log.warnings)


def test_injected_spikes_are_reported_with_their_times_and_kept(tmp_path):
    cols = _trial()
    spikes = {65: 0.3, 123: -0.25}          # m, t = 1.30 s and 2.46 s
    for i, h in spikes.items():
        cols['depth'][i] += h
    clean = _trial()['depth']
    log = read_trial(_write_trial(tmp_path / 'trial.csv', cols))
    assert log.outliers == {'depth': [pytest.approx(1.30), pytest.approx(2.46)]}
    note = next(w for w in log.warnings if 'single-sample' in w)
    assert 'trial.csv: 2 single-sample outlier(s) in `depth`' in note and '1.3, 2.46' in note
    # reported, not removed: the spikes are still in the data
    np.testing.assert_allclose(log['depth'][list(spikes)], clean[list(spikes)]
                               + list(spikes.values()), atol=1e-9)
    fixed = log.without_outliers()
    assert fixed.outliers == {} and log.outliers        # a copy; the log itself unchanged
    # interpolated between the neighbours: back within the noise (5 mm) of the clean dive
    assert np.max(np.abs(fixed['depth'] - clean)) < 0.02
    assert np.max(np.abs(log['depth'] - clean)) > 0.2
    assert any('replaced outliers' in w for w in fixed.warnings)


def test_the_dive_itself_is_not_an_outlier(tmp_path):
    # the ramp's corner at 1 m is motion, not a spike
    cols = _trial(n=400, seed=3)
    log = read_trial(_write_trial(tmp_path / 'trial.csv', cols))
    assert log.outliers == {}


# ---- column maps: the Haizhe files ----------------------------------------------------------

def test_haizhe_row_converts_to_si_by_hand():
    log = read_trial(HAIZHE / 'Normal_5.csv', column_map='haizhe')
    # the file's line 186: 9.20,1204,1204,1204,1204,1.37,748,11.99,4.08,2.00,143.06,-0.94,
    #                      1.24,7.22,4.3,3.4,-24.4
    i = int(np.flatnonzero(np.isclose(log.t, 9.2))[0])
    assert log.t[0] == 0.0 and log.t[i] == pytest.approx(9.2, abs=1e-12)
    want = {'cmd_thr1': (1204 - 1100) / (1900 - 1100), 'cmd_thr4': 0.13,
            'depth': 1.37, 'press': 748.0, 'voltage': 11.99,
            'roll': 4.08 * DEG, 'pitch': 2.00 * DEG, 'yaw': 143.06 * DEG,
            'ax': -0.94, 'ay': 1.24, 'az': 7.22,
            'p': 4.3 * DEG, 'q': 3.4 * DEG, 'r': -24.4 * DEG}
    for name, value in want.items():
        assert log[name][i] == pytest.approx(value, rel=1e-12), name
    assert log.actuators == ['thr1', 'thr2', 'thr3', 'thr4']


def test_haizhe_frames_gravity_up_and_depth_down():
    # FLU specific force: +g on z at rest (pwm 1100); depth grows once the thrusters push
    log = read_trial(HAIZHE / 'AddWeight_21.csv', column_map='haizhe')
    rest = log['cmd_thr1'] == 0.0
    assert 8.0 < np.median(log['az'][rest]) < 10.0
    assert log['depth'][-20:].mean() > log['depth'][:3].mean() + 0.3


def test_haizhe_spikes_and_glitches_are_reported():
    logs = read_trials(HAIZHE, column_map='haizhe')
    by_name = {Path(log.source).name: log for log in logs}
    assert list(by_name) == sorted(by_name) and len(logs) == 4
    # Normal_5: depth 1.37 m at 9.20 s between 0.84 and 0.86 (press 748 between 692 and 694)
    assert by_name['Normal_5.csv'].outliers == {'depth': [pytest.approx(9.2)],
                                                'press': [pytest.approx(9.2)]}
    assert by_name['Normal_5.csv']['depth'][184] == 1.37          # still in the data
    assert by_name['Normal_5.csv'].without_outliers()['depth'][184] == pytest.approx(0.85)
    assert by_name['PropellerDamage_bad_185.csv'].outliers.keys() == {'depth', 'press'}
    # the yaw rate's first row: 1289.1 deg/s, then 0.2
    assert by_name['PropellerDamage_slight_204.csv'].outliers == {'r': [0.0]}
    assert by_name['AddWeight_21.csv'].outliers == {}
    assert all(log.nan_rows == 0 for log in logs)


def test_a_foreign_csv_without_a_map_says_it_needs_one():
    with pytest.raises(TrialFileError, match=r'Normal_5\.csv: missing column.*column map'):
        read_trial(HAIZHE / 'Normal_5.csv')


def test_haizhe_missing_column_names_it_and_the_map(tmp_path):
    lines = (HAIZHE / 'Normal_5.csv').read_text().splitlines()
    header = lines[0].split(',')
    k = header.index('pwm3')
    text = '\n'.join(','.join(c for j, c in enumerate(line.split(',')) if j != k)
                     for line in lines) + '\n'
    path = _write(tmp_path / 'no_pwm3.csv', text)
    with pytest.raises(TrialFileError, match=r'no_pwm3\.csv: missing column\(s\) pwm3 '
                                             r'\(for cmd_thr3\).*haizhe\.yaml'):
        read_trial(path, column_map='haizhe')


def test_haizhe_time_going_back_names_the_line(tmp_path):
    lines = (HAIZHE / 'Normal_5.csv').read_text().splitlines()
    lines[40], lines[41] = lines[41], lines[40]                 # file lines 41 and 42
    path = _write(tmp_path / 'swapped.csv', '\n'.join(lines) + '\n')
    with pytest.raises(TrialFileError, match=r'swapped\.csv: line 42: `t` must increase'):
        read_trial(path, column_map='haizhe')


def test_haizhe_nan_rows_and_time_from_the_first_row_kept(tmp_path):
    lines = (HAIZHE / 'Normal_5.csv').read_text().splitlines()
    lines[1] = lines[1].replace(',0.03,606,', ',nan,606,', 1)     # depth of the first row
    path = _write(tmp_path / 'nan.csv', '\n'.join(lines) + '\n')
    log = read_trial(path, column_map='haizhe')
    assert log.nan_rows == 1 and len(log) == 196
    assert log.t[0] == 0.0 and log.t[1] == pytest.approx(0.05)   # counted from 0.05 s
    assert any('line(s) 2' in w for w in log.warnings)


def test_the_haizhe_map_loads_by_name_and_path():
    by_name = load_column_map('haizhe')
    assert by_name.targets[:4] == ['cmd_thr1', 'cmd_thr2', 'cmd_thr3', 'cmd_thr4']
    assert by_name.outliers == {'depth': 6.0, 'press': 6.0, 'r': 50.0}
    assert load_column_map(by_name.source) == by_name


def _map(entry, **top):
    return {'time': {'column': 't', 'unit': 's'}, 'columns': [entry], **top}


@pytest.mark.parametrize('doc, message', [
    (_map({'source': 'a', 'target': 'depth', 'unit': 'furlong'}), "unknown unit 'furlong'"),
    (_map({'source': 'a', 'target': 'depth', 'unit': 'deg'}),
     r"a -> depth\): unit 'deg' does not convert to m"),
    (_map({'source': 'a', 'target': 'roll', 'sign': 2}), 'sign must be'),
    (_map({'source': 'a', 'target': 'cmd_x', 'unit': 'us'}), 'needs `idle` and `full`'),
    (_map({'source': 'a', 'target': 'depth', 'gain': 2}), r'unknown key\(s\) gain'),
    (_map({'source': 'a', 'target': 'depth'}, outliers={'channels': ['roll']}),
     'outliers.channels.roll: not a target'),
    ({'columns': [{'source': 'a', 'target': 'depth'}, {'source': 'b', 'target': 'depth'}]},
     r'columns\[1\].*already comes from columns\[0\]'),
    (_map({'source': 'a', 'target': 'depth'}, time={'column': 't', 'unit': 'h'}),
     'time.unit: must be one of'),
])
def test_bad_column_maps_name_the_entry(doc, message):
    with pytest.raises(ColumnMapError, match=r'mine\.yaml: .*' + message):
        column_map_from_dict(doc, source='mine.yaml')


def test_column_map_units_scale_offset_sign_and_ms_time(tmp_path):
    path = _write(tmp_path / 'log.csv', 'stamp_ms,z_up_cm,hdg,pw,rate\n'
                                        '5000,-20,350,1500,90\n5020,-30,10,1900,-90\n')
    cmap = {'time': {'column': 'stamp_ms', 'unit': 'ms'}, 'columns': [
        {'source': 'z_up_cm', 'target': 'depth', 'unit': 'cm', 'sign': -1, 'offset': 0.1},
        {'source': 'hdg', 'target': 'yaw', 'unit': 'deg', 'scale': -1},
        {'source': 'pw', 'target': 'cmd_m', 'unit': 'us', 'idle': 1500, 'full': 2000},
        {'source': 'rate', 'target': 'r', 'unit': 'deg/s'}]}
    log = read_trial(path, column_map=cmap)
    np.testing.assert_allclose(log.t, [0.0, 0.02])
    # depth = -(0.01 * z + 0.1): z -20 cm up -> 0.2 - 0.1 m
    np.testing.assert_allclose(log['depth'], [0.2 - 0.1, 0.3 - 0.1])
    # heading 350 deg clockwise -> yaw -350 deg = +10 deg, wrapped; 10 -> -10 deg
    np.testing.assert_allclose(log['yaw'], [10 * DEG, -10 * DEG])
    np.testing.assert_allclose(log['cmd_m'], [0.0, 0.8])
    np.testing.assert_allclose(log['r'], [math.pi / 2, -math.pi / 2])


def test_optional_entry_missing_is_reported(tmp_path):
    path = _write(tmp_path / 'log.csv', 't,d\n0,1\n0.1,1.1\n')
    log = read_trial(path, column_map={'columns': [
        {'source': 'd', 'target': 'depth'},
        {'source': 'v', 'target': 'voltage', 'optional': True}]})
    assert 'voltage' not in log and any('optional `voltage`' in w for w in log.warnings)


# ---- `lancelet sim` recordings --------------------------------------------------------------

@pytest.fixture(scope='module')
def sim_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    assert lancelet(['sim', '--duration', '3', '--out', str(out), '--quiet']) == 0
    return out


def test_mcap_reads_into_the_trial_csv_beside_it(sim_run):
    from_csv = read_trial(sim_run / 'trial.csv')
    from_mcap = read_trial(sim_run / 'trial.mcap')
    assert from_mcap.names == from_csv.names
    assert from_mcap.actuators == ['jet1', 'jet2', 'jet3', 'jet4']
    np.testing.assert_allclose(from_mcap.t, from_csv.t, rtol=0, atol=1e-12)
    for name in from_csv.names:
        # the CSV holds 10 significant digits
        np.testing.assert_allclose(from_mcap[name], from_csv[name], rtol=1e-9, atol=1e-12,
                                   err_msg=name)
    assert from_mcap.nan_rows == 0 and from_mcap.outliers == from_csv.outliers


def test_reading_a_recording_imports_no_rclpy(sim_run):
    root = Path(__file__).parent.parent
    code = ('import sys; from lancelet_ros.trials.reader import read_trial; '
            f'log = read_trial({str(sim_run / "trial.mcap")!r}); '
            "assert len(log) > 100; assert 'rclpy' not in sys.modules, 'rclpy imported'")
    subprocess.run([sys.executable, '-c', code], check=True, timeout=120, cwd=root)
    for f in (root / 'lancelet_ros' / 'trials').glob('*.py'):
        text = f.read_text()
        assert 'import rclpy' not in text and 'from rclpy' not in text, f.name


def test_truncated_recording_is_an_error_naming_it(sim_run, tmp_path):
    data = (sim_run / 'trial.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(TrialFileError, match=r'cut\.mcap: not a complete MCAP recording'):
        read_trial(cut)
    with pytest.raises(TrialFileError, match='without a column map'):
        read_trial(sim_run / 'trial.mcap', column_map='haizhe')


def test_a_sim_folder_reads_as_one_trial(sim_run, tmp_path):
    logs = read_trials([sim_run])
    assert [Path(log.source).name for log in logs] == ['trial.csv']   # not truth.csv, mcap
    alone = tmp_path / 'alone'
    alone.mkdir()
    shutil.copy(sim_run / 'trial.mcap', alone / 'run.mcap')
    assert [Path(log.source).name for log in read_trials(alone)] == ['run.mcap']
    (tmp_path / 'empty').mkdir()
    with pytest.raises(TrialFileError, match=r'empty: no trial file'):
        read_trials(tmp_path / 'empty')
