"""Lift axes <-> normal-force axes, and the coefficient sets' moves and derivatives (thesis
5.2, 2.6; lancelet_ros.modular.axes)."""
import math

import numpy as np
import pytest

from lancelet_ros.modular.axes import (
    PLANES,
    LiftCoefficients,
    NormalForceCoefficients,
    lift_from_normal,
    normal_from_lift,
    to_lift_axes,
    to_normal_force_axes,
)

N = NormalForceCoefficients


def test_force_transforms_are_inverse_rotations():
    rng = np.random.default_rng(3)
    alpha = rng.uniform(-math.pi, math.pi, 200)
    C_L, C_D = rng.normal(size=200), rng.uniform(0, 2, 200)
    C_N, C_A = normal_from_lift(C_L, C_D, alpha)
    L2, D2 = lift_from_normal(C_N, C_A, alpha)
    np.testing.assert_allclose(L2, C_L, atol=1e-14)
    np.testing.assert_allclose(D2, C_D, atol=1e-14)
    # the magnitude of the force does not depend on the axes
    np.testing.assert_allclose(np.hypot(C_N, C_A), np.hypot(C_L, C_D), rtol=1e-14)


def test_force_transforms_at_known_angles():
    # at 90 degrees the drag is the normal force and the lift pushes against the axis
    C_N, C_A = normal_from_lift(0.3, 1.2, math.pi / 2)
    assert C_N == pytest.approx(1.2) and C_A == pytest.approx(-0.3)
    assert normal_from_lift(0.3, 1.2, 0.0) == pytest.approx((0.3, 1.2))


def test_lift_axis_set_round_trip_and_slope():
    c = N(C_N_alpha=2.1, C_N_q=0.4, C_m_alpha=9.0, C_m_q=-5.0, C_A0=0.2)
    lift = to_lift_axes(c)
    # dC_L/dalpha at 0 of C_N cos - C_A sin (with C_N(0) = 0): C_N_alpha - C_A0
    eps = 1e-6
    C_L = lift_from_normal(c.C_N_alpha * eps, c.C_A0, eps)[0]
    assert lift.C_L_alpha == pytest.approx(C_L / eps, rel=1e-6)
    assert lift.C_D0 == c.C_A0
    assert to_normal_force_axes(lift) == c
    assert isinstance(lift, LiftCoefficients)


def test_moved_is_the_rigid_body_transfer_of_a_point_force():
    """A normal force -k (w - q x_F) at body x_F: its derivatives about any point x0 follow
    from the local crossflow at x_F, and moved() must give the same."""
    rho, d, k, x_F = 1000.0, 0.07, 2.5, -0.13
    q_ref = 0.5 * rho * math.pi * d * d / 4

    def about(x0):
        # Z = -k (w0 - q (x_F - x0)), M = -(x_F - x0) Z, origin at x0
        a = x_F - x0
        return N.from_derivatives({'Z_uw': -k, 'Z_uq': k * a, 'M_uw': k * a,
                                   'M_uq': -k * a * a, 'X_uu': -0.3}, rho, d)
    for x_old, x_new in ((0.0, 0.1), (0.2, -0.3), (-0.05, -0.05)):
        moved = about(x_old).moved((x_old - x_new) / d)
        want = about(x_new)
        for a, b in zip(moved.as_dict().values(), want.as_dict().values()):
            assert a == pytest.approx(b, rel=1e-12, abs=1e-12)
    assert about(0.0).C_N_alpha == pytest.approx(k / q_ref)


def test_moves_compose_and_invert():
    c = N(1.3, 0.2, 11.0, -4.0, 0.16)
    there = c.moved(1.7).moved(-0.4)
    assert there.as_dict() == pytest.approx(c.moved(1.3).as_dict(), rel=1e-13)
    back = c.moved(2.5).moved(-2.5)
    assert back.as_dict() == pytest.approx(c.as_dict(), rel=1e-13)


def test_derivatives_round_trip_and_mirror():
    rho, d = 1000.0, 0.07
    c = N(1.3, 0.2, 11.0, -4.0, 0.16)
    v = c.derivatives(rho, d, 'vertical')
    h = c.derivatives(rho, d, 'horizontal')
    # a body of revolution: Y_uv = Z_uw, Y_ur = -Z_uq, N_uv = -M_uw, N_ur = M_uq
    assert h['Y_uv'] == v['Z_uw'] and h['Y_ur'] == -v['Z_uq']
    assert h['N_uv'] == -v['M_uw'] and h['N_ur'] == v['M_uq'] and h['X_uu'] == v['X_uu']
    for plane, terms in zip(PLANES, (v, h)):
        assert N.from_derivatives(terms, rho, d, plane).as_dict() == pytest.approx(
            c.as_dict(), rel=1e-14)
    # the stable normal force: Z_uw < 0 for C_N_alpha > 0
    assert v['Z_uw'] < 0 and v['X_uu'] < 0


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match='C_X_alpha'):
        N.from_dict({'C_X_alpha': 1.0})
    with pytest.raises(ValueError, match='C_A0 must be a finite number'):
        N.from_dict({'C_A0': float('nan')})
    with pytest.raises(ValueError, match='plane'):
        N().derivatives(1000.0, 0.07, 'lateral')
    with pytest.raises(ValueError, match='M_uq'):
        N.from_derivatives({'Z_uw': -1, 'Z_uq': 0, 'M_uw': 0, 'X_uu': 0}, 1000.0, 0.07)
