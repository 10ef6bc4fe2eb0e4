"""Thruster law (dead zone, asymmetric reverse, lag, gain, voltage, inflow), allocation, inverse.

Expected values are worked by hand from the lancelet_4jet curves:
forward [[0.08, 0], [0.2, 0.05], [0.4, 0.22], [0.6, 0.48], [0.8, 0.80], [1.0, 1.15]] N,
reverse [[0.08, 0], [0.2, 0.03], [0.4, 0.13], [0.6, 0.29], [0.8, 0.48], [1.0, 0.69]] N,
dead zone 0.08, nozzle 2.8e-5 m^2, 7.4 V nominal, fresh water.
"""
import copy
import dataclasses
import math

import numpy as np
import pytest
import yaml

from lancelet_ros.model.params import VehicleFileError, load_vehicle, vehicle_from_dict
from lancelet_ros.model.thrusters import ThrusterSet, allocation_matrix
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.paths import vehicle_path

P = load_vehicle('lancelet_4jet')
STILL = np.zeros(6)


def with_thrusters(params, **changes):
    return params.replace(thrusters=tuple(dataclasses.replace(t, **changes)
                                          for t in params.thrusters))


def thrust(params, duty, nu_r=STILL):
    ts = ThrusterSet(params)
    return ts.thrust(np.full(ts.n, float(duty)), nu_r)[0]


def test_dead_zone_gives_no_thrust_and_thrust_starts_just_above_it():
    for d in (0.0, 0.05, 0.08, -0.08, -0.03):
        assert thrust(P, d) == 0.0
    assert 0.0 < thrust(P, 0.09) < 0.01
    assert -0.01 < thrust(P, -0.09) < 0.0


def test_curve_points_and_asymmetric_reverse():
    assert thrust(P, 0.6) == pytest.approx(0.48, rel=1e-12)
    assert thrust(P, 1.0) == pytest.approx(1.15, rel=1e-12)
    assert thrust(P, 0.5) == pytest.approx(0.35, rel=1e-12)       # halfway 0.22 .. 0.48
    assert thrust(P, -0.6) == pytest.approx(-0.29, rel=1e-12)
    assert thrust(P, -1.0) == pytest.approx(-0.69, rel=1e-12)
    for d in (0.2, 0.5, 0.9):
        assert abs(thrust(P, -d)) < 0.7 * thrust(P, d)         # reverse is the weaker side


def test_wider_dead_zone_remaps_the_curve_duty_axis():
    p = with_thrusters(P, deadband=0.2)
    assert thrust(p, 0.2) == 0.0
    assert thrust(p, 1.0) == pytest.approx(1.15, rel=1e-12)
    # duty 0.6 -> curve duty 0.08 + 0.4 * 0.92 / 0.8 = 0.54 -> 0.22 + 0.7 * 0.26 N
    assert thrust(p, 0.6) == pytest.approx(0.402, rel=1e-12)


def test_saturation_gain_and_supply_voltage():
    assert thrust(P, 1.7) == thrust(P, 1.0)
    assert thrust(P, -3.0) == thrust(P, -1.0)
    assert thrust(with_thrusters(P, gain=0.5), 0.8) == pytest.approx(0.40, rel=1e-12)
    low = P.replace(environment=dataclasses.replace(P.environment, supply_voltage=6.0))
    assert thrust(low, 0.8) == pytest.approx(0.80 * (6.0 / 7.4) ** 2, rel=1e-12)


def test_inflow_reduces_thrust_by_momentum_and_never_reverses_it():
    Vj = math.sqrt(1.15 / (1000.0 * 2.8e-5))                  # jet speed at full duty, m/s
    nu = np.array([0.5, 0, 0, 0, 0, 0])
    assert thrust(P, 1.0, nu) == pytest.approx(1000 * 2.8e-5 * Vj * (Vj - 0.5), rel=1e-12)
    assert thrust(P, 1.0, nu) < thrust(P, 1.0)
    assert thrust(P, 1.0, -nu) == thrust(P, 1.0)              # backing up: no gain
    assert thrust(P, 1.0, np.array([50.0, 0, 0, 0, 0, 0])) == 0.0
    # reversed jet moving backwards sees inflow along its own thrust
    assert -0.69 < thrust(P, -1.0, -nu) < 0.0
    # a yaw rate changes the axial inflow at off-axis jets: port jet (y = +0.03) sees
    # u_in = u - r y, so a positive r lowers its inflow and raises its thrust
    ts = ThrusterSet(P)
    T = ts.thrust(np.ones(4), np.array([0.5, 0, 0, 0, 0, 2.0]))
    assert T[1] > T[0] > T[3]


def test_lag_reaches_63_percent_at_the_time_constant():
    v = Vehicle(P)
    tau = P.thrusters[0].time_constant
    dt = 1e-3
    steps = round(tau / dt)
    U = np.tile([0.8, 0.8, 0.8, 0.8], (steps, 1))
    tr = v.simulate(v.initial_state(), U, dt)
    assert tr.x[-1, 13] == pytest.approx(0.8 * (1.0 - math.exp(-1.0)), rel=1e-6)
    # without lag the level is the clipped duty at once
    v0 = Vehicle(with_thrusters(P, time_constant=0.0))
    tr0 = v0.simulate(v0.initial_state(), np.tile([1.4, 0.5, -0.2, 0.0], (3, 1)), dt)
    assert np.array_equal(tr0.x[1, 13:], [1.0, 0.5, -0.2, 0.0])
    assert tr0.thrust[0, 0] == pytest.approx(1.15, rel=1e-12)


def test_allocation_matrix_columns():
    B = allocation_matrix(P.thrusters)
    # jet1 on top (z = +0.03) pushing +x: moment r x d = (0, 0.03, 0); jet2 on the port side
    # (y = +0.03): (0, 0, -0.03)
    assert np.allclose(B[:, 0], [1, 0, 0, 0, 0.03, 0], atol=1e-15)
    assert np.allclose(B[:, 1], [1, 0, 0, 0, 0, -0.03], atol=1e-15)
    assert np.allclose(B[:, 2], [1, 0, 0, 0, -0.03, 0], atol=1e-15)
    assert np.allclose(B[:, 3], [1, 0, 0, 0, 0, 0.03], atol=1e-15)
    p = with_thrusters(P, reaction_torque=0.01)
    assert np.allclose(allocation_matrix(p.thrusters)[3], 0.01)


def test_inverse_curve_round_trip():
    for params in (P, with_thrusters(P, deadband=0.15, gain=0.8)):
        ts = ThrusterSet(params)
        for duty in (0.17, 0.3, 0.55, 0.97, -0.17, -0.5, -0.99):
            for u_in in (0.0, 0.4):
                nu_r = np.array([u_in, 0, 0, 0, 0, 0])
                T = ts.thrust(np.full(4, duty), nu_r)
                assert np.all(T != 0.0)
                assert np.allclose(ts.duty_for_thrust(T, u_in), duty, atol=1e-12)
    ts = ThrusterSet(P)
    assert np.array_equal(ts.duty_for_thrust(np.zeros(4)), np.zeros(4))
    assert np.allclose(ts.duty_for_thrust([5.0, -5.0, 1.15, -0.69]), [1, -1, 1, -1], atol=1e-12)
    with pytest.raises(ValueError, match='finite'):
        ts.duty_for_thrust([np.nan, 0, 0, 0])


@pytest.mark.parametrize('key, value, words', [
    ('deadband', 1.2, 'deadband'),
    ('direction', [1.0, 1.0, 0.0], 'unit vector'),
    ('time_constant', -0.1, 'time_constant'),
    ('gain', 3.0, 'gain'),
    ('nozzle_area', 0.0, 'nozzle_area'),
    ('curve', {'forward': [[0.1, 0.5], [1.0, 0.2]], 'reverse': [[0.1, 0.0], [1.0, 0.5]]},
     'never fall'),
    ('curve', {'forward': [[0.1, 0.0], [1.5, 0.2]], 'reverse': [[0.1, 0.0], [1.0, 0.5]]},
     'duty values'),
])
def test_bad_thruster_values_are_named(key, value, words):
    with open(vehicle_path('lancelet_4jet')) as f:
        doc = yaml.safe_load(f)
    bad = copy.deepcopy(doc)
    bad['thrusters']['units'][2][key] = value
    with pytest.raises(VehicleFileError, match=words) as e:
        vehicle_from_dict(bad, source='test.yaml')
    assert 'thrusters.units[2]' in str(e.value) and 'test.yaml' in str(e.value)
