"""Offline trials on the real plant and sensor models: injections change what they should and
nothing else, seeds reproduce, and the thesis's field trials do what the thesis describes."""
import math
import os

import numpy as np
import pytest

from lancelet_ros.control.maneuvers import UserManeuver
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.trials.runner import run_trial, write_trial
from lancelet_ros.trials.trial_csv import read_trial_csv, read_truth_csv


@pytest.fixture(scope='module')
def p4():
    return load_vehicle('lancelet_4jet')


def _idle(p, duration=6.0):
    """All thrusters off: the vehicle moves under its net buoyancy alone."""
    return UserManeuver(p, {'steps': [{'t': 0, 'cmd': {}}], 'duration': duration}, 'idle')


def test_positive_buoyancy_offset_rises(p4):
    nominal = run_trial(p4, _idle(p4), seed=3)
    lifted = run_trial(p4, _idle(p4), seed=3, inject=['buoyancy_offset=1.0'])
    d0, d1 = nominal.truth['depth'], lifted.truth['depth']
    t = lifted.truth['t']
    assert d1[-1] < d1[0] - 0.3, 'a net 1 N upward push should lift the vehicle'
    assert d1[-1] < d0[-1] - 0.3
    # early on, before drag builds up, the extra 1 N accelerates mass plus heave added mass
    # (at most about the displaced mass of a slender body): 0.5 a t^2 with a in
    # [1 N / (m + 1.5 m_displaced), 1 N / m]
    i = np.searchsorted(t, 0.3)
    m = p4.mass.m
    lo, hi = 0.5 * 1.0 / (m + 1.5 * m) * t[i] ** 2, 0.5 * 1.0 / m * t[i] ** 2
    assert lo < d0[i] - d1[i] < hi


def test_sensor_bias_shifts_only_the_measurement(p4):
    a = run_trial(p4, 'surge', duration=6.0, seed=7)
    b = run_trial(p4, 'surge', duration=6.0, seed=7, inject=['sensor_bias:depth=0.02'])
    np.testing.assert_allclose(b.trial['depth'] - a.trial['depth'], 0.02, atol=1e-12)
    for c in a.truth:
        np.testing.assert_array_equal(a.truth[c], b.truth[c])
    for c in a.trial:
        if c != 'depth':
            np.testing.assert_array_equal(a.trial[c], b.trial[c])


def test_attitude_channels_come_from_the_onboard_estimator(p4):
    # the complementary filter over the trial's own IMU readings: within the estimator's
    # benchmark bounds (1, 1, 3 deg RMS) of the truth, and not the truth itself
    r = run_trial(p4, 'zigzag', duration=40.0, seed=4)
    for name, bound in (('roll', 1.0), ('pitch', 1.0), ('yaw', 3.0)):
        e = np.angle(np.exp(1j * (r.trial[name] - r.truth[name])))
        rms = math.degrees(math.sqrt(np.mean(e ** 2)))
        assert 0.01 < rms < bound, (name, rms)


def test_sensor_latency_delays_the_channel(p4):
    a = run_trial(p4, 'turn_in_place', duration=6.0, seed=2)
    b = run_trial(p4, 'turn_in_place', duration=6.0, seed=2,
                  inject=['sensor_latency:r=0.1'])
    # 0.1 s at 50 Hz is five rows
    np.testing.assert_allclose(b.trial['r'][5:], a.trial['r'][:-5], atol=1e-12)
    assert not np.allclose(b.trial['r'], a.trial['r'])


def test_same_seed_same_files_other_seed_other_noise(p4, tmp_path):
    outs = []
    for k, seed in enumerate((5, 5, 6)):
        r = run_trial(p4, 'surge', duration=4.0, seed=seed)
        d = str(tmp_path / f'run{k}')
        write_trial(r, d, plot=False)
        outs.append(d)

    def data(d, name):
        with open(os.path.join(d, name), 'rb') as f:
            return f.read()
    assert data(outs[0], 'trial.csv') == data(outs[1], 'trial.csv')
    assert data(outs[0], 'truth.csv') == data(outs[1], 'truth.csv')
    assert data(outs[0], 'trial.csv') != data(outs[2], 'trial.csv')
    # the noise is what changes: the truth does not depend on the sensor seed
    assert data(outs[0], 'truth.csv') == data(outs[2], 'truth.csv')
    a, c = read_trial_csv(os.path.join(outs[0], 'trial.csv')), \
        read_trial_csv(os.path.join(outs[2], 'trial.csv'))
    assert np.std(a['q'] - c['q']) > 1e-5


def test_written_files_have_the_design_columns(p4, tmp_path):
    equal = UserManeuver(p4, {'steps': [{'t': 0, 'cmd': {j: 0.5 for j in p4.actuators}}],
                              'duration': 2.0}, 'equal')
    r = run_trial(p4, equal, seed=0, inject=['thrust_loss:jet2=0.5'])
    paths = write_trial(r, str(tmp_path / 'out'))
    log = read_trial_csv(paths['trial'])
    assert log.actuators == ['jet1', 'jet2', 'jet3', 'jet4']
    assert np.allclose(np.diff(log.t), 0.02)
    truth = read_truth_csv(paths['truth'])
    assert [c for c in truth.names if c.startswith('thrust_')] == [
        'thrust_jet1', 'thrust_jet2', 'thrust_jet3', 'thrust_jet4']
    assert os.path.getsize(paths['png']) > 10000
    # equal duties; the jet that lost half its thrust gives about half (inflow aside)
    k = np.searchsorted(truth.t, 0.8)
    assert log['cmd_jet2'][k] == log['cmd_jet4'][k] == 0.5
    assert truth['thrust_jet2'][k] / truth['thrust_jet4'][k] == pytest.approx(0.5, abs=0.1)


def test_pitch_in_place_reaches_vertical_and_surfaces(p4):
    r = run_trial(p4, 'pitch_in_place', seed=1)
    tr = r.truth
    # nose up is negative pitch in FLU/ENU (ZYX): vertical means pitch near -90 degrees
    elevation = np.degrees(np.arcsin(np.clip(2 * (tr['qx'] * tr['qz'] - tr['qw'] * tr['qy']),
                                             -1, 1)))
    assert elevation.max() > 80.0
    assert np.degrees(tr['pitch']).min() < -80.0
    assert abs(tr['depth'][-1]) < 0.1, 'the trial should end at the surface'
    assert tr['depth'][0] - tr['depth'][-1] > 1.5


def test_turn_in_place_turns_180_without_drifting(p4):
    r = run_trial(p4, 'turn_in_place', seed=1)
    tr = r.truth
    turn = np.degrees(np.unwrap(tr['yaw']))
    assert abs(abs(turn[-1] - turn[0]) - 180.0) < 15.0
    drift = math.hypot(tr['x'][-1] - tr['x'][0], tr['y'][-1] - tr['y'][0])
    assert drift < p4.hull.length, f'drifted {drift:.2f} m'
    assert np.max(np.abs(tr['u'])) < 0.1    # zero forward speed: it turns, not drives


def test_surge_accelerates_then_decelerates(p4):
    r = run_trial(p4, 'surge', seed=1)
    tr = r.truth
    u, t = tr['u'], tr['t']
    k = int(np.argmax(u))
    assert u[k] > 0.3, 'all jets forward should get the vehicle going'
    assert 2.0 < t[k] < r.meta['duration']
    assert np.all(np.diff(u[(t > 1.5) & (t < t[k] - 0.5)]) > -1e-3)   # accelerating
    assert abs(u[-1]) < 0.2 * u[k]                                      # then stopped
    assert np.degrees(np.max(np.abs(tr['pitch']))) < 60.0, 'it must not tumble'


@pytest.mark.parametrize('vehicle', ['lancelet_4jet', 'lancelet_3jet', 'remus100'])
def test_dive_goes_down_and_stays_down(vehicle):
    r = run_trial(vehicle, 'dive', seed=1)
    tr, t = r.truth, r.truth['t']
    start = tr['depth'][0]
    assert tr['depth'].max() > start + 1.5 - 0.25, 'reaches the target 1.5 m below the start'
    hold = (t > 12.0) & (t < 0.8 * r.meta['duration'])
    assert tr['depth'][hold].min() > start + 0.5, 'and stays down while thrusting'
    assert np.degrees(np.abs(tr['pitch'])).max() < 80.0, 'without tumbling'
