"""config/vehicles/haizhe.yaml: it loads as a lumped vehicle, and driven with the reference trials'
collective step it does what the real Haizhe does (docs/haizhe.md has the numbers quoted here,
from the 146 reference/ Normal trials of Ji (2021), doi:10.17632/7rp2pmr6mx.1, CC BY 4.0)."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import load_vehicle, vehicle_from_dict
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.paths import vehicle_path

PWM_IDLE, PWM_FULL = 1100.0, 1900.0      # config/trials/haizhe.yaml's duty law
DT = 0.05                                # the logs' 20 Hz

# Reference trials stepped to 1186-1205 us (144 of 146), docs/haizhe.md "Dive":
# (mean, standard deviation over the trials)
DEPTH_1S = (0.169, 0.031)                # m, 1 s after the step
DEPTH_4S = (0.372, 0.056)                # m, 4 s after the step
DESCENT_2_5S = (0.059, 0.019)            # m/s, mean depth rate from 2 s to 5 s
YAW_RATE_SPIN = (-34.0, 6.8)             # deg/s, 5-9 s, the 87 trials that keep spinning
STEP_PWM = 1198.0                        # us, the reference trials' mean step
ROLL_CHANGE = (-0.75, 2.6)               # deg, mean over 3-9 s minus the trial's first row
PITCH_CHANGE = (0.6, 1.6)


def duty(pwm: float) -> float:
    return (pwm - PWM_IDLE) / (PWM_FULL - PWM_IDLE)


@pytest.fixture(scope='module')
def params():
    return load_vehicle('haizhe')


@pytest.fixture(scope='module')
def doc():
    with open(vehicle_path('haizhe')) as f:
        return yaml.safe_load(f)


def float_depth(p) -> float:
    """Depth of the CB when the vehicle floats at rest: the level prism holds W = f B."""
    v = Vehicle(p)
    return p.lumped.height * (v.W / v.B - 0.5)


def dive(p, pwm: float, t_end: float = 9.5, trim=(4.3, 0.5)):
    """(t, tared depth reading, trajectory) from rest at the surface, the step held from t = 0.

    The depth is what the Haizhe logs: the static port's reading with its bias, which tares it
    to 0 at the float (sensors.static_port.bias)."""
    v = Vehicle(p)
    x0 = v.initial_state(position=(0.0, 0.0, -float_depth(p)), rpy=np.radians([*trim, 0.0]))
    n = round(t_end / DT)
    tr = v.simulate(x0, np.full((n, 4), duty(pwm)), DT, steps=n)
    bias_m = p.sensors['static_port']['bias'] / (p.fluid.density * p.fluid.gravity)
    return tr.t, -tr.x[:, 2] + bias_m, tr


def at(t, y, s):
    return float(np.interp(s, t, y))


def test_loads_as_a_lumped_four_thruster_vehicle(params):
    assert params.kind == 'lumped'
    assert params.actuators == ['thr1', 'thr2', 'thr3', 'thr4']
    pos = np.array([t.position for t in params.thrusters])
    # a square about the CB: the four corners, equal arms, no net moment from a collective step
    assert np.allclose(np.abs(pos[:, :2]), pos[0, 0])
    assert np.allclose(pos.sum(axis=0), 0.0)
    # positive duty pushes down (the Haizhe dives on the step), all units alike
    for t in params.thrusters:
        assert np.allclose(t.direction, [0.0, 0.0, -1.0])
    v = Vehicle(params)
    assert v.B > v.W                      # it floats at rest


def test_identify_parameters_are_live_keys(doc):
    """Each dotted path of `identify:` names a number of the file (or the optional
    mass.buoyancy_offset), and changing it changes the loaded vehicle."""
    base = vehicle_from_dict(doc, 'haizhe.yaml')
    assert doc['identify'], 'haizhe.yaml lists its default calibration parameters'
    for path in doc['identify']:
        work = copy.deepcopy(doc)
        keys = path.split('.')
        node = work
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        last = int(keys[-1]) if isinstance(node, list) else keys[-1]
        if path == 'mass.buoyancy_offset':
            old = node.get(last, 0.0)
        else:
            old = node[last]
        assert isinstance(old, (int, float)) and not isinstance(old, bool), path
        node[last] = old * 0.9 - 1e-3 if old <= 0 else old * 1.1 + 1e-3
        changed = vehicle_from_dict(work, 'haizhe.yaml')
        assert repr(changed) != repr(base), f'{path} changes nothing in the loaded vehicle'


def test_floats_at_rest_with_the_depth_reading_tared(params):
    _t, depth, tr = dive(params, PWM_IDLE, t_end=5.0)
    # the logger reads 0 at the float and the idle vehicle stays there
    assert np.max(np.abs(depth)) < 0.005
    assert np.max(np.abs(tr.x[:, 7:13])) < 1e-3


def test_normal_step_dives_within_the_reference_spread(params):
    t, depth, _ = dive(params, STEP_PWM)
    for when, (mean, sd) in ((1.0, DEPTH_1S), (4.0, DEPTH_4S)):
        d = at(t, depth, when)
        assert abs(d - mean) < 2.0 * sd, f'depth {d:.3f} m at {when} s vs {mean} +- {sd}'
    rate = (at(t, depth, 5.0) - at(t, depth, 2.0)) / 3.0
    mean, sd = DESCENT_2_5S
    assert abs(rate - mean) < 2.0 * sd, f'descent {rate:.3f} m/s vs {mean} +- {sd}'
    # the free surface: it plunges while it pushes its emerged part under (0.2 m/s at 0.25 s in
    # the data), then descends at a few cm/s
    early = (at(t, depth, 0.75) - at(t, depth, 0.25)) / 0.5
    assert early > 2.0 * rate


def test_dive_rate_grows_with_the_step(params):
    rates = []
    for pwm in (1190.0, STEP_PWM, 1236.0):
        t, depth, _ = dive(params, pwm, t_end=4.0)
        rates.append(at(t, depth, 3.5) - at(t, depth, 1.5))
    assert rates[0] < rates[1] < rates[2]
    # the two 1236 us reference trials reach 0.78 m at 4 s (bottom or stop at ~0.85 m after)
    t, depth, _ = dive(params, 1236.0, t_end=4.0)
    assert 0.6 < at(t, depth, 3.5) < 0.9


def test_yaw_spin_has_the_sign_and_size_of_the_data(params):
    t, _, tr = dive(params, STEP_PWM)
    r = np.degrees(tr.x[:, 12])
    late = r[(t >= 5.0) & (t <= 9.0)].mean()
    mean, sd = YAW_RATE_SPIN
    assert late < 0.0                     # clockwise seen from above, as every reference trial
    assert abs(late - mean) < 2.0 * sd, f'yaw rate {late:.1f} deg/s vs {mean} +- {sd}'

    # under thrust roll and pitch keep the trim they started from, as in the data: mean change
    # over 3-9 s roll -0.75 +- 2.6 deg, pitch +0.6 +- 1.6 deg
    rpy = np.degrees(np.array([quat.to_euler(q) for q in tr.x[:, 3:7]]))
    sel = (t >= 3.0) & (t <= 9.0)
    for k, name, (mean, sd) in ((0, 'roll', ROLL_CHANGE), (1, 'pitch', PITCH_CHANGE)):
        change = rpy[sel, k].mean() - rpy[0, k]
        assert abs(change - mean) < 2.0 * sd, f'{name} changes {change:.2f} deg'
