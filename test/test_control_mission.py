"""Mission files: the default mission loads; bad files are refused naming segment and key; the
runner ends segments by time, by condition (held for its settle time) and by timeout."""
import math

import numpy as np
import pytest
import yaml

from lancelet_ros.control.mission import (
    MissionError,
    MissionRunner,
    load_mission,
    mission_from_dict,
)
from lancelet_ros.control.setpoint import Estimate
from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import load_vehicle


@pytest.fixture(scope='module')
def params():
    return load_vehicle('lancelet_4jet')


def _est(t, depth=0.0, yaw=0.0):
    return Estimate(stamp=t, depth=depth, depth_rate=0.0, q=quat.from_euler(0, 0, yaw),
                    omega=np.zeros(3), speed=0.0)


def test_default_mission_shows_the_lancelet(params):
    m = load_mission('default', params=params)
    kinds = [(s.name, s.kind) for s in m.segments]
    assert kinds[0] == ('dive', 'setpoint') and m.segments[0].setpoint.depth == 1.0
    turn = next(s for s in m.segments if s.name == 'turn_in_place')
    assert turn.heading_change == pytest.approx(math.pi) and turn.setpoint.speed == 0.0
    # the surge is closed loop (the open-loop field-trial surge dives the finless hull: it
    # stays a manoeuvre for `lancelet trial`), faster than the cruise, depth and heading held
    surge = next(s for s in m.segments if s.name == 'surge')
    cruise = m.segments[0].setpoint.speed
    assert surge.kind == 'setpoint' and surge.setpoint.speed > 2.0 * cruise
    assert surge.setpoint.depth == 1.0 and surge.heading_change == 0.0
    assert [s.maneuver for s in m.segments if s.kind == 'maneuver'] == ['pitch_in_place']


def _one(seg, **extra):
    return {'name': 'm', 'segments': [{'name': 'seg', **seg}], **extra}


@pytest.mark.parametrize('seg, where', [
    ({'setpoint': {'depth': 1.0}, 'duration': 5, 'colour': 'red'}, ('segments[0] (seg): unknown'
                                                                   ' key `colour`')),
    ({'setpoint': {'depht': 1.0}, 'duration': 5}, ('segments[0] (seg).setpoint: unknown key '
                                                  '`depht`')),
    ({'setpoint': {'depth': math.nan}, 'duration': 5}, 'segments[0] (seg).setpoint.depth'),
    ({'setpoint': {'depth': 40.0}, 'duration': 5}, 'segments[0] (seg).setpoint.depth'),
    ({'setpoint': {'pitch_deg': 120.0}, 'duration': 5}, 'segments[0] (seg).setpoint.pitch_deg'),
    ({'setpoint': {'speed': 9.0}, 'duration': 5}, 'segments[0] (seg).setpoint.speed'),
    ({'setpoint': {'depth': 1.0, 'pitch_deg': 10}, 'duration': 5}, 'setpoint.depth'),
    ({'setpoint': {'heading_deg': 1, 'heading_change_deg': 2}, 'duration': 5}, 'not both'),
    ({'setpoint': {'depth': 1.0}}, 'needs a duration or an until'),
    ({'setpoint': {'depth': 1.0}, 'duration': -1}, 'segments[0] (seg).duration'),
    ({'setpoint': {'speed': 0.3}, 'until': {'depth_within': 0.1}}, 'needs setpoint.depth'),
    ({'setpoint': {'depth': 1.0}, 'until': {'depth_within': 0.1, 'for': math.inf}},
     'until.for'),
    ({'setpoint': {'depth': 1.0}, 'duration': 5, 'timeout': 3}, 'timeout only applies'),
    ({'maneuver': {'name': 'backflip'}}, 'segments[0] (seg).maneuver.name'),
    ({'maneuver': {'name': 'surge', 'speed': 2}}, 'maneuver: unknown key `speed`'),
    ({'setpoint': {}, 'hold': True, 'duration': 3}, 'exactly one of'),
])
def test_bad_segments_named(params, seg, where):
    with pytest.raises(MissionError) as e:
        mission_from_dict(_one(seg), source='bad.yaml', params=params)
    assert 'bad.yaml' in str(e.value) and where in str(e.value)


def test_yaml_nan_refused(tmp_path, params):
    path = tmp_path / 'nan.yaml'
    path.write_text('segments:\n  - {name: dive, setpoint: {depth: .nan}, duration: 3}\n')
    with pytest.raises(MissionError, match=r'segments\[0\] \(dive\)\.setpoint\.depth'):
        load_mission(str(path), params=params)


def test_duplicate_names_and_empty_mission():
    seg = {'name': 'a', 'setpoint': {}, 'duration': 1}
    with pytest.raises(MissionError, match='repeated'):
        mission_from_dict({'segments': [seg, seg]})
    with pytest.raises(MissionError, match='segments'):
        mission_from_dict({'segments': []})
    with pytest.raises(MissionError, match='not valid YAML|mapping'):
        mission_from_dict(yaml.safe_load('- 1\n- 2\n'))


def test_runner_timed_and_condition_segments():
    m = mission_from_dict({'segments': [
        {'name': 'wait', 'setpoint': {'speed': 0.0}, 'duration': 2.0},
        {'name': 'dive', 'setpoint': {'depth': 1.0}, 'until': {'depth_within': 0.1, 'for': 1.0},
         'timeout': 100},
        {'name': 'turn', 'setpoint': {'heading_change_deg': 90}, 'duration': 1.0},
        {'name': 'again', 'hold': True, 'duration': 1.0},
    ]})
    r = MissionRunner(m)
    assert r.update(0.0, _est(0.0)).segment == 'wait'
    assert r.update(1.99, _est(1.99)).segment == 'wait'
    assert r.update(2.0, _est(2.0)).segment == 'dive'
    # in the band at 5 s, out at 5.5 s (the settle clock restarts), in from 6 s on
    for t, d in ((5.0, 0.95), (5.5, 0.5), (6.0, 0.95), (6.9, 1.02)):
        assert r.update(t, _est(t, depth=d)).segment == 'dive'
    step = r.update(7.0, _est(7.0, depth=1.0, yaw=0.5))
    assert step.segment == 'turn' and step.setpoint.heading == pytest.approx(0.5 + math.pi / 2)
    step = r.update(8.0, _est(8.0, yaw=3.0))
    assert step.segment == 'again' and step.setpoint.heading == pytest.approx(0.5 + math.pi / 2)
    assert r.update(9.0, _est(9.0)).kind == 'done'


def test_runner_timeout_abort_and_next():
    seg = {'name': 'dive', 'setpoint': {'depth': 1.0}, 'until': {'depth_within': 0.1},
           'timeout': 10}
    r = MissionRunner(mission_from_dict({'segments': [dict(seg, on_timeout='abort')]}))
    r.update(0.0, _est(0.0))
    assert r.update(9.9, _est(9.9)).kind == 'setpoint'
    step = r.update(10.0, _est(10.0))
    assert step.kind == 'aborted' and 'timed out' in step.note
    r = MissionRunner(mission_from_dict({'segments': [seg, {'name': 'b', 'setpoint': {},
                                                             'duration': 1}]}))
    r.update(0.0, _est(0.0))
    assert r.update(10.0, _est(10.0)).segment == 'b'
