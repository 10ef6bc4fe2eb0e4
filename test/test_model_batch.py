"""Batch simulation equals one-by-one runs, with every per-vehicle parameter varied."""
import copy
import dataclasses
import os

import numpy as np
import pytest

from lancelet_ros.model.batch import Batch, simulate_batch
from lancelet_ros.model.params import VehicleFileError, load_vehicle, vehicle_from_dict
from lancelet_ros.model.vehicle import SimulationError, Vehicle
from lancelet_ros.paths import read_yaml

P4 = load_vehicle('lancelet_4jet')
LUMPED_ROV = os.path.join(os.path.dirname(__file__), 'fixtures', 'vehicles', 'lumped_rov.yaml')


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


def varied_lumped(doc: dict, rng, k: int):
    """A lumped vehicle that differs in every number an identification changes: the lumped
    terms, volume and height, coefficient overrides, mass, CG, inertia, thruster terms."""
    d = copy.deepcopy(doc)
    lu = d['lumped']
    lu['volume'] *= rng.uniform(0.95, 1.05)
    lu['height'] *= rng.uniform(0.8, 1.2)
    for key in ('added_mass', 'linear_damping', 'quadratic_damping'):
        lu[key] = [v * rng.uniform(0.5, 1.5) for v in lu[key]]
    d['coefficients'] = {'M_w': rng.normal(0, 0.05), 'Y_r': rng.normal(0, 0.1),
                         'N_uv': rng.normal(0, 0.3), 'Z_qdot': rng.normal(0, 0.005)}
    d['mass'] = {'m': 2.0 * rng.uniform(0.9, 1.1),
                 'r_G': [*rng.normal(0, 0.003, 2), -0.02 * rng.uniform(0.5, 1.5)],
                 'inertia': [v * rng.uniform(0.8, 1.2) for v in (0.012, 0.018, 0.020)],
                 'buoyancy_offset': rng.normal(0, 0.1)}
    d['hydrodynamics'] = {'scales': {'drag': rng.uniform(0.7, 1.3),
                                     'added_mass': rng.uniform(0.8, 1.2)}}
    th = d['thrusters']
    th['defaults'] = {**th['defaults'], 'time_constant': 0.0 if k % 3 == 2 else
                      rng.uniform(0.05, 0.3), 'deadband': rng.uniform(0.02, 0.1)}
    th['units'] = [{**u, 'gain': rng.uniform(0.7, 1.1)} for u in th['units']]
    return vehicle_from_dict(d, f'lumped[{k}]')


def test_lumped_batch_equals_one_by_one_at_the_surface_and_below():
    rng = np.random.default_rng(8)
    doc = read_yaml(LUMPED_ROV, 'vehicle file', VehicleFileError)
    N, steps, dt = 10, 500, 0.01
    plist = [varied_lumped(doc, rng, k) for k in range(N)]
    t = np.arange(steps) * dt
    U = np.stack([np.stack([0.5 * np.sin(0.8 * t + k + 2 * i) for i in range(4)], axis=1)
                  for k in range(N)])
    v0 = Vehicle(plist[0])
    # half start floating at the surface, half deep
    X0 = np.stack([v0.initial_state(position=(0.0, 0.0, 0.0 if k % 2 else -3.0),
                                    rpy=rng.normal(0, 0.3, 3), nu=rng.normal(0, 0.2, 6))
                   for k in range(N)])
    X = simulate_batch(plist, X0, U, dt)
    for k, p in enumerate(plist):
        one = Vehicle(p).simulate(X0[k], U[k], dt).x
        assert np.max(np.abs(X[k] - one)) <= 1e-12
    assert np.ptp(X[:, -1, 9]) > 0.02 and np.ptp(X[:, -1, 12]) > 0.02


def test_hull_batch_with_different_coefficient_overrides_equals_one_by_one():
    rng = np.random.default_rng(9)
    plist = [P4.replace(coefficients={'Z_ww': -4.0 * rng.uniform(0.5, 2.0),
                                      'M_q': -0.01 * rng.uniform(0.0, 2.0),
                                      'N_uv': rng.normal(-1.1, 0.3),
                                      'Y_vdot': -1.9 * rng.uniform(0.8, 1.2)})
             for _ in range(6)]
    b = Batch(plist)
    U = np.tile([0.9, 0.5, 0.7, 0.3], (300, 1))
    x0 = b.vehicles[0].initial_state(position=(0.0, 0.0, -2.0), nu=(0.3, 0.05, 0, 0, 0, 0.1))
    X = b.simulate(x0, U, 0.01)
    for k, p in enumerate(plist):
        assert np.max(np.abs(X[k] - Vehicle(p).simulate(x0, U, 0.01).x)) <= 1e-12
    assert np.ptp(X[:, -1, 12]) > 1e-3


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
    lumped = load_vehicle(LUMPED_ROV)
    with pytest.raises(ValueError, match=r'params_list\[1\] is a lumped vehicle, '
                                         r'params_list\[0\] a hull one'):
        Batch([P4, lumped.replace(thrusters=P4.thrusters)])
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
