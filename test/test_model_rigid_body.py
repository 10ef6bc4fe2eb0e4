"""M_RB and C_RB about the CB with a CG offset, and the restoring vector g(q).

The check on C_RB is Newton-Euler written about the CB by hand (Fossen 2011 eq. 3.38-3.39):
  m [v_dot + w x v + w_dot x r_G + w x (w x r_G)] = f
  I_o w_dot + w x I_o w + m r_G x (v_dot + w x v) = m_o
so C_RB(nu) nu must equal [m (w x v + w x (w x r_G)); w x I_o w + m r_G x (w x v)].
"""
import math

import numpy as np
import pytest

from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.restoring import restoring_force
from lancelet_ros.model.rigid_body import coriolis_matrix, mass_matrix

RNG = np.random.default_rng(7)
m = 1.6
r_G = np.array([0.01, -0.004, -0.006])
I_o = np.array([[1.2e-3, 1e-5, -2e-5], [1e-5, 3.0e-2, 3e-5], [-2e-5, 3e-5, 2.9e-2]])


def test_mass_matrix_is_symmetric_positive_definite_with_cg_coupling():
    M = mass_matrix(m, r_G, I_o)
    assert np.array_equal(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    # a pure angular acceleration about the CB accelerates the CG: f = m w_dot x r_G
    w_dot = np.array([0.3, -0.2, 0.5])
    assert np.allclose((M @ np.r_[0, 0, 0, w_dot])[:3], m * np.cross(w_dot, r_G), atol=1e-15)


def test_coriolis_is_skew_symmetric_and_matches_newton_euler():
    for _ in range(20):
        nu = RNG.normal(size=6)
        v, w = nu[:3], nu[3:]
        C = coriolis_matrix(m, r_G, I_o, nu)
        assert np.allclose(C, -C.T, atol=1e-15)
        expected = np.r_[m * (np.cross(w, v) + np.cross(w, np.cross(w, r_G))),
                         np.cross(w, I_o @ w) + m * np.cross(r_G, np.cross(w, v))]
        assert np.allclose(C @ nu, expected, rtol=1e-13, atol=1e-15)
        # independent of the linear velocity (the form Fossen's property 8.1 needs for currents)
        assert np.array_equal(C, coriolis_matrix(m, r_G, I_o, np.r_[RNG.normal(size=3), w]))


def test_restoring_upright_heave_and_rolled_righting_moment():
    W, B = 15.7, 15.3
    bg = 0.004
    g = restoring_force(quat.IDENTITY, W, B, np.array([0, 0, -bg]))
    # heavier than buoyant: g = -f, f = (B - W) e_z, so g_z = W - B; no moment upright
    assert np.allclose(g, [0, 0, W - B, 0, 0, 0], atol=1e-15)
    for phi in (0.3, -0.5, 1.2):
        q = quat.from_euler(phi, 0.0, 0.0)
        g = restoring_force(q, W, B, np.array([0, 0, -bg]))
        # righting moment -W BG sin(phi) about x; the body feels -g
        assert -g[3] == pytest.approx(-W * bg * math.sin(phi), rel=1e-12)
        assert abs(g[4]) < 1e-15 and abs(g[5]) < 1e-15


def test_restoring_at_vertical_attitude_has_no_singularity():
    W, B, bg = 15.7, 15.3, 0.004
    # FLU pitch is positive nose down (about +y, to port), so nose straight up is -pi/2
    q = quat.from_euler(0.0, -math.pi / 2, 0.0)
    assert np.allclose(quat.rotate(q, [1, 0, 0]), [0, 0, 1], atol=1e-15)
    g = restoring_force(q, W, B, np.array([0, 0, -bg]))
    # nose up: earth up is body +x, net weight W - B along body -x
    assert np.allclose(-g[:3], [B - W, 0, 0], atol=1e-12)
    # CG below the CB (body -z) under gravity along body -x: r_G x (-W x_hat) = (0, W bg, 0),
    # positive about +y, i.e. nose down, back toward horizontal
    assert -g[4] == pytest.approx(W * bg, rel=1e-12)
    assert np.all(np.isfinite(g))
