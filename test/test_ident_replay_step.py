"""The replay's integration step (ident/replay.py DEFAULT_MAX_DT): a log is integrated at its own
step when that is fine enough, and then its replay is what a much finer step gives, far inside
the gap between model and data that identification and the diagnosis work on. The work counter
that says how many replays of a trial a call's simulation amounts to. And the supply voltage
a log carries, which the thrust follows."""
from __future__ import annotations

import os

import numpy as np
import pytest

from lancelet_ros.ident.replay import Replay, intervals_replayed, prepare_trial
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.paths import config_path
from lancelet_ros.trials.reader import read_trial

DATA = os.path.join(os.path.dirname(__file__), 'data', 'haizhe')


@pytest.mark.parametrize('name', ['Normal_5.csv', 'PropellerDamage_bad_185.csv'])
def test_a_20hz_log_replayed_at_its_own_step_matches_a_six_times_finer_replay(name):
    params = load_vehicle('haizhe')
    log = read_trial(os.path.join(DATA, name), config_path('trials', 'haizhe.yaml'))
    trial = prepare_trial(log, [t.name for t in params.thrusters])
    coarse = Replay([trial], free_states=('u', 'v', 'w'))
    fine = Replay([trial], free_states=('u', 'v', 'w'), max_dt=trial.dt / 6)
    assert (coarse.substeps, fine.substeps) == (1, 6)
    # the same initial states (the free ones as guessed), so only the step differs
    y_coarse = coarse.predict([params], [coarse.free_guess()])[0]
    y_fine = fine.predict([params], [fine.free_guess()])[0]
    step_error = coarse.split(y_coarse - y_fine)[0]
    residual = fine.split(fine.y - y_fine)[0]
    assert len(step_error) >= 8
    for channel, (_, d) in step_error.items():
        rms_step = np.sqrt(np.mean(d ** 2))
        rms_gap = np.sqrt(np.mean(residual[channel][1] ** 2))
        assert rms_step < 1e-3 * rms_gap, (channel, rms_step, rms_gap)


def test_the_work_counter_counts_every_parameter_sets_intervals():
    params = load_vehicle('haizhe')
    log = read_trial(os.path.join(DATA, 'Normal_5.csv'), config_path('trials', 'haizhe.yaml'))
    trial = prepare_trial(log, [t.name for t in params.thrusters])
    rep = Replay([trial], 2.0, free_states=('u', 'v', 'w'))
    whole = sum(s.k1 - s.k0 for s in rep.segs)
    assert whole == len(trial.t) - 1                 # the segments tile the trial
    S = rep.free_guess()
    n0 = intervals_replayed()
    rep.predict([params] * 3, [S] * 3)               # three parameter sets: three replays
    assert intervals_replayed() - n0 == 3 * whole
    n1 = intervals_replayed()
    rep.predict([params] * 2, [S] * 2, segments=np.array([1]))    # one segment of each
    rep.states(params, S)                                          # and one replay
    first = rep.segs[1].k1 - rep.segs[1].k0
    assert intervals_replayed() - n1 == 2 * first + whole


def test_a_logged_supply_voltage_drives_the_thrust_as_the_vehicle_files_would():
    # thrust scales with the square of the supply voltage (thrusters.static_thrust): a log
    # taken at 0.9 of the file's voltage replays as the vehicle file set to that voltage
    # does, and a log without the column as the file says
    import copy

    from lancelet_ros.model.params import vehicle_from_dict
    from lancelet_ros.paths import read_yaml, vehicle_path
    doc = read_yaml(vehicle_path('haizhe'), 'vehicle file')
    params = vehicle_from_dict(doc, 'haizhe')
    low = copy.deepcopy(doc)
    low['environment']['supply_voltage'] = 0.9 * params.environment.supply_voltage
    params_low = vehicle_from_dict(low, 'haizhe at 0.9 V')
    log = read_trial(os.path.join(DATA, 'Normal_5.csv'), config_path('trials', 'haizhe.yaml'))
    trial = prepare_trial(log, [t.name for t in params.thrusters])
    assert trial.supply is not None and np.all(trial.supply > 11.0)     # the logged volts
    trial.supply = np.full(len(trial.t), params_low.environment.supply_voltage)
    logged = Replay([trial], free_states=('u', 'v', 'w'))
    trial_unlogged = copy.copy(trial)
    trial_unlogged.supply = None
    unlogged = Replay([trial_unlogged], free_states=('u', 'v', 'w'))
    S = logged.free_guess()
    y_logged = logged.predict([params], [S])[0]
    np.testing.assert_allclose(y_logged, unlogged.predict([params_low], [S])[0],
                               rtol=1e-9, atol=1e-12)
    # and the voltage matters: at the file's voltage the vehicle dives otherwise
    y_file = unlogged.predict([params], [S])[0]
    depth = logged.slices['depth']
    assert np.max(np.abs(y_logged[depth] - y_file[depth])) > 0.01


def test_a_log_starts_with_its_thrusters_at_rest_as_the_plant_does():
    # a turn in place commands its side jets from the first sample; the plant starts them from
    # rest, and the replay's lag states (every segment's initial thruster levels) must be the
    # plant's, not levels already settled at that first command
    from lancelet_ros.ident.replay import thruster_levels
    from lancelet_ros.model.vehicle import Vehicle
    vehicle = Vehicle(load_vehicle('lancelet_4jet'))
    taus = vehicle.thrusters.time_constant
    dt, sub = 0.02, 4
    U = np.zeros((100, vehicle.n_u))
    U[:60, 1], U[:60, 3] = -1.0, 0.73                       # from t = 0, then off
    x = vehicle.simulate(vehicle.initial_state(position=(0.0, 0.0, -2.0)),
                         np.repeat(U[:-1], sub, axis=0), dt / sub).x[::sub]
    levels = thruster_levels(U, taus, dt, sub)
    np.testing.assert_allclose(levels, x[:, 13:], atol=1e-12)
    assert levels[0, 1] == 0.0 and levels[7, 1] < -0.6      # rising over ~3 time constants


def test_rows_of_several_vehicles_replay_as_each_vehicle_alone_shared_batch_or_not():
    # simulate_rows stacks the vehicles of one geometry into one kernel call and runs a
    # vehicle of another hull in a call of its own: either way a row is its own vehicle's
    # trajectory, with its own thrust factor (the logged supply voltage's)
    import dataclasses

    from lancelet_ros.ident.replay import simulate_rows
    from lancelet_ros.model.batch import Batch
    p = load_vehicle('lancelet_4jet')
    heavier = dataclasses.replace(p, mass=dataclasses.replace(p.mass, m=p.mass.m * 1.1))
    longer = dataclasses.replace(p, hull=dataclasses.replace(p.hull, b=p.hull.b * 1.2))
    rng = np.random.default_rng(4)
    x0 = np.zeros(13 + len(p.thrusters))
    x0[3], x0[7] = 1.0, 0.4
    U = rng.uniform(0.0, 0.6, (6, 50, len(p.thrusters)))
    which = np.array([0, 1, 0, 1, 0, 1])
    scale = np.array([1.0, 1.0, 0.8, 1.0, 1.0, 1.2])
    for params in ([p, heavier], [p, longer]):
        X = simulate_rows(params, which, np.tile(x0, (6, 1)), U, 0.02, scale)
        for row, k in enumerate(which):
            gain = scale[row]
            alone = dataclasses.replace(params[k], thrusters=tuple(
                dataclasses.replace(t, gain=t.gain * gain) for t in params[k].thrusters))
            expect = Batch([alone]).simulate(x0, U[row], 0.02)[0]
            np.testing.assert_allclose(X[row], expect, rtol=1e-12, atol=1e-12)
        assert not np.allclose(X[0], X[1])   # the two vehicles do differ
