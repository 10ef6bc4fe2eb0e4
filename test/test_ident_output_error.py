"""Output-error identification: recovery, honest error bars, warnings, clear refusals."""
import numpy as np
import pytest
from _ident_fixtures import (
    LANCELET,
    lancelet_doc,
    sensor_logs,
    synthetic_log,
    zigzag_commands,
)

from lancelet_ros.ident.output_error import IdentificationError, identify
from lancelet_ros.ident.parameters import vehicle_with
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.trials.trial_csv import TrialLog

RESULT_KEYS = {'params', 'correlation', 'fit', 'validation', 'warnings', 'converged',
               'iterations'}


def _rel(res, truth):
    est = dict(zip(res.names, res.estimate))
    return {n: abs(est[n] - v) / abs(v) for n, v in truth.items()}


def test_perturbed_truth_is_recovered_within_5_percent_at_low_noise():
    doc = lancelet_doc()
    truth = {'hydrodynamics.scales.drag': 0.75, 'mass.buoyancy_offset': 0.08,
             'thrusters.units.jet3.gain': 0.85, 'mass.r_G.2': -0.0035}
    U = zigzag_commands(20.0, 50.0)
    log = synthetic_log(doc, truth, U, 0.02, noise=0.3, seed=1)
    val = synthetic_log(doc, truth, zigzag_commands(20.0, 50.0)[::-1].copy(), 0.02,
                        noise=0.3, seed=2, name='validation')
    res = identify(doc, [log], list(truth), source=LANCELET, validate=[val])
    assert res.converged
    assert max(_rel(res, truth).values()) < 0.05, _rel(res, truth)
    # the fit improves on the nominal one, on the training and on the held-out trial
    for fit in (res.fit, res.validation):
        assert fit['depth']['nrms_identified'] < 0.5 * fit['depth']['nrms_nominal']
        assert fit['q']['nrms_identified'] < fit['q']['nrms_nominal']
    assert set(res.to_json()) == RESULT_KEYS
    assert res.vehicle.hydro.drag_scale == pytest.approx(res.estimate[0])


def test_without_the_report_the_same_estimates_and_states_come_from_less_simulation():
    # a caller that compares models itself (gap.screen's refinement) leaves out the nominal
    # model's fit beside the estimate: nothing it is given changes
    doc = lancelet_doc()
    truth = {'hydrodynamics.scales.drag': 0.8, 'mass.buoyancy_offset': 0.05}
    log = synthetic_log(doc, truth, zigzag_commands(20.0, 50.0), 0.02, noise=0.3, seed=3)
    full = identify(doc, [log], list(truth), source=LANCELET, max_iterations=4)
    bare = identify(doc, [log], list(truth), source=LANCELET, max_iterations=4, report=False)
    assert np.array_equal(bare.estimate, full.estimate)
    assert np.array_equal(bare.stderr, full.stderr)
    assert np.array_equal(bare.states, full.states)
    assert bare.fit == {} and bare.traces == [] and full.fit
    assert bare.replays < full.replays


def test_effects_injected_by_lancelet_trial_are_identified_within_5_percent():
    """The full sensor chain of `lancelet trial --inject` (noise, biases, quantisation,
    50 Hz pressure ports, the onboard attitude filter), not the model's own channels."""
    from lancelet_ros.trials.runner import run_trial
    inject = {'hydrodynamics.scales.drag': (1.3, 'drag_scale=1.3'),
              'mass.buoyancy_offset': (-0.05, 'buoyancy_offset=-0.05'),
              'thrusters.defaults.time_constant': (0.25, 'thruster_lag=0.25'),
              'thrusters.units.jet2.gain': (0.8, 'thrust_loss:jet2=0.2')}
    r = run_trial(LANCELET, 'zigzag', duration=24.0, seed=5, rate=100.0,
                  inject=[s for _v, s in inject.values()])
    log = TrialLog(dict(r.trial), source='zigzag')
    res = identify(lancelet_doc(), [log], list(inject), source=LANCELET)
    rel = _rel(res, {n: v for n, (v, _s) in inject.items()})
    assert max(rel.values()) < 0.05, rel
    # the estimator's attitude is reported, not fitted; the raw sensor channels are
    assert 'pitch' in res.fit and 'pitch' not in res.noise_std
    assert set(res.noise_std) == {'depth', 'p', 'q', 'r', 'u', 'ax', 'ay', 'az'}


def test_over_50_noisy_trials_the_truth_is_within_3_standard_errors_90_percent():
    """Coverage: the Cramer-Rao error bars are honest. One plant run of 8 s under way, read
    through the vehicle's own sensor models with 50 noise seeds (the one slow test)."""
    doc = lancelet_doc()
    truth = {'hydrodynamics.scales.drag': 1.2, 'mass.buoyancy_offset': -0.04,
             'thrusters.defaults.time_constant': 0.2}
    U = np.array(zigzag_commands(20.0, 50.0)[150:550])
    params = vehicle_with(doc, truth)
    x0 = Vehicle(params).initial_state(position=(0.0, 0.0, -2.0), nu=[0.25, 0, 0, 0, 0, 0])
    z = []
    for log in sensor_logs(params, U, 0.02, range(100, 150), x0):
        res = identify(doc, [log], list(truth), source=LANCELET)
        z.append((res.estimate - np.array(list(truth.values()))) / res.stderr)
    z = np.array(z)
    share = np.mean(np.abs(z) < 3.0, axis=0)
    assert np.all(share >= 0.9), dict(zip(truth, share))
    # and not by being wide: the spread of the estimates matches the error bars
    assert np.all((np.std(z, axis=0) > 0.6) & (np.std(z, axis=0) < 1.5)), np.std(z, axis=0)


def test_a_weakly_excited_trial_warns_about_the_correlated_pair():
    """Sinking at its terminal speed, the hull shows its heave damping at one speed only:
    the linear Z_w and quadratic Z_ww terms are known as a sum there, not each (4.2's
    coupled coefficients). The fit must say so, with error bars to match."""
    doc = lancelet_doc()
    doc['mass']['buoyancy_offset'] = -0.3                  # 0.3 N heavy: it sinks
    truth = {'coefficients.Z_w': -0.5, 'coefficients.Z_ww': -15.0}
    log = synthetic_log(doc, truth, np.zeros((400, 4)), 0.02, noise=1.0, seed=3)
    res = identify(doc, [log], list(truth), source=LANCELET)
    pair = [w for w in res.warnings if 'correlated' in w]
    assert len(pair) == 1 and '`coefficients.Z_w`' in pair[0] \
        and '`coefficients.Z_ww`' in pair[0]
    assert res.correlation[0, 1] < -0.95
    # not confident nonsense: each is as uncertain as the data leave it, truth within 3 se
    z = (res.estimate - np.array(list(truth.values()))) / res.stderr
    assert np.all(np.abs(z) < 3.0), z
    assert res.stderr[0] > 0.1 * abs(truth['coefficients.Z_w'])


def test_a_parameter_the_trials_cannot_see_is_named_with_the_reason():
    doc = lancelet_doc()
    U = np.array(zigzag_commands(20.0, 50.0)[:300])
    U[:, 0] = 0.0                                          # jet1 never runs
    log = synthetic_log(doc, {}, U, 0.02, noise=1.0)
    with pytest.raises(IdentificationError) as err:
        identify(doc, [log], ['hydrodynamics.scales.drag', 'thrusters.units.jet1.gain'],
                 source=LANCELET)
    assert '`thrusters.units.jet1.gain` is not identifiable' in str(err.value)
    assert 'changes none of the fitted channels' in str(err.value)
    # thrust scales with gain (V / V_nom)^2: only the product can be known
    with pytest.raises(IdentificationError) as err:
        identify(doc, [log], ['thrusters.defaults.gain', 'environment.supply_voltage'],
                 source=LANCELET)
    assert 'not identifiable together' in str(err.value)
    assert '`thrusters.defaults.gain`' in str(err.value)
    assert '`environment.supply_voltage`' in str(err.value)


def test_a_trial_that_does_not_fit_the_vehicle_is_refused_by_name():
    doc = lancelet_doc()
    log = synthetic_log(doc, {}, np.full((100, 4), 0.2), 0.02)
    cols = dict(log.columns)
    del cols['cmd_jet3']
    with pytest.raises(ValueError, match='no command column for actuator.*cmd_jet3'):
        identify(doc, [TrialLog(cols, source='x.csv')], ['hydrodynamics.scales.drag'])
    with pytest.raises(ValueError, match='channel.*mx.*cannot fit|cannot fit channel'):
        identify(doc, [log], ['hydrodynamics.scales.drag'], channels=['mx'])


@pytest.mark.parametrize('current', [0.0, 0.3])
def test_the_state_sensitivities_taken_without_a_replay_are_the_finite_differences(current):
    # deep and without a current, a segment's initial depth and yaw offset their own
    # channel alone: the solver writes those columns down instead of replaying them. With
    # a current the heading matters (the flow turns with the hull), and yaw is differenced
    from lancelet_ros.ident.observe import STATE_KEYS
    from lancelet_ros.ident.output_error import _Problem, _Solver
    from lancelet_ros.ident.replay import Replay, prepare_trial
    doc = lancelet_doc()
    doc['environment']['current'] = [current, 0.0, 0.0]
    log = synthetic_log(doc, {}, zigzag_commands(12.0, 50.0), 0.02, noise=0.0, depth=3.0)
    params = vehicle_with(doc, {})
    rep = Replay([prepare_trial(log, list(params.actuators))], 4.0, STATE_KEYS,
                 fit_channels=['depth', 'yaw', 'p', 'q', 'r', 'u', 'ax', 'ay', 'az'])
    solver = _Solver(_Problem(doc, LANCELET, ['hydrodynamics.scales.drag'], rep, None),
                     False, {}, None, 1, 1e-3, 1e-2)
    theta = np.array([1.0])
    S = solver.guess
    e0 = solver.prob.residual(solver.prob.predict([theta], [S], fit_only=True)[0])
    exact = solver.exact_states(theta)
    yaw, depth = STATE_KEYS.index('yaw'), STATE_KEYS.index('depth')
    assert depth in exact and (yaw in exact) == (current == 0.0)
    Jx = solver.jacobian(theta, S, e0)[1]
    solver.exact_states = lambda theta: {}          # every column by finite differences
    Jx_fd = solver.jacobian(theta, S, e0)[1]
    for j in (yaw, depth):
        scale = float(np.max(np.abs(Jx_fd[:, j])))
        assert np.max(np.abs(Jx[:, j] - Jx_fd[:, j])) < 1e-4 * scale
    # the other columns are the same differences either way
    others = [j for j in range(len(STATE_KEYS)) if j not in (yaw, depth)]
    assert np.array_equal(Jx[:, others], Jx_fd[:, others])
    if current:
        # the premise fails in a current: yaw moves channels other than its own
        rows = solver.yaw_rows == 0.0
        assert np.max(np.abs(Jx_fd[rows, yaw])) > 1e-3
