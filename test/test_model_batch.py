"""Batch simulation equals one-by-one runs, with every per-vehicle parameter varied."""
import dataclasses

import numpy as np
import pytest

from lancelet_ros.model.batch import Batch, simulate_batch
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import SimulationError, Vehicle

P4 = load_vehicle('lancelet_4jet')


def varied(params, rng, k):
    """A parameter set that differs in everything a candidate effect can change."""
    th = tuple(dataclasses.replace(t, gain=rng.uniform(0.6, 1.1),
                                   time_constant=0.0 if k % 4 == 3 else rng.uniform(0.05, 0.4),
                                   deadband=rng.uniform(0.02, 0.2),
                                   curve_forward=t.curve_forward * [1.0, rng.uniform(0.8, 1.2)])
               for t in params.thrusters)
    return params.replace(
        thrusters=th,
        mass=dataclasses.replace(params.mass, buoyancy_offset=rng.normal(0, 0.1),
                                 r_G=params.mass.r_G + rng.normal(0, 0.002, 3)),
        hydro=dataclasses.replace(params.hydro, drag_scale=rng.uniform(0.5, 1.5),
                                  added_mass_scale=rng.uniform(0.8, 1.2)),
        environment=dataclasses.replace(params.environment,
                                        current=rng.normal(0, 0.1, 3),
                                        supply_voltage=rng.uniform(6.5, 8.0)))


def test_batch_equals_one_by_one():
    rng = np.random.default_rng(3)
    N, steps, dt = 12, 400, 0.01
    plist = [varied(P4, rng, k) for k in range(N)]
    t = np.arange(steps) * dt
    U = np.stack([np.stack([0.6 + 0.4 * np.sin(0.9 * t + k + i) for i in range(4)], axis=1)
                  for k in range(N)])
    v0 = Vehicle(plist[0])
    X0 = np.stack([v0.initial_state(position=rng.normal(size=3), rpy=rng.normal(0, 0.3, 3),
                                    nu=rng.normal(0, 0.2, 6)) for _ in range(N)])
    X = simulate_batch(plist, X0, U, dt)
    assert X.shape == (N, steps + 1, v0.n_state)
    for k, p in enumerate(plist):
        one = Vehicle(p).simulate(X0[k], U[k], dt).x
        assert np.max(np.abs(X[k] - one)) <= 1e-12
    # the parameter sets really do give different trajectories
    assert np.ptp(X[:, -1, 7]) > 0.05


def test_shared_input_and_initial_state_broadcast():
    plist = [P4, P4.replace(hydro=dataclasses.replace(P4.hydro, drag_scale=2.0))]
    b = Batch(plist)
    U = np.tile([0.8, 0.8, 0.8, 0.8], (300, 1))
    x0 = b.vehicles[0].initial_state()
    X = b.simulate(x0, U, 0.01)
    assert np.max(np.abs(X[0] - b.vehicles[0].simulate(x0, U, 0.01).x)) <= 1e-12
    assert X[1, 100, 7] < X[0, 100, 7] - 0.01             # more drag, slower at 1 s


def test_batch_errors_are_named():
    with pytest.raises(ValueError, match='at least one'):
        Batch([])
    remus = load_vehicle('remus100')
    with pytest.raises(ValueError, match=r'params_list\[1\] has actuators'):
        Batch([P4, remus])
    longer = P4.replace(hull=dataclasses.replace(P4.hull, b=P4.hull.b + 0.05))
    with pytest.raises(ValueError, match=r'params_list\[1\] has a different .*geometry'):
        Batch([P4, longer])
    b = Batch([P4, P4, P4])
    U = np.full((3, 50, 4), 0.5)
    U[2, 20, 1] = np.nan
    with pytest.raises(SimulationError, match=r'vehicle 2 of the batch.*t = 0\.2 s'):
        b.simulate(b.vehicles[0].initial_state(), U, 0.01)
    with pytest.raises(ValueError, match='U must have shape'):
        b.simulate(b.vehicles[0].initial_state(), np.zeros((50, 3)), 0.01)
    with pytest.raises(ValueError, match='x0 must have shape'):
        b.simulate(np.zeros((2, 17)), np.zeros((50, 4)), 0.01)
