"""The compiled observation of the batch replay against the numpy Observer it mirrors."""
import numpy as np
import pytest
from _ident_fixtures import lancelet_doc, synthetic_log, zigzag_commands

from lancelet_ros.ident.parameters import vehicle_with
from lancelet_ros.ident.replay import Replay, prepare_trial


@pytest.mark.parametrize('offsets', [False, True])
def test_compiled_channels_match_the_numpy_observer_to_1e_12(offsets):
    doc = lancelet_doc()
    truth = {'environment.current.0': 0.2, 'environment.current.1': -0.1} if offsets else {}
    if offsets:
        # an IMU off the CB (the alpha x r and omega x (omega x r) terms) and a current
        doc['sensors']['accelerometer']['position'] = [0.1, -0.02, 0.03]
    params = vehicle_with(doc, truth)
    U = zigzag_commands(12.0, 50.0)
    log = synthetic_log(doc, truth, U, 0.02)
    tr = prepare_trial(log, list(params.actuators))
    rep = Replay([tr], 2.0)
    X = rep.states(params, rep.free_guess())
    for fit_only in (False, True):
        names = rep.fit_channels if fit_only else rep.channels
        ref = rep._observe(params, X, names)
        fast = rep._observe_fast(params, X, fit_only)
        assert np.max(np.abs(fast - ref)) < 1e-12 * max(1.0, float(np.max(np.abs(ref))))


def test_a_replay_of_some_segments_matches_theirs_in_the_full_replay():
    doc = lancelet_doc()
    params = vehicle_with(doc, {})
    log = synthetic_log(doc, {}, zigzag_commands(12.0, 50.0), 0.02)
    rep = Replay([prepare_trial(log, list(params.actuators))], 2.0)
    S = rep.free_guess()
    full = rep.predict([params], [S], fit_only=True)[0]
    segs = np.array([1, rep.n_seg - 1])
    base = np.full(len(rep.y), 7.0)
    part = rep.predict([params], [S], fit_only=True, segments=segs, base=base)[0]
    mine = np.isin(rep._gi, segs) & rep.fit_mask
    assert np.array_equal(part[mine], full[mine])
    assert np.all(part[~mine] == 7.0)


@pytest.mark.parametrize('depth_at', ['cb', 'port'])
def test_compiled_initial_states_match_the_numpy_observer_to_1e_12(depth_at):
    from lancelet_ros.ident.observe import Observer, initial_state_nb
    doc = lancelet_doc()
    doc['sensors']['gyro']['bias'] = [0.01, -0.02, 0.003]
    doc['sensors']['gyro']['scale_error'] = 0.01
    doc['sensors']['static_port']['bias'] = 35.0
    doc['sensors']['static_port']['scale_error'] = -0.002
    obs = Observer.from_params(vehicle_with(doc, {}), depth_at)
    rng = np.random.default_rng(3)
    values = rng.normal(size=(7, 10)) * [1.0, 0.5, 0.4, 3.0, 1.0, 0.1, 0.1, 0.3, 0.3, 0.3]
    levels = rng.uniform(-1.0, 1.0, size=(7, 4))
    ref = obs.initial_state(values, levels)
    fast = np.empty_like(ref)
    initial_state_nb(values, levels, obs.packed(), fast)
    assert np.max(np.abs(fast - ref)) < 1e-12
