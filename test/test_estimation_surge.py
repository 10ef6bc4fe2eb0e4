"""Surge model of the attitude aiding: thrust law, steady speed, sign, the plant, bad input."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from lancelet_ros.estimation.surge import SurgeModel
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.thrusters import inflow_coefficient, inflow_thrust, static_thrust

DT = 0.01


@pytest.fixture(scope='module')
def params():
    return load_vehicle('lancelet_4jet')


def test_thrust_is_the_model_law(params):
    # the float path equals model.thrusters' static curve and jet inflow law
    sm = SurgeModel(params)
    V, rho = params.environment.supply_voltage, params.fluid.density
    for i, t in enumerate(params.thrusters):
        rA = inflow_coefficient(t, rho)
        for s in np.linspace(-1.0, 1.0, 81):
            for u in (-0.6, 0.0, 0.4, 1.2):
                ref = inflow_thrust(static_thrust(t, s, V), u * t.direction[0], 1.0, rA)
                assert sm._thrust(i, s, u) == pytest.approx(ref, abs=1e-12)


def test_steady_speed_is_where_thrust_meets_drag(params):
    # duty 0.6 on every jet held 40 s with no pitot: u settles where X(u) = c u |u|, and
    # u_dot goes to zero (the model's own steady state, reached through the pump lag)
    sm = SurgeModel(params)
    sm.set_duty([0.6] * 4)
    for _ in range(int(40 / DT)):
        u, u_dot = sm.update(math.nan, DT)

    def thrust(v):
        return sum(sm._thrust(i, sm.level[i], v) * sm._thr[i][5] for i in range(4))

    u_ss = brentq(lambda v: thrust(v) - sm.drag * v * abs(v), 0.01, 5.0)
    assert u == pytest.approx(u_ss, rel=0.01)
    assert abs(u_dot) < 1e-3
    assert 0.3 < u_ss < 2.0                      # a plausible cruise for a 1.6 kg AUV


def test_reverse_thrust_gives_a_negative_speed_the_pitot_cannot(params):
    # the pitot reads |u| (here the truth's magnitude); the sign comes from the thrust
    sm = SurgeModel(params)
    sm.set_duty([-0.8] * 4)
    for _ in range(int(10 / DT)):
        u, _ = sm.update(abs(sm.observer.u_model), DT)
    assert u < -0.2
    assert sm.force < 0.0


def test_net_buoyancy_pushes_along_the_nose_when_pitched_up(params):
    sm = SurgeModel(params)
    _, u_dot = sm.update(math.nan, DT, up_x=1.0)            # nose straight up, jets off
    assert sm.net_buoyancy > 0.0                             # lancelet_4jet floats
    # (less the drag of the speed gained over the step)
    assert u_dot == pytest.approx(sm.net_buoyancy / sm.mass, rel=1e-4)


def test_surge_acceleration_follows_the_plant(params):
    # the onboard model against the plant it stands for, on the surge field trial: the
    # commanded duties, the pitot speed of the sensor chain, the truth's u_dot
    from lancelet_ros.bench.estimator import (
        aided_run,
        imu_readings,
        load_vehicle_dict,
        plant_trajectory,
    )
    traj = plant_trajectory('surge')
    d = imu_readings(traj, load_vehicle_dict('lancelet_4jet'), 0)
    d['params'] = params
    _, aid = aided_run(d)
    idx = np.searchsorted(traj['t'], d['t'])
    u_dot = traj['nu_dot'][idx, 0]
    err = aid['surge_accel'][1:] - u_dot[1:]
    assert np.sqrt(np.mean(err ** 2)) < 0.3 * np.sqrt(np.mean(u_dot ** 2))
    # (the first sample initialises the filter: it takes no aiding)
    assert np.isnan(aid['speed'][0])
    u_err = aid['speed'][1:] - traj['nu'][idx[1:], 0]
    assert np.sqrt(np.mean(u_err ** 2)) < 0.2                     # m/s


@pytest.mark.parametrize('duty', [[0.5, 0.5, 0.5], [0.5, np.nan, 0.5, 0.5]])
def test_bad_duty_raises_naming_it(params, duty):
    with pytest.raises(ValueError, match='duty'):
        SurgeModel(params).set_duty(duty)


def test_compiled_force_is_the_float_path(params):
    # SurgeModel's compiled thrust sum and its float loop over _thrust: the same speeds and
    # accelerations over random duties (both signs, the deadbands, saturation), two dt
    rng = np.random.default_rng(3)
    fast, ref = SurgeModel(params), SurgeModel(params, jit=False)
    for k in range(3000):
        if k % 7 == 0:
            d = rng.uniform(-1.2, 1.2, 4)
            d[rng.random(4) < 0.2] = 0.02          # inside a deadband
            fast.set_duty(d), ref.set_duty(d)
        dt = 0.01 if k < 2000 else 0.02
        pitot = math.nan if k % 50 < 10 else abs(ref.u) + 0.01 * rng.standard_normal()
        a, b = fast.update(pitot, dt, 0.1), ref.update(pitot, dt, 0.1)
        assert a == pytest.approx(b, rel=1e-12, abs=1e-12)
        assert fast.level == pytest.approx(ref.level, rel=1e-12, abs=1e-12)
