"""Controllers on simple closed-loop models written here: they reach the setpoint with no
steady-state error against a constant disturbance, wrap angles, bound their integrators and
keep working with the nose vertical."""
import math

import numpy as np
import pytest

from lancelet_ros.control.controllers import (
    PID,
    Autopilot,
    ControllerConfig,
    RateLimiter,
    second_order_gains,
)
from lancelet_ros.control.setpoint import Estimate, Setpoint, heading_pitch, wrap_angle
from lancelet_ros.model import quaternion as quat

DT = 0.02


def _est(t, rpy=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0), depth=1.0, depth_rate=0.0, speed=0.0):
    return Estimate(stamp=t, depth=depth, depth_rate=depth_rate, q=quat.from_euler(*rpy),
                    omega=np.asarray(omega, float), speed=speed)


def test_heading_pitch_from_the_body_axis():
    h, p, horiz = heading_pitch(quat.to_rotation_matrix(quat.from_euler(0.1, 0.4, 2.0)))
    assert h == pytest.approx(2.0, abs=1e-12) and p == pytest.approx(0.4, abs=1e-12)
    assert horiz == pytest.approx(math.cos(0.4), abs=1e-12)
    # straight up: pitch -90 degrees, no NaN
    _, p, horiz = heading_pitch(quat.to_rotation_matrix(quat.from_euler(0, -math.pi / 2, 0)))
    assert p == pytest.approx(-math.pi / 2, abs=1e-7) and horiz < 1e-7


def test_wrap_angle():
    assert wrap_angle(math.radians(350)) == pytest.approx(math.radians(-10))
    assert wrap_angle(-math.radians(190)) == pytest.approx(math.radians(170))


def test_pid_anti_windup_leaves_saturation_promptly():
    """A saturated plant (error held for 100 s): the integral stays bounded, so after the
    error reverses the output leaves its limit within a few steps, not after 100 s."""
    pid = PID(kp=1.0, ki=1.0, out_min=-1.0, out_max=1.0)
    for _ in range(5000):
        assert pid.update(5.0, DT) == 1.0
    assert pid.integral <= 1.0 + 1e-12
    steps = 0
    while pid.update(-0.5, DT) >= 1.0:
        steps += 1
    assert steps < 5


@pytest.mark.parametrize('bad', [{'kp': -1.0}, {'kp': 1.0, 'ki': math.nan},
                                 {'kp': 1.0, 'out_min': 1.0, 'out_max': 0.0}])
def test_pid_refuses_bad_gains(bad):
    with pytest.raises(ValueError):
        PID(**bad)


def test_pid_refuses_bad_dt():
    with pytest.raises(ValueError, match='dt'):
        PID(1.0).update(1.0, 0.0)


def test_pitch_loop_no_steady_state_error():
    """J theta_ddot = M - k sin(theta) - d q + M_dist: the pitch loop (with the restoring
    feedforward) holds 20 degrees nose up against a constant 0.01 N m disturbance."""
    J, k, d, M_dist = 0.0486, 0.063, 0.02, 0.01

    def restoring(q):          # g(q) of this model: k sin(pitch) on the pitch row
        return np.array([0, 0, 0, 0, k * math.sin(quat.to_euler(q)[1]), 0])
    ap = Autopilot(ControllerConfig(), restoring)
    theta, q = 0.0, 0.0
    target = math.radians(-20.0)
    for i in range(int(30 / DT)):
        out = ap.update(Setpoint(pitch=target), _est(i * DT, (0, theta, 0), (0, q, 0)), DT)
        M = out.tau[4]
        assert abs(M) <= ControllerConfig().max_pitch_moment + 1e-12
        q += DT * (M - k * math.sin(theta) - d * q + M_dist) / J
        theta += DT * q
    assert abs(theta - target) < math.radians(0.2)


def test_depth_through_pitch_no_steady_state_error():
    """Kinematics of a heavy hull in forward flight: depth_rate = u sin(pitch) + 0.05 m/s of
    sinking, pitch following the command with a 0.5 s lag. Depth settles on 1 m."""
    ap = Autopilot(ControllerConfig())
    depth, theta, u, sink = 0.0, 0.0, 0.3, 0.05
    for i in range(int(120 / DT)):
        rate = u * math.sin(theta) + sink
        est = _est(i * DT, (0, theta, 0), depth=depth, depth_rate=rate, speed=u)
        out = ap.update(Setpoint(depth=1.0), est, DT)
        assert abs(out.pitch_command) <= ControllerConfig().depth_pitch_limit + 1e-12
        theta += DT * (out.pitch_command - theta) / 0.5
        depth += DT * rate
    assert abs(depth - 1.0) < 0.005
    # holding depth against sinking takes nose up: sin(theta) = -sink / u
    assert theta == pytest.approx(math.asin(-sink / u), abs=math.radians(0.5))


def test_depth_integral_frozen_without_speed():
    ap = Autopilot(ControllerConfig())
    for i in range(500):
        ap.update(Setpoint(depth=2.0), _est(i * DT, depth=0.5, speed=0.0), DT)
    assert ap.depth_pid.integral == 0.0


def _heading_run(psi0, target, seconds=30.0, N_dist=0.005):
    J, d = 0.0486, 0.02
    ap = Autopilot(ControllerConfig())
    psi, r = psi0, 0.0
    path = []
    for i in range(int(seconds / DT)):
        out = ap.update(Setpoint(heading=target), _est(i * DT, (0, 0, psi), (0, 0, r)), DT)
        r += DT * (out.tau[5] - d * r + N_dist) / J
        psi = wrap_angle(psi + DT * r)
        path.append(psi)
    return psi, np.array(path)


def test_heading_loop_no_steady_state_error():
    psi, _ = _heading_run(0.0, math.radians(60.0))
    assert abs(wrap_angle(psi - math.radians(60.0))) < math.radians(0.2)


def test_heading_goes_the_short_way_across_pi():
    """From -179 to +179 degrees is a 2 degree turn through 180, not 358 degrees the long way."""
    psi, path = _heading_run(math.radians(-179.0), math.radians(179.0), seconds=10.0,
                             N_dist=0.0)
    assert abs(wrap_angle(psi - math.radians(179.0))) < math.radians(0.5)
    assert np.all(np.abs(path) > math.radians(170.0))


def test_heading_loop_hands_over_near_vertical():
    """Nose straight up: the heading error means nothing; only rate damping is left and
    nothing is NaN, whatever the heading that comes out of the near-vertical attitude."""
    ap = Autopilot(ControllerConfig())
    rng = np.random.default_rng(1)
    for i in range(200):
        rpy = (rng.normal() * 0.01, -math.pi / 2 + abs(rng.normal()) * 1e-4, rng.uniform(-3, 3))
        out = ap.update(Setpoint(heading=1.0, pitch=-math.pi / 2), _est(i * DT, rpy,
                                                                        (0, 0, 0.1)), DT)
        assert np.all(np.isfinite(out.tau))
        assert out.heading_weight == 0.0
        assert out.tau[5] == pytest.approx(-ControllerConfig().heading_kd * 0.1, rel=1e-9)


def test_heading_weight_fades_between_60_and_80_degrees():
    ap = Autopilot(ControllerConfig())
    w = [ap.update(Setpoint(heading=0.5), _est(0, (0, -math.radians(a), 0)), DT).heading_weight
         for a in (30, 59, 70, 81)]
    assert w[0] == 1.0 and w[1] == 1.0 and 0.0 < w[2] < 1.0 and w[3] == 0.0


def test_speed_loop_no_steady_state_error():
    m, c = 1.66, 0.3           # kg with added mass, N/(m/s)^2 quadratic drag
    ap = Autopilot(ControllerConfig())
    u = 0.0
    for i in range(int(20 / DT)):
        X = ap.update(Setpoint(speed=0.5), _est(i * DT, speed=u), DT).tau[0]
        u += DT * (X - c * u * abs(u)) / m
    assert u == pytest.approx(0.5, abs=0.002)


def test_uncontrolled_setpoint_gives_zero_wrench():
    out = Autopilot(ControllerConfig()).update(Setpoint(), _est(0, (0.2, 0.3, 0.1),
                                                                (0.1, 0.1, 0.1)), DT)
    assert np.all(out.tau == 0.0)


def test_rate_limiter_ramps_the_short_way():
    rl = RateLimiter(math.radians(30.0), wrap=True)
    rl.reset(math.radians(170.0))
    v = [rl.update(math.radians(-170.0), 0.1) for _ in range(10)]
    assert math.degrees(v[0]) == pytest.approx(173.0)
    assert math.degrees(v[-1]) == pytest.approx(-170.0)


def test_second_order_gains():
    kp, _ki, kd = second_order_gains(0.05, 3.0, 0.9)
    assert kp == pytest.approx(0.45) and kd == pytest.approx(0.27)
    with pytest.raises(ValueError, match='J'):
        second_order_gains(0.0, 3.0)


def test_pitch_error_keeps_its_sign_past_vertical():
    """Nose 10 degrees past vertical (over the back): the ZYX pitch folds back to -80 degrees
    and the heading flips, but the loop must pitch the nose back toward vertical (M > 0)
    and settle there, not push it further over."""
    J, d = 0.0486, 0.02
    ap = Autopilot(ControllerConfig())
    # remember a heading first (level flight, heading 0), then the over-the-top start
    ap.update(Setpoint(pitch=0.0), _est(0.0), DT)
    theta, q = math.radians(-100.0), 0.0
    first = None
    for i in range(1, int(20 / DT)):
        att = quat.from_axis_angle([0.0, 1.0, 0.0], theta)
        est = Estimate(stamp=i * DT, depth=1.0, depth_rate=0.0, q=att,
                       omega=np.array([0.0, q, 0.0]), speed=0.0)
        out = ap.update(Setpoint(pitch=-math.pi / 2, heading=0.0), est, DT)
        assert np.all(np.isfinite(out.tau))
        if first is None:
            first = out.tau[4]
        q += DT * (out.tau[4] - d * q) / J
        theta += DT * q
        assert theta > math.radians(-120.0)          # never goes on over the back
    assert first > 0.0
    assert abs(theta + math.pi / 2) < math.radians(0.5)


def _float_bits(values) -> bytes:
    """The exact bits of a sequence of floats (signs of zero included)."""
    return np.asarray(values, dtype=float).tobytes()


def test_restoring_moments_in_floats_are_restoring_force_bit_for_bit():
    from lancelet_ros.control.controllers import restoring_function
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.model.restoring import restoring_force
    rng = np.random.default_rng(0)
    for name in ('lancelet_4jet', 'lancelet_3jet'):
        g = restoring_function(load_vehicle(name))
        qs = [quat.from_euler(*rng.normal(0.0, 1.0, 3)) for _ in range(2000)]
        qs += [np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0])]
        for q in qs:
            full = restoring_force(q, g.W, g.B, g.r_G)
            assert _float_bits(g.moments(q)) == _float_bits(full[3:])
            assert _float_bits(g(q)) == _float_bits(full)


def test_autopilot_with_the_float_restoring_term_is_the_same_loop_bit_for_bit():
    # the fast path (RestoringTerm.moments, rates in floats) against the plain callable
    from lancelet_ros.control.controllers import restoring_function
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.model.restoring import restoring_force
    g = restoring_function(load_vehicle('lancelet_4jet'))
    fast, plain = Autopilot(ControllerConfig(), g), Autopilot(
        ControllerConfig(), lambda q: restoring_force(q, g.W, g.B, g.r_G))
    rng = np.random.default_rng(1)
    sp = Setpoint(depth=1.0, heading=0.5, speed=0.3)
    for k in range(3000):
        if k % 500 == 0:
            sp = Setpoint(pitch=float(rng.uniform(-1, 1)), heading=float(rng.normal()),
                          speed=float(rng.choice([0.0, 0.3, -0.2])))
        est = Estimate(stamp=0.02 * k, depth=float(rng.uniform(0, 2)),
                       depth_rate=float(rng.normal(0, 0.1)),
                       q=quat.from_euler(*rng.normal(0.0, 0.4, 3)),
                       omega=rng.normal(0.0, 0.3, 3), speed=float(abs(rng.normal(0.3, 0.1))))
        a, b = fast.update(sp, est, 0.02), plain.update(sp, est, 0.02)
        assert _float_bits(a.tau) == _float_bits(b.tau), k
        assert a.errors == b.errors


def test_estimate_rotation_and_bad_fields_in_floats_are_the_array_forms():
    rng = np.random.default_rng(4)
    qs = [quat.from_euler(*rng.normal(0.0, 1.5, 3)) * rng.uniform(0.5, 2.0) for _ in range(2000)]
    qs += [np.zeros(4), np.array([np.nan, 0.0, 0.0, 1.0]), np.array([1e200, 1e200, 0.0, 0.0]),
           np.array([1e-200, 0.0, 0.0, 0.0]), np.array([-0.0, 1.0, 0.0, 0.0])]
    for q in qs:
        est = Estimate(stamp=1.0, depth=0.5, depth_rate=0.0, q=q, omega=[0.1, np.inf, 0.0],
                       speed=0.2)
        assert est.R.tobytes() == quat.to_rotation_matrix(est.q).tobytes()
        q_bad = not np.all(np.isfinite(est.q)) or not np.linalg.norm(est.q) > 0.5
        assert est.bad_fields() == (['q', 'omega'] if q_bad else ['omega'])
