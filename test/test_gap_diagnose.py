"""The gap diagnosis on Lancelet trials whose effect the test knows: the verdict names the
injected effect with its size and closes most of the held-out gap; a clean trial is `none`;
a depth sensor fault is told from a plant effect by the channels' consistency; where the gap
lives is ranked; a log too short to hold a part out is refused by name."""
import numpy as np
import pytest

from lancelet_ros.gap.diagnose import DiagnoseOptions, DiagnosisError, diagnose
from lancelet_ros.gap.withheld import Case, write_case
from lancelet_ros.paths import read_yaml, vehicle_path
from lancelet_ros.trials.reader import read_trial
from lancelet_ros.trials.runner import run_trial
from lancelet_ros.trials.trial_csv import TrialLog

VEHICLE = vehicle_path('lancelet_4jet')


def _diagnose(maneuver, inject=(), seed=3, **options):
    r = run_trial(VEHICLE, maneuver, seed=seed, inject=list(inject))
    log = TrialLog(r.trial, source=f'{maneuver} {" ".join(inject)}')
    return diagnose([log], read_yaml(VEHICLE, 'vehicle file'), DiagnoseOptions(**options))


def _diagnose_case(tmp_path, source, factor, seed):
    """The verdict on a withheld-bench case with an added mass `factor` times the file's."""
    case = Case(index=0, source=source, effect='added_mass_scale', target=None,
                params={'factor': factor}, seed=seed)
    log = read_trial(write_case(case, str(tmp_path)))
    return diagnose([log], read_yaml(VEHICLE, 'vehicle file'), DiagnoseOptions())['verdict']


@pytest.fixture(scope='module')
def doubled_drag():
    return _diagnose('zigzag', ['drag_scale=2'])


def test_doubled_drag_is_named_with_its_size_and_closes_the_gap(doubled_drag):
    v = doubled_drag['verdict']
    assert (v['effect'], v['target']) == ('drag_scale', None)
    assert v['params']['factor'] == pytest.approx(2.0, rel=0.05)
    # most of the held-out gap closes (what is left: the estimator's attitude errors and
    # the sensors' noise, which no plant effect explains)
    assert v['shrink'] >= 0.6 and v['gap_after'] < v['gap_before']
    # the ranking puts it first, and the JSON carries the keys
    # the time it took, and its simulation in replays of the trial (machine-free): at least
    # one for each effect it fitted
    timing = doubled_drag['timing']
    assert timing['seconds'] > 0 and timing['replays'] > len(doubled_drag['candidates'])
    first = doubled_drag['candidates'][0]
    assert first['effect'] == 'drag_scale'
    assert set(first) >= {'effect', 'target', 'params', 'gap_before', 'gap_after', 'shrink',
                          'score'}


def test_where_the_gap_lives_is_ranked_and_adds_up(doubled_drag):
    where = doubled_drag['where']
    for key, name in (('channels', 'channel'), ('dof', 'dof')):
        shares = [row['share'] for row in where[key]]
        assert shares == sorted(shares, reverse=True)
        assert sum(shares) == pytest.approx(1.0)
        assert all(name in row for row in where[key])
    assert where['segments'] and all(row['t_end'] > row['t_start'] for row in where['segments'])
    # the plot series spans the trial and marks the held-out part
    series = doubled_drag['series']
    assert 0.0 < series['split'] < series['t'][-1]
    assert all(len(ch['measured']) == len(ch['nominal']) == len(ch['corrected'])
               for ch in series['channels'].values())


def test_a_buoyancy_offset_on_a_dive_is_found_with_its_sign():
    v = _diagnose('dive', ['buoyancy_offset=-0.2'])['verdict']
    assert v['effect'] == 'buoyancy_offset'
    assert v['params']['force'] == pytest.approx(-0.2, abs=0.03)
    assert v['shrink'] > 0.15


def test_an_added_mass_far_from_the_files_is_named_with_its_size():
    # 2.5 times the file's added mass: its chord fit from the nominal model stops near 1.1
    # (the segments' states move with it, which the nominal fit's state sensitivities do not
    # follow), and a weaker thruster was named instead
    v = _diagnose('zigzag', ['added_mass_scale=2.5'])['verdict']
    assert (v['effect'], v['target']) == ('added_mass_scale', None)
    assert v['params']['factor'] == pytest.approx(2.5, rel=0.05)
    assert v['shrink'] >= 0.8


def test_an_added_mass_the_damped_first_step_undersells_is_still_identified(tmp_path):
    # 2.26 times the file's on a zigzag (withheld bench seed 13, case 10): the first chord
    # step, damped, promised a training cost of 1641 and the added mass was not the most
    # promising; the linear model's own step promises 815, the lowest of all, and leads to it
    v = _diagnose_case(tmp_path, 'zigzag', 2.259386320162459, 978786453)
    assert (v['effect'], v['target']) == ('added_mass_scale', None)
    assert v['params']['factor'] == pytest.approx(2.26, rel=0.05)
    assert v['shrink'] >= 0.8


def test_a_lower_cg_on_a_surge_is_named_not_a_drag_change():
    # 2.7 mm lower (BG 2 -> 4.7 mm): the first chord step's linear model promises most of an
    # added mass, then of the CG; both identified, the CG explains the surge, where a 12%
    # drag change had left four fifths of the gap
    v = _diagnose('surge', ['cg_offset=0,0,-0.0027'], seed=5)['verdict']
    assert v['effect'] == 'cg_offset'
    assert v['params']['z'] == pytest.approx(-0.0027, abs=0.0004)
    assert v['shrink'] >= 0.8


def test_a_pair_names_first_the_effect_that_closes_more_of_the_gap(tmp_path):
    # an added mass 1.87 times the file's on a dive (withheld bench seed 3, case 9) is
    # fitted beside a drag 8% low: a 35% lower drag alone fits better than the added mass
    # alone, but within the pair the added mass carries the gap
    v = _diagnose_case(tmp_path, 'dive', 1.8683467815916823, 1046488572)
    assert v['effect'] == 'added_mass_scale' and v['also']['effect'] == 'drag_scale'
    assert v['params']['factor'] > 1.4 and abs(v['also']['params']['factor'] - 1.0) < 0.15
    assert v['shrink'] >= 0.8


def test_a_clean_trial_has_no_effect():
    v = _diagnose('turn_in_place')['verdict']
    assert v['effect'] == 'none'


def test_a_depth_sensor_bias_is_a_sensor_fault_not_a_plant_effect():
    entry = _diagnose('turn_in_place', ['sensor_bias:depth=0.1'])
    v = entry['verdict']
    assert (v['effect'], v['target']) == ('sensor_bias', 'depth')
    assert v['params']['bias'] == pytest.approx(0.1, abs=0.01)
    assert v['check'] == 'consistency'


def test_a_drifting_depth_sensor_is_unexplained_not_a_plant_effect():
    # a depth channel that drifts off its static pressure (no effect of the library does
    # that): a sinking vehicle would move both, so no plant verdict may explain it; on a
    # zigzag, which holds its depth, neither does a gain or a bias, which leave the drift
    # (on a steady dive, depth growing with time, a drift is a gain error to any check)
    r = run_trial(VEHICLE, 'zigzag', seed=3)
    trial = dict(r.trial)
    t = np.asarray(trial['t'])
    doc = read_yaml(VEHICLE, 'vehicle file')
    healthy = {'depth': 1e-9}                  # a simulated depth agrees with its pressure
    clean = diagnose([TrialLog(trial, source='clean.csv')], doc,
                     DiagnoseOptions(disagreement_limits=healthy))['verdict']
    trial['depth'] = np.asarray(trial['depth']) + 0.02 * t
    v = diagnose([TrialLog(trial, source='drift.csv')], doc,
                 DiagnoseOptions(disagreement_limits=healthy))['verdict']
    assert v['effect'] == 'unexplained' and 'depth disagrees' in v['why']
    assert 'depth disagrees' not in clean.get('why', '')


def test_a_slow_depth_drift_that_a_bias_nearly_absorbs_is_still_unexplained():
    # 1.3 cm/s over a minute of turning in place: a bias fitted on the training blocks takes
    # the drift's mean and leaves a fifth of it held out, far more than a right sensor
    # effect leaves of a simulated depth (its pressure agrees to rounding)
    r = run_trial(VEHICLE, 'turn_in_place', seed=3)
    trial = dict(r.trial)
    trial['depth'] = np.asarray(trial['depth']) - 0.013 * np.asarray(trial['t'])
    v = diagnose([TrialLog(trial, source='drift.csv')], read_yaml(VEHICLE, 'vehicle file'),
                 DiagnoseOptions(disagreement_limits={'depth': 1e-9}))['verdict']
    assert v['effect'] == 'unexplained' and 'depth disagrees' in v['why']


def test_a_trial_too_short_to_hold_out_is_refused_by_name():
    r = run_trial(VEHICLE, 'turn_in_place', seed=1)
    short = TrialLog({k: np.asarray(v)[:12] for k, v in r.trial.items()}, source='short.csv')
    with pytest.raises(DiagnosisError, match=r'short\.csv.*too few'):
        diagnose([short], read_yaml(VEHICLE, 'vehicle file'))


def test_a_held_out_block_replays_as_that_window_of_the_whole_trial():
    # a slow thruster (1 s) on a zigzag: at a block's cut the jets are still spinning up, so
    # a piece that took them as settled at its first command would replay another vehicle
    import sys
    sys.path.insert(0, str(__import__('pathlib').Path(__file__).parent))
    from _ident_fixtures import lancelet_doc, synthetic_log, zigzag_commands

    from lancelet_ros.gap.diagnose import _blocks
    from lancelet_ros.gap.screen import FREE_STATES
    from lancelet_ros.ident.parameters import vehicle_with
    from lancelet_ros.ident.replay import Replay, prepare_trial
    doc = lancelet_doc()
    truth = {'thrusters.defaults.time_constant': 1.0}
    params = vehicle_with(doc, truth)
    tr = prepare_trial(synthetic_log(doc, truth, zigzag_commands(24.0, 50.0), 0.02, noise=0.0),
                       list(params.actuators))
    _, held, _ = _blocks(tr, 4.0, 3)
    whole = Replay([tr], 4.0, FREE_STATES)
    piece = Replay(held, 4.0, FREE_STATES)
    # the piece's first segment is the whole trial's second (4-8 s)
    assert piece.segs[0].k0 + held[0].k_offset == whole.segs[1].k0
    np.testing.assert_allclose(piece.initial[0], whole.initial[1], atol=1e-12)
    x_piece = piece.x0(params, piece.free_guess())[0]
    x_whole = whole.x0(params, whole.free_guess())[1]
    assert np.max(np.abs(x_whole[13:] - tr.U[whole.segs[1].k0, :4])) > 0.05   # not settled
    np.testing.assert_allclose(x_piece, x_whole, atol=1e-12)


def test_a_replay_that_diverges_from_its_states_is_none_beside_the_others():
    # the diagnosis replays a model from another model's fitted states; where that diverges
    # (blind/case_069 of the Haizhe trials: the nominal model from a candidate's states) the
    # pair is no alternative, not the end of the trial's diagnosis
    from lancelet_ros.gap.screen import FREE_STATES, LeastSquares
    from lancelet_ros.ident.replay import Replay, prepare_trial
    from lancelet_ros.model.params import vehicle_from_dict
    doc = read_yaml(VEHICLE, 'vehicle file')
    params = vehicle_from_dict(doc)
    tr = prepare_trial(TrialLog(run_trial(VEHICLE, 'surge', seed=1, duration=8.0).trial),
                       list(params.actuators))
    rep = Replay([tr], 4.0, FREE_STATES)
    fit = LeastSquares(rep, doc, VEHICLE, [], rep.channels, {c: 1.0 for c in rep.channels})
    good = rep.free_guess()
    wild = good.copy()
    wild[:, rep.free_states.index('u')] = 1e4            # 10 km/s: the hull's drag blows up
    alone = fit.residuals([params], [good])[0]
    both = fit.residuals([params, params], [good, wild])
    assert both[1] is None
    np.testing.assert_array_equal(both[0], alone)
    assert np.all(np.isfinite(alone))


def _sensor_checks(maneuver, inject=()):
    """{(effect, channel): (size, score, shrink, visible)} of a trial's consistency checks."""
    from lancelet_ros.gap import consistency
    from lancelet_ros.gap.diagnose import SCALE_FLOOR, _aligned, _blocks, _scales
    from lancelet_ros.ident.replay import prepare_trial
    from lancelet_ros.model.params import vehicle_from_dict
    params = vehicle_from_dict(read_yaml(VEHICLE, 'vehicle file'))
    log = TrialLog(run_trial(VEHICLE, maneuver, seed=3, inject=list(inject)).trial)
    tr = prepare_trial(log, list(params.actuators))
    scale, _, _ = _scales([tr], None)
    held = np.zeros(len(tr.t), dtype=bool)
    for a, b in _blocks(tr, 4.0, 3)[2]:
        held |= (tr.t >= a) & (tr.t <= b)
    out = {}
    for c in consistency.sensor_candidates(_aligned(log, tr), params, tr.t, ~held, held,
                                           scale, None, SCALE_FLOOR):
        e = c['effects'][0]
        out[e.effect, e.target] = (next(iter(e.params.values())), c['score'], c['shrink'],
                                   c['visible'])
    return out


def test_a_late_pitch_channel_shows_against_the_gyro_and_a_clean_one_does_not():
    # the logged pitch 0.3 s late: its rate lags the Euler rate the gyro makes by that
    checks = _sensor_checks('zigzag', ['sensor_latency:pitch=0.3'])
    lat, score, shrink, visible = checks['sensor_latency', 'pitch']
    assert lat == pytest.approx(0.3, abs=0.04)
    assert score < -10 and shrink > 0.5 and visible
    # an onboard filter's attitude follows its gyro without lag: nothing to explain
    for (effect, c), (lat, score, shrink, visible) in _sensor_checks('zigzag').items():
        if effect == 'sensor_latency' and c != 'depth':
            assert not (score < -10 and shrink > 0.5), (c, lat, score, shrink)


def test_a_pitch_bias_shows_against_the_accelerometers_tilt():
    # 3 degrees on a surge: the tilt of gravity at quiet moments (the surge acceleration the
    # pitot's slope gives taken off) says by how much
    bias, score, shrink, visible = _sensor_checks(
        'surge', ['sensor_bias:pitch=-0.05'])['sensor_bias', 'pitch']
    assert bias == pytest.approx(-0.05, abs=0.005)
    assert score < -10 and shrink > 0.5 and visible


def test_a_gap_far_beyond_the_references_is_named_by_the_effect_that_closes_most_of_it():
    # a CG 11.5 mm aft in a turn in place: a held-out gap 9 times what clean trials reach
    # (none_gap: the withheld bench's references, p95 0.10), whose smooth residual counts
    # under 3 independent samples, so no score is significant however much a fit closes
    none_gap = 0.1015
    d = _diagnose('turn_in_place', ['cg_offset=0.0115,0,0'], seed=1080208590,
                  none_gap=none_gap)
    v = d['verdict']
    assert v['gap_before'] > 2 * none_gap
    assert (v['effect'], v['target']) == ('cg_offset', None)
    assert v['params']['x'] == pytest.approx(0.0115, rel=0.15)
    assert v['shrink'] >= 0.5
