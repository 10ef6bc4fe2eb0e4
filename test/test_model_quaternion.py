"""Quaternion helpers: conventions (scalar first, body FLU -> ENU, ZYX Euler) and identities."""
import numpy as np
import pytest

from lancelet_ros.model import quaternion as Q


def test_yaw_90_points_the_nose_north():
    # ENU: x east, y north; a yaw of +90 degrees turns the FLU nose from east to north
    q = Q.from_euler(0.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(Q.rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)


def test_positive_pitch_is_nose_down_in_flu():
    # FLU y points to port: a right-hand rotation about it lowers the nose (REP-103)
    q = Q.from_euler(0.0, np.deg2rad(30.0), 0.0)
    nose = Q.rotate(q, [1.0, 0.0, 0.0])
    assert nose[2] == pytest.approx(-0.5)


def test_rotation_matrix_orthonormal_and_matches_product():
    rng = np.random.default_rng(1)
    p = Q.normalize(rng.normal(size=(50, 4)))
    q = Q.normalize(rng.normal(size=(50, 4)))
    R = Q.to_rotation_matrix(p)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    np.testing.assert_allclose(Q.to_rotation_matrix(Q.multiply(p, q)),
                               R @ Q.to_rotation_matrix(q), atol=1e-14)
    np.testing.assert_allclose(Q.multiply(p, Q.conjugate(p)), np.tile(Q.IDENTITY, (50, 1)),
                               atol=1e-15)


def test_euler_round_trip_away_from_the_pole():
    rng = np.random.default_rng(2)
    e = np.column_stack([rng.uniform(-3, 3, 200), rng.uniform(-1.5, 1.5, 200),
                         rng.uniform(-3, 3, 200)])
    np.testing.assert_allclose(Q.to_euler(Q.from_euler(*e.T)), e, atol=1e-9)


def test_vertical_attitude_is_a_valid_quaternion():
    q = Q.from_euler(0.0, -np.pi / 2, 0.0)        # nose straight up
    np.testing.assert_allclose(Q.rotate(q, [1, 0, 0]), [0, 0, 1], atol=1e-15)
    assert Q.to_euler(q)[1] == pytest.approx(-np.pi / 2)


def test_rotvec_round_trip_and_small_angles():
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(100, 3))
    phi *= (rng.uniform(0, 3.1, 100) / np.linalg.norm(phi, axis=1))[:, None]
    np.testing.assert_allclose(Q.to_rotvec(Q.from_rotvec(phi)), phi, atol=1e-12)
    tiny = np.array([1e-9, -2e-9, 3e-9])
    np.testing.assert_allclose(Q.to_rotvec(Q.from_rotvec(tiny)), tiny, rtol=1e-6)
    np.testing.assert_allclose(Q.from_axis_angle([0, 0, 2.0], 0.7), Q.from_rotvec([0, 0, 0.7]),
                               atol=1e-15)


def test_ros_order_round_trip():
    q = np.array([0.9, 0.1, -0.3, 0.2])
    np.testing.assert_array_equal(Q.to_ros(q), [0.1, -0.3, 0.2, 0.9])
    np.testing.assert_array_equal(Q.from_ros(Q.to_ros(q)), q)


def test_bad_input_raises():
    with pytest.raises(ValueError, match='norm'):
        Q.normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='axis'):
        Q.from_axis_angle([0.0, 0.0, 0.0], 1.0)
