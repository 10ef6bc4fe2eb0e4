"""The withheld bench: cases drawn from a seed are reproducible and realistic, their files carry
no label, and the scores count right verdicts, confusions and false alarms correctly."""
import os

import pytest

from lancelet_ros.gap.effects import KINDS
from lancelet_ros.gap.withheld import OUTSIDE, Case, draw_cases, score, shown, write_case


def test_the_same_seed_draws_the_same_cases_of_every_kind():
    a, b = draw_cases(60, seed=4), draw_cases(60, seed=4)
    assert a == b and draw_cases(60, seed=5) != a
    kinds = {c.effect for c in a}
    assert 'none' in kinds and kinds & set(OUTSIDE) and len(kinds) >= 8
    for c in a:
        if c.effect in KINDS:
            assert c.spec is not None and c.expected == c.effect
        if c.effect in OUTSIDE:
            assert c.expected == 'unexplained' and c.spec is None
        if c.source == 'sim':
            assert not (c.effect in KINDS and KINDS[c.effect].sensor) and c.effect not in OUTSIDE


def test_a_case_file_holds_the_trial_and_nothing_of_its_label(tmp_path):
    case = Case(0, 'turn_in_place', 'buoyancy_offset', None, {'force': -0.2}, seed=1)
    path = write_case(case, str(tmp_path / 'c0'))
    assert os.listdir(tmp_path / 'c0') == ['trial.csv']
    with open(path) as f:
        text = f.read()
    assert 'buoyancy' not in text and '-0.2' not in text.splitlines()[0]


def test_a_fault_of_a_thruster_the_manoeuvre_never_runs_is_scored_as_none(tmp_path):
    # a turn in place drives the side jets (jet2, jet4) only: a lost top jet cannot show
    idle = Case(0, 'turn_in_place', 'thrust_loss', 'jet1', {'fraction': 0.5}, seed=1)
    running = Case(1, 'turn_in_place', 'thrust_loss', 'jet2', {'fraction': 0.5}, seed=1)
    a = shown(idle, write_case(idle, str(tmp_path / 'a')))
    b = shown(running, write_case(running, str(tmp_path / 'b')))
    assert (a.expected, a.target, a.params) == ('none', None, {})
    assert b == running
    # so does a top jet mounted askew: the diagnosis is not asked for what cannot show
    askew = Case(2, 'turn_in_place', 'thruster_misalignment', 'jet1', {'angle': 0.3}, seed=1)
    c = shown(askew, write_case(askew, str(tmp_path / 'c')))
    assert (c.expected, c.target) == ('none', None)


def test_scores_count_right_verdicts_confusions_and_false_alarms():
    cases = [Case(0, 'dive', 'none', None, {}), Case(1, 'dive', 'none', None, {}),
             Case(2, 'zigzag', 'drag_scale', None, {'factor': 2.0}),
             Case(3, 'surge', 'thrust_loss', 'jet2', {'fraction': 0.5}),
             Case(4, 'dive', 'depth_drift', 'depth', {'rate': 0.02})]
    entries = [{'verdict': {'effect': 'none', 'target': None, 'params': {}, 'shrink': 0.0}},
               {'verdict': {'effect': 'buoyancy_offset', 'target': None,
                            'params': {'force': 0.1}, 'shrink': 0.4}},
               {'verdict': {'effect': 'drag_scale', 'target': None,
                            'params': {'factor': 2.2}, 'shrink': 0.9}},
               {'verdict': {'effect': 'thrust_loss', 'target': 'jet4',
                            'params': {'fraction': 0.5}, 'shrink': 0.7}},
               {'trial': 'case_004', 'error': 'unreadable'}]
    s = score(cases, entries)
    assert s['top1'] == pytest.approx(2 / 5)
    assert s['false_alarms'] == 1 and s['false_alarm_rate'] == pytest.approx(0.5)
    assert s['confusion']['thrust_loss:jet2'] == {'thrust_loss:jet4': 1}
    assert s['confusion']['unexplained'] == {'error': 1} and s['errors'] == 1
    assert s['median_shrink_right'] == pytest.approx(0.9)
    assert s['median_magnitude_error_right'] == pytest.approx(0.1)
