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


REMUS = load_vehicle('remus100')


def test_propeller_thrust_falls_linearly_with_advance_speed():
    """K_T linear in J: at full duty T = F_max (1 - u / V_max), by hand from the file's numbers
    (20 N static, zero_thrust_speed V_max); at a level giving F0, zero thrust at
    V_max sqrt(F0 / F_max) (the propeller turns at sqrt(F0 / F_max) of full speed)."""
    prop = REMUS.thrusters[0]
    F_max, V_max = prop.max_thrust, prop.zero_thrust_speed
    for u in (0.0, 0.5, 1.0, 1.5):
        assert thrust(REMUS, 1.0, np.array([u, 0, 0, 0, 0, 0])) == pytest.approx(
            F_max * (1.0 - u / V_max), rel=1e-12)
    assert thrust(REMUS, 1.0, np.array([V_max + 0.3, 0, 0, 0, 0, 0])) == 0.0  # never reverses
    F0 = thrust(REMUS, 0.6)
    V0 = V_max * math.sqrt(F0 / F_max)
    assert thrust(REMUS, 0.6, np.array([0.5 * V0, 0, 0, 0, 0, 0])) == pytest.approx(0.5 * F0)
    # the inverse law returns the duty that gives a thrust at a given inflow
    ts = ThrusterSet(REMUS)
    d = ts.duty_for_thrust(np.array([2.0]), u_in=1.0)
    assert ts.thrust(d, np.array([1.0, 0, 0, 0, 0, 0]))[0] == pytest.approx(2.0, rel=1e-9)
    # jets keep the momentum law: the lancelet's jet at 1 m/s, by hand from its nozzle area
    jet = P.thrusters[0]
    Vj = math.sqrt(jet.max_thrust / (P.fluid.density * jet.nozzle_area))
    assert thrust(P, 1.0, np.array([1.0, 0, 0, 0, 0, 0])) == pytest.approx(
        P.fluid.density * jet.nozzle_area * Vj * (Vj - 1.0), rel=1e-12)


def test_remus_cruises_at_prestero_speed_at_full_duty():
    """Full duty, level and neutral: the steady speed is Prestero's 1.5 m/s cruise (5 %), and
    the thrust there is the axial drag from Myring's formula and the fins' profile drag.

    (Prestero's X_prop = 9.25 N cannot be the thrust at a 1.5 m/s steady state with his own
    X_uu = -1.62 kg/m, which is 3.65 N of drag; the drag balance is what a steady state is.)
    """
    from test_model_physics import myring_X_uu
    p = REMUS.replace(mass=dataclasses.replace(REMUS.mass, buoyancy=REMUS.mass.m * 9.81,
                                               buoyancy_offset=0.0))
    v = Vehicle(p)
    U = np.zeros((6000, v.n_u))
    U[:, 0] = 1.0
    tr = v.simulate(v.initial_state(position=(0.0, 0.0, -50.0)), U, 0.01)       # 60 s
    u = tr.x[-1, 7]
    assert abs(tr.nu_dot[-1, 0]) < 1e-5
    assert u == pytest.approx(1.5, rel=0.05)
    C_ss = p.hydro.C_ss
    drag = -(myring_X_uu(p, C_ss) - sum(0.5 * p.fluid.density * f.area * f.C_D0
                                         for f in p.appendages)) * u * u
    assert tr.thrust[-1, 0] == pytest.approx(drag, rel=0.01)
    assert tr.thrust[-1, 0] == pytest.approx(3.65, rel=0.10)


def test_propeller_needs_its_zero_thrust_speed_and_jets_refuse_it():
    with open(vehicle_path('remus100')) as f:
        doc = yaml.safe_load(f)
    bad = copy.deepcopy(doc)
    del bad['thrusters']['units'][0]['zero_thrust_speed']
    with pytest.raises(VehicleFileError, match=r'units\[0\].zero_thrust_speed. is missing'):
        vehicle_from_dict(bad, source='test.yaml')
    bad['thrusters']['units'][0]['zero_thrust_speed'] = -1.0
    with pytest.raises(VehicleFileError, match='zero_thrust_speed'):
        vehicle_from_dict(bad, source='test.yaml')
    with open(vehicle_path('lancelet_4jet')) as f:
        doc = yaml.safe_load(f)
    doc['thrusters']['units'][1]['zero_thrust_speed'] = 2.0
    with pytest.raises(VehicleFileError, match='propellers only'):
        vehicle_from_dict(doc, source='test.yaml')


def _float_bits(values) -> bytes:
    return np.asarray(values, dtype=float).tobytes()


def test_interp_in_floats_is_np_interp_bit_for_bit():
    from lancelet_ros.model.thrusters import _interp
    rng = np.random.default_rng(0)
    xp = np.sort(rng.uniform(0.0, 1.0, 9))
    fp = rng.normal(size=9)
    xs = list(rng.uniform(-0.2, 1.2, 5000)) + list(xp) + [math.nan, -math.inf, math.inf]
    for x in xs:
        assert _float_bits([_interp(float(x), xp.tolist(), fp.tolist())]) == \
            _float_bits([np.interp(x, xp, fp)])


@pytest.mark.parametrize('name', ['lancelet_4jet', 'lancelet_3jet', 'remus100'])
def test_pump_readings_in_floats_are_pump_readings_bit_for_bit(name):
    from lancelet_ros.model.thrusters import PumpReadings, pump_readings
    p = load_vehicle(name)
    fast = PumpReadings(p, 10000.0, 0.3)
    n = len(p.thrusters)
    rng = np.random.default_rng(1)
    for k in range(3000):
        level = rng.uniform(-1.2, 1.2, n)
        if k % 5 == 0:            # the curve's knots, the dead band, saturation, zero
            level[rng.integers(n)] = rng.choice([0.0, 1.0, -1.0, p.thrusters[0].deadband])
        speed, current = pump_readings(p, level, 10000.0, 0.3)
        got = fast(level.tolist())
        assert _float_bits(got[0]) == _float_bits(speed)
        assert _float_bits(got[1]) == _float_bits(current)


def _duty_for_thrust_reference(ts: ThrusterSet, T, u_in):
    """duty_for_thrust as it was written on the arrays (the float lists follow it)."""
    from lancelet_ros.model.thrusters import _invert_monotone
    T = np.broadcast_to(np.asarray(T, dtype=float), (ts.n,))
    u_in = np.broadcast_to(np.asarray(u_in, dtype=float), (ts.n,))
    out = np.zeros(ts.n)
    for i, t in enumerate(ts.thrusters):
        if T[i] == 0.0:
            continue
        sign = 1.0 if T[i] > 0.0 else -1.0
        rA = ts.rA[i]
        u = max(sign * u_in[i], 0.0)
        Vj = 0.5 * (u + np.sqrt(u * u + 4.0 * abs(T[i]) / rA))
        F0 = rA * Vj * Vj
        scale = t.gain * (ts.supply_voltage / t.nominal_voltage) ** 2
        curve = t.curve_forward if sign > 0.0 else t.curve_reverse
        if scale <= 0.0 or F0 >= curve[-1, 1] * scale:
            c = float(curve[-1, 0])
        else:
            c = _invert_monotone(curve, F0 / scale)
        d0 = curve[0, 0]
        out[i] = sign * (t.deadband + (c - d0) * (1.0 - t.deadband) / (1.0 - d0))
    return out


@pytest.mark.parametrize('name', ['lancelet_4jet', 'lancelet_3jet', 'remus100'])
def test_duty_for_thrust_in_floats_is_the_array_form_bit_for_bit(name):
    ts = ThrusterSet(load_vehicle(name))
    rng = np.random.default_rng(2)
    for k in range(3000):
        T = rng.normal(0.0, 2.0, ts.n) * (50.0 if k % 7 == 0 else 1.0)   # beyond reach too
        if k % 5 == 0:
            T[rng.integers(ts.n)] = 0.0
        u = rng.normal(0.0, 0.5, ts.n) if k % 3 else 0.0
        assert _float_bits(ts.duty_for_thrust(T, u)) == \
            _float_bits(_duty_for_thrust_reference(ts, T, u))
    with pytest.raises(ValueError, match='finite'):
        ts.duty_for_thrust(np.full(ts.n, np.nan))
