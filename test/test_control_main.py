"""MainControl on the 4-jet Lancelet plant (model/vehicle.py) with true-state feedback, and its
setpoint gate: a NaN or out-of-range setpoint is refused with a reason, the last valid one stays.
"""
import math

import numpy as np
import pytest

from lancelet_ros.control.failsafe import Level
from lancelet_ros.control.main_control import MainControl
from lancelet_ros.control.mission import load_mission
from lancelet_ros.control.setpoint import Estimate, Setpoint, heading_pitch, wrap_angle
from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle

DT = 0.02        # 50 Hz, the main loop's rate


@pytest.fixture(scope='module')
def params():
    return load_vehicle('lancelet_4jet')


@pytest.fixture(scope='module')
def vehicle(params):
    return Vehicle(params)


def _level(t, depth=1.0):
    return Estimate(stamp=t, depth=depth, depth_rate=0.0, q=quat.IDENTITY, omega=np.zeros(3),
                    speed=0.0)


@pytest.mark.parametrize('bad, field', [
    (Setpoint(depth=math.nan), 'depth'), (Setpoint(depth=-0.5), 'depth'),
    (Setpoint(depth=50.0), 'depth'), (Setpoint(speed=math.inf), 'speed'),
    (Setpoint(speed=5.0), 'speed'), (Setpoint(pitch=2.0), 'pitch'),
    (Setpoint(heading=math.nan), 'heading'), (Setpoint(depth=1.0, pitch=0.1), 'depth'),
])
def test_bad_setpoint_refused_last_valid_kept(params, bad, field):
    mc = MainControl(params)
    good = Setpoint(depth=1.0, heading=0.3, speed=0.3)
    mc.update(0.0, _level(0.0), good)
    duty, _tau, st = mc.update(DT, _level(DT), bad)
    assert field in st.refused and st.level == Level.WARN
    assert st.setpoint == good and not st.failsafe.tripped
    assert np.max(np.abs(duty)) > 0.0
    # reported once: the next step, with the good setpoint still in force, is OK again
    _d, _t, st2 = mc.update(2 * DT, _level(2 * DT))
    assert st2.refused == '' and st2.level == Level.OK and st2.setpoint == good
    assert mc.set_setpoint(3 * DT, bad) == st.refused


def test_time_must_not_go_backwards(params):
    mc = MainControl(params)
    mc.update(1.0, _level(1.0))
    with pytest.raises(ValueError, match='backwards'):
        mc.update(0.5, _level(0.5))
    with pytest.raises(ValueError, match='now'):
        mc.update(math.nan, _level(1.0))


def _closed_loop(vehicle, mc, x, t_end, override=None):
    log = []
    for k in range(round(t_end / DT)):
        t = k * DT
        est = Estimate.from_state(x, t)
        duty, _tau, st = mc.update(t, est, override)
        assert np.all(np.abs(duty) <= 1.0)
        heading, pitch, _ = heading_pitch(est.R)
        log.append((t, est.depth, heading, pitch, st))
        x = vehicle.step(x, duty, DT)
    return log


@pytest.mark.parametrize('name', ['lancelet_4jet', 'lancelet_3jet'])
def test_dive_to_1m_and_hold_depth_and_heading(name):
    """The plant that matters: dive from 0.2 m to 1 m at 0.3 m/s and hold, heading 30 degrees.

    The hull is not neutral in water (B - W is 0.16 N in the current files; it was -0.33 N
    before), so holding depth means flying at a trim pitch, nose down for a light hull, which
    the depth integral learns. Tolerances: the dive may overshoot by what the integral takes
    to learn (under 0.25 m); from 45 s on the depth stays within 3 cm, under half the hull's
    7 cm diameter, the mean within 1 cm (no steady error), the heading within 1 degree."""
    params = load_vehicle(name)
    vehicle = Vehicle(params)
    mc = MainControl(params)
    x = vehicle.initial_state(position=(0.0, 0.0, -0.2))
    target = math.radians(30.0)
    log = _closed_loop(vehicle, mc, x, 70.0, Setpoint(depth=1.0, heading=target, speed=0.3))
    t = np.array([r[0] for r in log])
    depth = np.array([r[1] for r in log])
    heading = np.array([r[2] for r in log])
    assert all(not r[4].failsafe.tripped for r in log)
    assert depth.max() < 1.25
    assert np.all(np.abs(depth[t >= 45.0] - 1.0) < 0.03)
    assert np.all(np.abs(wrap_angle(heading[t >= 45.0] - target)) < math.radians(1.0))
    assert depth[t >= 45.0].mean() == pytest.approx(1.0, abs=0.01)     # no steady error


def test_default_mission_runs_to_the_end(params, vehicle):
    """dive, hold heading, turn 180 degrees in place, surge, pitch up and surface."""
    mc = MainControl(params, load_mission('default', params=params))
    x = vehicle.initial_state(position=(0.0, 0.0, -0.1))
    segments, notes = [], []
    log = []
    for k in range(round(240.0 / DT)):
        t = k * DT
        est = Estimate.from_state(x, t)
        duty, _tau, st = mc.update(t, est)
        assert not st.failsafe.tripped, st.message
        if st.segment and (not segments or segments[-1] != st.segment):
            segments.append(st.segment)
            notes.append(mc.runner.note)
        heading, pitch, _ = heading_pitch(est.R)
        log.append((st.segment, est.depth, heading, pitch))
        if st.mode == 'done':
            break
        x = vehicle.step(x, duty, DT)
    assert st.mode == 'done'
    assert segments == [s.name for s in mc.mission.segments]
    assert not [n for n in notes if 'timeout' in n], notes      # every condition was met
    # the turn ended 180 degrees from where it began
    turn = [r for r in log if r[0] == 'turn_in_place']
    assert abs(wrap_angle(turn[-1][2] - turn[0][2] - math.pi)) < math.radians(5.0)
    # the pitch-in-place manoeuvre pointed the nose steeply up and reached the surface
    climb = [r for r in log if r[0] == 'pitch_in_place_and_surface']
    assert min(r[3] for r in climb) < math.radians(-60.0)
    assert climb[-1][1] <= 0.1


def test_pitch_in_place_to_vertical_and_hold(params, vehicle):
    """Closed loop pitch to nose-up vertical at zero speed, with a heading setpoint that
    loses its meaning on the way: the nose gets there and stays within 3 degrees."""
    mc = MainControl(params)
    x = vehicle.initial_state(position=(0.0, 0.0, -3.0))
    log = _closed_loop(vehicle, mc, x, 20.0, Setpoint(pitch=-math.pi / 2, heading=0.0,
                                                      speed=0.0))
    t = np.array([r[0] for r in log])
    # elevation of the nose (from the body x axis): 90 degrees is straight up
    pitch = np.array([r[3] for r in log])
    assert all(not r[4].failsafe.tripped for r in log)
    assert np.all(np.abs(pitch[t >= 10.0] + math.pi / 2) < math.radians(3.0))


def test_failsafe_powered_surfacing_brings_a_heavy_hull_up(params):
    """A hull made 0.5 N heavy in water sinks when stopped; the failsafe's nose-up powered
    surfacing (estimate still valid) brings it from 2 m to the surface, then stops."""
    import dataclasses
    heavy = params.replace(mass=dataclasses.replace(params.mass, buoyancy_offset=-0.5))
    vehicle = Vehicle(heavy)
    mc = MainControl(heavy)
    x = vehicle.initial_state(position=(0.0, 0.0, -2.0))
    assert mc.set_setpoint(0.0, Setpoint(depth=2.0, heading=0.0, speed=0.3)) == ''
    log = _closed_loop(vehicle, mc, x, 60.0)       # the setpoint goes stale after 2 s
    recov = [r[4].recovery for r in log]
    assert log[-1][4].failsafe.code == 'stale_setpoint'
    assert 'surface' in recov
    first_up = next(i for i, r in enumerate(recov) if r == 'surfaced')
    # surfaced: the hull's highest point (the nose, pitched up) within 0.1 m of the surface,
    # worked out here from the logged depth and pitch and the hull's nose distance and radius
    t_up, depth_up, _h, pitch_up, _st = log[first_up]
    nose_up = heavy.hull.x_cb * math.sin(-pitch_up) + heavy.hull.d / 2 * math.cos(pitch_up)
    assert depth_up - nose_up <= 0.1 + 1e-9 and t_up < 50.0
    # then it stays near the surface: powered up again once it sinks (resurface_sink_rate); the
    # pumps' lag and the pitch-up take a second or two more while it sinks at ~0.15 m/s
    assert max(r[1] for r in log[first_up:]) < 1.0


def test_external_setpoint_takes_over_a_mission(params):
    mc = MainControl(params, load_mission('default', params=params))
    _d, _t, st = mc.update(0.0, _level(0.0))
    assert st.mode == 'mission' and st.segment == 'dive'
    _d, _t, st = mc.update(DT, _level(DT), Setpoint(depth=0.5))
    assert st.mode == 'external' and st.setpoint == Setpoint(depth=0.5)
    kv = st.key_values()
    assert kv['mode'] == 'external' and kv['setpoint_depth'] == '0.5'
