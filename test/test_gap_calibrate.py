"""Calibration on normal-condition trials: the raw pressure column behind the Haizhe's depth is
found and its counts-per-metre relation fitted, clean Lancelet trials set a `none` gap and
effect ranges near the neutral values that a real fault lies outside, and reference checks
that fail are named (and, when most fail, refuse a calibration the cache would keep)."""
import glob
import os

import pytest

from lancelet_ros.gap import batch
from lancelet_ros.gap.cache import calibrate_cached
from lancelet_ros.gap.calibrate import CalibrationError, calibrate, options_from, pressure_relation
from lancelet_ros.paths import vehicle_path
from lancelet_ros.trials.reader import read_trial
from lancelet_ros.trials.runner import run_trial, write_trial

HAIZHE = os.path.join(os.path.dirname(__file__), 'data', 'haizhe')


def test_the_raw_pressure_behind_the_haizhe_depth_is_found():
    logs = [read_trial(p, 'haizhe') for p in sorted(glob.glob(os.path.join(HAIZHE, '*.csv')))]
    rel = pressure_relation([log.without_outliers() for log in logs])
    assert rel is not None and rel.column == 'press'
    # about 106 counts per metre of depth (docs/haizhe.md), tared at the start
    assert 1.0 / rel.a == pytest.approx(106.0, rel=0.05)
    assert abs(rel.b) < 0.03


@pytest.fixture(scope='module')
def clean_turns(tmp_path_factory):
    """Three clean turn-in-place trials of the Lancelet (its file identifies nothing)."""
    out = tmp_path_factory.mktemp('refs')
    paths = []
    for k in range(3):
        r = run_trial(vehicle_path('lancelet_4jet'), 'turn_in_place', seed=20 + k)
        paths.append(write_trial(r, str(out / f'ref{k}'), plot=False)['trial'])
    return paths


def test_clean_trials_set_a_none_gap_and_ranges_that_hold_the_neutral_values(clean_turns):
    _, info = calibrate(vehicle_path('lancelet_4jet'), clean_turns, None, 1,
                        progress=lambda _: None)
    assert info['checked_on'] == 3 and info['none_gap'] > 0
    ranges = info['effect_ranges']
    # a correct model on clean trials: a range comes only from a candidate significant on a
    # normal trial, and then holds values next to neutral (a buoyancy within a few
    # hundredths of a newton of zero: the hull's net buoyancy is 0.16 N), so a 0.2 N offset
    # stays outside; an effect no clean trial finds significant has no range at all
    lo, hi = ranges.get('buoyancy_offset', {}).get('force', (0.0, 0.0))
    assert -0.05 < lo <= hi < 0.05
    assert not lo <= -0.2 <= hi
    opt = options_from(info)
    assert opt.none_gap == info['none_gap'] and opt.effect_ranges == ranges


def test_a_calibration_whose_reference_checks_fail_is_refused_and_not_cached(
        clean_turns, tmp_path, monkeypatch):
    # seen: a script without a __main__ guard ran the checks in a pool whose workers could
    # not start; every check was an error entry, the calibration came back without
    # none_gap or any limit, and the cache served that to every later diagnosis
    monkeypatch.setenv('LANCELET_CACHE_DIR', str(tmp_path / 'cache'))
    real_run = batch.run

    def failing(units, *args, **kwargs):
        return [batch.error_entry(u, 'the worker process diagnosing it died') for u in units]

    monkeypatch.setattr(batch, 'run', failing)
    with pytest.raises(CalibrationError, match='3 of 3 reference trials.*worker process'):
        calibrate_cached(vehicle_path('lancelet_4jet'), clean_turns, None, 1)
    assert not glob.glob(str(tmp_path / 'cache' / '**' / '*.yaml'), recursive=True)

    def one_fails(units, *args, **kwargs):
        entries = real_run(units, *args, **kwargs)
        entries[0] = batch.error_entry(units[0], 'diverged')
        return entries

    monkeypatch.setattr(batch, 'run', one_fails)
    _, info = calibrate(vehicle_path('lancelet_4jet'), clean_turns, None, 1,
                        progress=lambda _: None)
    # the failed check is named, and the thresholds come from the other two
    assert info['check_errors'] == [{'trial': clean_turns[0],
                                     'error': f'{clean_turns[0]}: diverged'}]
    assert info['reference_gaps']['n'] == 2 and info['none_gap'] > 0
