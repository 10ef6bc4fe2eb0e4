"""The control loop on the 4-jet plant with the feedback a real vehicle has: an unsigned pitot
speed, and (where noted) the sensor board's models through the estimator's cores (complementary
filter, depth Kalman filter, pitot speed), the same chain `lancelet sim` runs in nodes."""
import math

import numpy as np
import pytest

from lancelet_ros.control.controllers import Autopilot, ControllerConfig, SurgeObserver
from lancelet_ros.control.main_control import MainControl
from lancelet_ros.control.setpoint import Estimate, Setpoint, heading_pitch, wrap_angle
from lancelet_ros.estimation.complementary import ComplementaryFilter
from lancelet_ros.estimation.depth import DepthFilter, PitotSpeed
from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.hydrodynamics import HydroModel
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.sensors.suite import SensorSuite

DT = 0.02        # 50 Hz, the main loop's rate


@pytest.fixture(scope='module')
def params():
    return load_vehicle('lancelet_4jet')


@pytest.fixture(scope='module')
def vehicle(params):
    return Vehicle(params)


class Sensed:
    """Estimate from the vehicle file's sensor models and the estimator cores (node defaults);
    truth until the filters have their first samples, as the node publishes nothing then."""

    def __init__(self, params, vehicle, seed=0):
        self.vehicle = vehicle
        self.suite = SensorSuite.from_vehicle(params, seed)
        spec, env, fl = params.sensors, params.environment, params.fluid
        self.cf = ComplementaryFilter(gravity=fl.gravity, mag_reference=env.magnetic_field)
        self.depth = DepthFilter.from_spec(spec['static_port'], env, fl)
        self.pitot = PitotSpeed(fl.density, fl.gravity, spec['pitot_port']['position'],
                                spec['static_port']['position'])
        self.mag = None
        self.last: dict[str, float] = {}
        self.omega = np.zeros(3)

    def __call__(self, t, x, duty):
        nu_dot, _ = self.vehicle.accelerations(x, duty)
        r = self.suite.sample(t, x[:7], x[7:13], x[7:13], nu_dot)
        if 'magnetometer' in r:
            self.mag = np.asarray(r['magnetometer'], float).reshape(3)
        if 'gyro' in r and 'accelerometer' in r:
            g = np.asarray(r['gyro'], float).reshape(3)
            self.cf.update(g, np.asarray(r['accelerometer'], float).reshape(3), self.mag,
                           t - self.last.get('imu', t))
            self.last['imu'] = t
            self.omega = g - self.cf.bias
        q = self.cf.q if self.cf.initialised else None
        if 'static_port' in r and q is not None:
            ps = float(np.asarray(r['static_port']).reshape(-1)[0])
            dt = t - self.last.get('static', t)
            self.depth.update(ps, dt, q)
            self.last['static'] = t
            if 'pitot_port' in r:
                self.pitot.update(float(np.asarray(r['pitot_port']).reshape(-1)[0]), ps, dt, q)
        if q is None or not self.depth.initialised or math.isnan(self.pitot.u):
            return Estimate.from_state(x, t)
        return Estimate(stamp=t, depth=self.depth.depth, depth_rate=self.depth.depth_rate,
                        q=q, omega=self.omega, speed=self.pitot.u)


def _truth_with_pitot(x, t, reading):
    """True state, speed as a pitot reads it: |u| ('abs'), or 0 going backwards ('wake')."""
    e = Estimate.from_state(x, t)
    u = float(x[7])
    speed = abs(u) if reading == 'abs' else max(u, 0.0)
    return Estimate(stamp=t, depth=e.depth, depth_rate=e.depth_rate, q=e.q, omega=e.omega,
                    speed=speed)


def _run(vehicle, mc, x, schedule, t_end, feedback, log_every=1):
    """Closed loop; schedule(t) -> Setpoint. Returns rows (t, x, duty, status)."""
    sensed = feedback if callable(feedback) else None
    duty = np.zeros(vehicle.n_u)
    rows = []
    for k in range(round(t_end / DT)):
        t = k * DT
        est = sensed(t, x, duty) if sensed else _truth_with_pitot(x, t, feedback)
        duty, _tau, st = mc.update(t, est, schedule(t))
        assert not st.failsafe.tripped, st.message
        rows.append((t, x.copy(), duty.copy(), st))
        x = vehicle.step(x, duty, DT)
    return rows


# ---- 1. a turn in place stays in place ------------------------------------------------------

@pytest.mark.parametrize('feedback', ['abs', 'wake', 'sensors'])
def test_turn_in_place_from_cruise_stays_in_place(params, vehicle, feedback):
    """Cruise at 0.35 m/s and 1 m, then turn 180 degrees in place (speed 0). The pitot cannot
    tell backward from forward (|u|, or the wake's 0); the loop must brake the cruise speed
    and then not push: from the turn's start the hull stays within one body length (0.5 m) for
    the 15 s of the turn and hold, and it ends within 5 degrees of the new heading."""
    length = HydroModel(params).geometry.length
    mc = MainControl(params)
    x = vehicle.initial_state(position=(0.0, 0.0, -1.0), nu=(0.35, 0, 0, 0, 0, 0))
    t_turn = 10.0

    def schedule(t):
        if t < t_turn:
            return Setpoint(depth=1.0, heading=0.0, speed=0.35)
        return Setpoint(pitch=0.0, heading=math.pi, speed=0.0)
    fb = Sensed(params, vehicle) if feedback == 'sensors' else feedback
    rows = _run(vehicle, mc, x, schedule, t_turn + 15.0, fb)
    start = next(r[1][:2] for r in rows if r[0] >= t_turn)
    turn = [r for r in rows if r[0] >= t_turn]
    assert rows[round(t_turn / DT) - 1][1][7] > 0.3          # it was cruising
    drift = max(float(np.linalg.norm(r[1][:2] - start)) for r in turn)
    assert drift < length, f'drifted {drift:.2f} m during the turn in place'
    heading, _, _ = heading_pitch(quat.to_rotation_matrix(turn[-1][1][3:7]))
    assert abs(wrap_angle(heading - math.pi)) < math.radians(5.0)
    # never a sustained run backwards: the reverse speed stays below 0.1 m/s
    assert min(r[1][7] for r in turn) > -0.1


def test_speed_zero_braking_is_bounded_when_the_pitot_sticks():
    """A pitot stuck at 0.3 m/s (fouled port): at speed 0 the loop brakes at most 1.2 times
    the momentum m |u| the observer had, then asks for nothing, however long it reads 0.3."""
    c = ControllerConfig()
    ap = Autopilot(c)
    est = Estimate(stamp=0.0, depth=1.0, depth_rate=0.0, q=quat.IDENTITY, omega=np.zeros(3),
                   speed=0.3)
    for _ in range(200):                     # cruise, so the observer knows it is forward
        ap.update(Setpoint(speed=0.3), est, DT)
    impulse = 0.0
    X = []
    for _ in range(round(30.0 / DT)):
        X.append(ap.update(Setpoint(speed=0.0), est, DT).tau[0])
        impulse += X[-1] * DT
    assert min(X) < -0.5                     # it did brake
    assert -impulse <= c.brake_margin * c.surge_mass * 0.3 + 1e-9
    assert np.all(np.array(X[-round(20.0 / DT):]) == 0.0)


def test_observer_sign_follows_the_force_not_the_pitot():
    """Reverse thrust from rest: a pitot reads |u| (positive) as the hull backs away; the
    observer's speed is negative, its magnitude the pitot's. A forward force brings it back
    through zero, and then it is positive again."""
    m, c = 1.6, 0.31
    obs = SurgeObserver(m, c, floor=0.15)
    u = 0.0
    for _ in range(round(3.0 / DT)):
        u += DT * (-1.0 - c * u * abs(u)) / m
        obs.update(abs(u), -1.0, DT)
    assert u < -0.5 and obs.u == pytest.approx(u, abs=1e-12)
    for _ in range(round(6.0 / DT)):
        u += DT * (1.0 - c * u * abs(u)) / m
        obs.update(abs(u), 1.0, DT)
    assert u > 0.5 and obs.u == pytest.approx(u, abs=1e-12)


@pytest.mark.parametrize('bad', [{'mass': 0.0}, {'mass': 1.0, 'drag': -1.0},
                                 {'mass': 1.0, 'drag': 0.3, 'tau': math.nan}])
def test_observer_refuses_bad_parameters(bad):
    kw = {'mass': 1.0, 'drag': 0.3, **bad}
    with pytest.raises(ValueError):
        SurgeObserver(**kw)


# ---- 2. a smooth hold on noisy estimates ----------------------------------------------------

def test_depth_and_heading_hold_is_smooth_on_sensor_noise(params, vehicle):
    """Dive from 0.2 m to 1 m at 0.3 m/s, heading 30 degrees, on the sensor chain's estimates
    (2 mm of static-pressure depth noise, the depth filter's ~6 mm/s rate noise, 0.02 m/s
    pitot noise, gyro quantisation). From 45 s on the hold is as good as on truth (within 3 cm,
    heading within 1 degree) and the pumps are not chattering: each jet's duty standard
    deviation stays under 0.1 (it was 0.12 to 0.27 with the derivative on the raw depth rate
    and a 4 N/(m/s) speed loop), and the top and bottom jets, which carry the pitch couple,
    reverse less than once every two seconds (they reversed about twice a second)."""
    mc = MainControl(params)
    x = vehicle.initial_state(position=(0.0, 0.0, -0.2))
    target = math.radians(30.0)
    rows = _run(vehicle, mc, x, lambda t: Setpoint(depth=1.0, heading=target, speed=0.3),
                70.0, Sensed(params, vehicle, seed=0))
    hold = [r for r in rows if r[0] >= 45.0]
    depth = np.array([-r[1][2] for r in hold])
    heading = np.array([heading_pitch(quat.to_rotation_matrix(r[1][3:7]))[0] for r in hold])
    duty = np.array([r[2] for r in hold])
    seconds = hold[-1][0] - hold[0][0]
    assert np.all(np.abs(depth - 1.0) < 0.03)
    assert np.all(np.abs(wrap_angle(heading - target)) < math.radians(1.0))
    assert np.all(duty.std(axis=0) < 0.1), duty.std(axis=0)
    reversals = (np.diff(np.sign(duty), axis=0) != 0).sum(axis=0) / seconds
    top, bottom = (params.actuators.index(n) for n in ('jet1', 'jet3'))
    assert reversals[top] < 0.5 and reversals[bottom] < 0.5, reversals


# ---- 3. the default mission's closed-loop surge ---------------------------------------------

def test_default_mission_surge_holds_depth_and_heading(params, vehicle):
    """The default mission's surge and slow-down setpoints after a cruise at 1 m, on the
    sensor chain: the speed reaches its setpoint (within 0.05 m/s) and comes back to the
    cruise, while the depth stays within 0.12 m of 1 m (the open-loop surge dived 1.5 m, the
    Munk moment of the finless hull growing with u^2) and the heading within 2 degrees."""
    from lancelet_ros.control.mission import load_mission
    m = {s.name: s for s in load_mission('default', params=params).segments}
    surge, slow = m['surge'], m['slow_down']
    mc = MainControl(params)
    x = vehicle.initial_state(position=(0.0, 0.0, -1.0), rpy=(0.0, 0.2, 0.0),
                              nu=(0.3, 0, 0, 0, 0, 0))
    t1 = 15.0 + surge.duration

    def schedule(t):
        seg = m['hold_heading'] if t < 15.0 else surge if t < t1 else slow
        return Setpoint(depth=seg.setpoint.depth, heading=0.0, speed=seg.setpoint.speed)
    rows = _run(vehicle, mc, x, schedule, t1 + 25.0, Sensed(params, vehicle, seed=1))
    after = [r for r in rows if r[0] >= 15.0]
    depth = np.array([-r[1][2] for r in after])
    heading = np.array([heading_pitch(quat.to_rotation_matrix(r[1][3:7]))[0] for r in after])
    assert np.all(np.abs(depth - 1.0) < 0.12), (depth.min(), depth.max())
    assert np.all(np.abs(wrap_angle(heading)) < math.radians(2.0))
    assert abs(rows[round(t1 / DT) - 1][1][7] - surge.setpoint.speed) < 0.05
    assert abs(rows[-1][1][7] - slow.setpoint.speed) < 0.05


# ---- 4. an open-loop manoeuvre inside a mission sees the signed speed -----------------------

def test_surge_manoeuvre_in_a_mission_brakes_and_stops(params, vehicle):
    """The field trial's open-loop surge inside a mission brakes until u is gone; on the
    sensor chain's pitot speed (rectified noise keeps it above the 0.03 m/s it waits for) it
    would brake for the rest of the manoeuvre and back away at 0.4 m/s. With the observer's
    signed speed it stops braking at rest: the hull never backs up faster than 0.1 m/s."""
    from lancelet_ros.control.mission import mission_from_dict
    m = mission_from_dict({'name': 'surge_trial', 'segments': [
        {'name': 'surge', 'maneuver': {'name': 'surge', 'duration': 20}}]}, params=params)
    mc = MainControl(params, m)
    x = vehicle.initial_state(position=(0.0, 0.0, -2.0))
    rows = _run(vehicle, mc, x, lambda t: None, 20.0, Sensed(params, vehicle, seed=2))
    u = np.array([r[1][7] for r in rows])
    assert u.max() > 0.2                                 # it did surge
    assert u.min() > -0.1, f'backed up at {-u.min():.2f} m/s'
