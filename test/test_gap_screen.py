"""gap.screen: a candidate identified far from the nominal model is ranked by the states of
its own trajectory."""

from lancelet_ros.gap import diagnose as D
from lancelet_ros.gap import screen
from lancelet_ros.ident.replay import Replay, intervals_replayed, prepare_trial
from lancelet_ros.model.params import vehicle_from_dict
from lancelet_ros.paths import read_yaml, vehicle_path
from lancelet_ros.trials.runner import run_trial
from lancelet_ros.trials.trial_csv import TrialLog

VEHICLE = vehicle_path('lancelet_4jet')


def _parts(maneuver: str, seed: int, inject=()):
    """(vehicle document, nominal vehicle, training pieces, held-out pieces, channel scales,
    channels) of a plant trial of a manoeuvre, cut as a diagnosis cuts it."""
    doc = read_yaml(VEHICLE, 'vehicle file')
    nominal = vehicle_from_dict(doc, VEHICLE)
    r = run_trial(VEHICLE, maneuver, seed=seed, inject=list(inject))
    tr = prepare_trial(TrialLog(r.trial, source=maneuver), list(nominal.actuators))
    train, held, _ = D._blocks(tr, 4.0, 3)
    scale, _, channels = D._scales([tr], None)
    return doc, nominal, train, held, scale, channels


def test_a_refined_cg_offset_replays_from_its_own_states_not_the_nominal_models():
    # a CG 2.7 mm lower (BG 2 -> 4.7 mm) on a surge: the finless hull's pitch then moves
    # so differently that the nominal model's segment states are a poor start for it
    doc, nominal, train, _, scale, channels = _parts('surge', 809968073,
                                                     ['cg_offset=0,0,-0.0027'])
    paths = D.effect_paths(D.Effect('cg_offset', None, {'x': 0, 'y': 0, 'z': 0}), nominal)
    sc = screen.Screen(doc, VEHICLE, train, paths, channels, scale, 4.0, nominal)
    s = sc.candidate(paths)
    sc.iterate([s], {id(s): sc.J[:, s['cols']]})
    assert sc.refine(s) is None
    # identified near the truth (r_G z = -0.002 nominal)
    assert abs(s['theta'][2] - (-0.0047)) < 0.0005
    # its training replay starts where the identification fitted it: from the nominal
    # model's states the same estimate costs several times more (7782 against 539 when the
    # case was found), from its own it explains the trial better than the nominal model
    at_nominal_states = sc.start(s['cols'], s['theta'], S=sc.nominal['S'])
    assert s['cost'] < 0.2 * at_nominal_states['cost']
    assert s['cost'] < 0.5 * sc.nominal['cost']


def test_a_state_fit_stops_replaying_converged_segments_and_ends_as_low():
    # a dive's training part, the nominal model from the measured guess: the state fit with
    # its converged segments frozen reaches the cost of one that replays every segment to
    # the end, with fewer samples simulated
    doc, _, train, _, scale, channels = _parts('dive', 5)
    rep = Replay(train, 2.0, screen.FREE_STATES, fit_channels=channels)
    fit = screen.LeastSquares(rep, doc, VEHICLE, [], channels, scale)

    frozen = fit.start()
    n0 = intervals_replayed()
    fit.fit_states(frozen)
    work_frozen = intervals_replayed() - n0

    every = fit.start()
    n0 = intervals_replayed()
    for _ in range(screen.STATE_ITERATIONS):        # the loop without freezing
        before = every['cost']
        fit.state_sensitivities(every)
        every['done'] = False
        fit.iterate_states([every], iterations=2)
        if before - every['cost'] < screen.TOL * before:
            break
    work_every = intervals_replayed() - n0
    assert frozen['cost'] <= every['cost'] * (1 + 1e-3)
    assert work_frozen < work_every


def test_a_clean_dives_held_out_states_fit_the_nominal_model_on_every_segment():
    # the plant is the nominal model: every held-out segment's fitted replay should follow
    # the measurement. On this dive the short segments' end state started the 16-20 s
    # segment where its second half diverges (pitch 0.4 rad off, cost 106 against 2.1 from
    # the measured guess), a gap three times the references' and a false `unexplained`
    doc, _, _, held, scale, channels = _parts('dive', 1327533984)
    fit, s = D._held_states(D._held_replays(held, D.DiagnoseOptions(), channels), doc,
                            VEHICLE, channels, scale, from_guess=True)
    seg = fit.segment_costs(s['e'], s['S'])
    assert fit.sv.n_seg == 3
    pitch = s['e'][fit.replay.slices['pitch']]
    assert float(abs(pitch).max()) < 0.02          # rad: about a degree, nowhere 0.4
    assert seg.max() < 10.0, seg                   # the healthy segments: 4.2 and 6.3


def test_a_chord_step_past_a_loader_bound_leaves_the_other_candidates_in_one_batch():
    # a motor lag stepped below zero cannot be loaded: that set alone gets an infinite cost,
    # the others keep the residuals they have alone, from one replay of the batch
    doc, _, train, _, scale, channels = _parts('dive', 5)
    rep = Replay(train, 2.0, screen.FREE_STATES, fit_channels=channels)
    names = ['thrusters.defaults.time_constant', 'hydrodynamics.scales.drag']
    fit = screen.LeastSquares(rep, doc, VEHICLE, names, channels, scale)
    good = [fit.theta0 * [1.5, 1.0], fit.theta0 * [1.0, 1.2]]
    bad = fit.theta0 * [-1.0, 1.0]
    alone = [fit.evaluate([t], [fit.guess])[0] for t in good]
    calls = []
    predict = fit.prob.predict
    fit.prob.predict = lambda *a, **k: calls.append(len(a[0])) or predict(*a, **k)
    out = fit.evaluate([good[0], bad, good[1]], [fit.guess] * 3)
    assert out[1] == (None, float('inf'))
    for (e, cost), (e_alone, cost_alone) in zip((out[0], out[2]), alone):
        assert cost == cost_alone and (e == e_alone).all()
    assert calls == [2]


def test_a_promising_step_past_a_loader_bound_is_not_identified():
    # the first chord step's linearisation can promise most at a negative drag scale (a
    # Haizhe trial's did, and its diagnosis failed loading that vehicle): that candidate
    # keeps its chord fit, the diagnosis goes on
    doc, nominal, train, _, scale, channels = _parts('dive', 5)
    paths = D.effect_paths(D.Effect('drag_scale', None, {'factor': 1.0}), nominal)
    sc = screen.Screen(doc, VEHICLE, train, paths, channels, scale, 2.0, nominal)
    s = sc.candidate(paths)
    sc.iterate([s], {id(s): sc.J[:, s['cols']]})
    chord = dict(s)
    screen._refine_promising(sc, [(s, (0.0, -0.5 * sc.theta0[s['cols']]))], best=s['cost'])
    assert not s.get('identified') and s['theta'] is chord['theta'] and s['cost'] == chord['cost']
