"""Added mass: Lamb's spheroid factors, strip theory, fins, symmetry, C_A."""
import dataclasses
import math

import numpy as np
import pytest

from lancelet_ros.model.added_mass import (
    added_mass,
    coriolis_added_mass,
    hull_added_mass,
    lamb_factors,
)
from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.params import load_vehicle

VEHICLES = ['remus100', 'lancelet_3jet', 'lancelet_4jet']
# reflections of body FLU: y -> -y flips (v, p, r); z -> -z flips (w, p, q)
MIRROR_Y = np.diag([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
MIRROR_Z = np.diag([1.0, 1.0, -1.0, -1.0, -1.0, 1.0])


def _alpha_beta(A, b):
    e = math.sqrt(1 - (b / A) ** 2)
    L = math.log((1 + e) / (1 - e))
    return 2 * (1 - e**2) / e**3 * (0.5 * L - e), 1 / e**2 - (1 - e**2) / (2 * e**3) * L


def test_lamb_factors_published_values():
    # Lamb, Hydrodynamics (1932) sec. 373: a/b = 2 -> k1 0.210, k2 0.704, k' 0.240
    assert lamb_factors(2.0, 1.0) == pytest.approx((0.210, 0.704, 0.240), abs=1.5e-3)
    # sphere: 1/2, 1/2, 0; very slender: 0, 1, 1
    assert lamb_factors(1.0, 1.0) == pytest.approx((0.5, 0.5, 0.0))
    k1, k2, kp = lamb_factors(200.0, 1.0)
    assert k1 < 1e-3 and k2 > 0.999 and kp > 0.99


def test_lamb_rotation_matches_imlay_form():
    # Imlay (1961) / Fossen: N_rdot = -(m/5) (b^2-a^2)^2 (al-be) / (2(b^2-a^2) + (b^2+a^2)(be-al))
    for A in (1.5, 4.0, 7.0):
        b = 1.0
        al, be = _alpha_beta(A, b)
        m = 4 / 3 * math.pi * A * b * b
        N = m / 5 * (b * b - A * A) ** 2 * (al - be) / (2 * (b * b - A * A)
                                                      + (b * b + A * A) * (be - al))
        assert lamb_factors(A, b)[2] * m * (A * A + b * b) / 5 == pytest.approx(N, rel=1e-10)


class _Spheroid:
    """A prolate spheroid with the geometry interface strip theory uses."""

    def __init__(self, A, b, x0=0.0):
        self.A, self.b, self.x0 = A, b, x0
        self.length = 2 * A
        self.volume = 4 / 3 * math.pi * A * b * b
        self.hull = type('H', (), {'d': 2 * b})()

    def integrate(self, f):
        t, w = np.polynomial.legendre.leggauss(200)
        x = self.A * t
        R = self.b * np.sqrt(np.clip(1 - t**2, 0, 1))
        return float(np.sum(self.A * w * f(x + self.x0, R)))


def test_strip_theory_with_lamb_correction_gives_lamb_spheroid():
    rho, A, b = 1000.0, 0.7, 0.1
    g = _Spheroid(A, b)
    m_s = rho * g.volume
    k1, k2, kp = lamb_factors(A, b)
    h0 = hull_added_mass(g, rho, 'none')
    h1 = hull_added_mass(g, rho, 'lamb')
    # plain strip theory: m_s in sway, m_s A^2 / 5 in yaw (k2 = 1, k' = 1 with no b^2)
    assert h0.M_A[1, 1] == pytest.approx(m_s, rel=1e-8)
    assert h0.M_A[5, 5] == pytest.approx(m_s * A**2 / 5, rel=1e-6)
    # corrected: Lamb's exact values
    assert h1.M_A[1, 1] == pytest.approx(k2 * m_s, rel=1e-8)
    assert h1.M_A[5, 5] == pytest.approx(kp * m_s * (A**2 + b**2) / 5, rel=1e-6)
    assert h1.M_A[0, 0] == pytest.approx(k1 * m_s, rel=1e-10)


def test_off_centre_spheroid_couplings_are_parallel_axis():
    # a spheroid centred 0.1 m aft of the origin: Y_rdot = -integral x m' = +0.1 m22 and
    # N_rdot by the parallel-axis theorem, with the rotation corrected about its own centre
    rho, A, b, x0 = 1000.0, 0.7, 0.1, -0.1
    _k1, k2, kp = lamb_factors(A, b)
    h = hull_added_mass(_Spheroid(A, b, x0), rho, 'lamb')
    m22 = k2 * rho * 4 / 3 * math.pi * A * b * b
    I_c = kp * rho * 4 / 3 * math.pi * A * b * b * (A * A + b * b) / 5
    assert h.M_A[1, 5] == pytest.approx(x0 * m22, rel=1e-8)     # v_local = v + x r
    assert h.M_A[2, 4] == pytest.approx(-x0 * m22, rel=1e-8)    # w_local = w - x q
    assert h.M_A[5, 5] == pytest.approx(I_c + m22 * x0**2, rel=1e-6)


def test_myring_strip_theory_tends_to_lamb_as_it_gets_slender():
    # the correction ratio k2 of a Myring hull's fineness goes to 1 as l/d grows, so the
    # corrected and uncorrected sway added mass converge (thesis 2.4.3)
    p = load_vehicle('lancelet_3jet')
    gaps = []
    for scale in (1.0, 2.0, 4.0):
        h = dataclasses.replace(p.hull, b=p.hull.b * scale, x_cb=(p.hull.length
                                + p.hull.b * (scale - 1)) / 2)
        g = HullGeometry(h)
        m0 = hull_added_mass(g, 1000.0, 'none').M_A[1, 1]
        m1 = hull_added_mass(g, 1000.0, 'lamb').M_A[1, 1]
        gaps.append(1 - m1 / m0)
    assert gaps[0] > gaps[1] > gaps[2] > 0
    assert gaps[2] < 0.02


@pytest.mark.parametrize('name', VEHICLES)
def test_added_mass_spd_and_mirror_symmetric(name):
    p = load_vehicle(name)
    am = added_mass(p)
    for M in (am.M_A, am.M_A_uncorrected):
        assert np.allclose(M, M.T, atol=0)
        lam, vec = np.linalg.eigh(M)
        if p.appendages:
            assert lam.min() > 0                      # definite
        else:
            # a bare body of revolution has no roll added mass in ideal flow: definite in the
            # other five degrees of freedom, and the one null direction is pure roll
            assert lam[0] == pytest.approx(0.0, abs=1e-12) and lam[1] > 0
            assert abs(vec[3, 0]) == pytest.approx(1.0)
    # the hull and these fin sets are symmetric in both planes
    for T in (MIRROR_Y, MIRROR_Z):
        assert np.allclose(T @ am.M_A @ T, am.M_A, rtol=0, atol=1e-12 * np.abs(am.M_A).max())


def test_body_of_revolution_structure_and_sign_relations():
    am = added_mass(load_vehicle('remus100'))
    M = am.M_A
    assert M[1, 1] == pytest.approx(M[2, 2]) and M[4, 4] == pytest.approx(M[5, 5])
    # Y_rdot = -Z_qdot (sway moves with v + x r, heave with w - x q), N_vdot = Y_rdot
    assert M[1, 5] == pytest.approx(-M[2, 4]) and M[5, 1] == pytest.approx(M[1, 5])
    # fins are aft of the CB: their coupling makes Prestero's Y_rdot = -M[1,5] positive
    assert -M[1, 5] > 0
    # each fin adds a semi-definite part; together they add sway, heave and roll inertia
    for F in am.fins:
        assert np.linalg.eigvalsh(F).min() > -1e-12
    assert sum(am.fins)[3, 3] > 0


def test_added_mass_scale_and_correction():
    p = load_vehicle('remus100')
    base = added_mass(p).M_A
    scaled = added_mass(p.replace(hydro=dataclasses.replace(p.hydro, added_mass_scale=1.3)))
    assert np.allclose(scaled.M_A, 1.3 * base)
    lamb = added_mass(p.replace(hydro=dataclasses.replace(p.hydro, elongation_correction='lamb')))
    # the elongation correction only ever lowers strip theory's transverse terms
    assert lamb.M_A[1, 1] < base[1, 1] and lamb.M_A[4, 4] < base[4, 4]
    assert lamb.M_A[0, 0] == pytest.approx(base[0, 0])


def test_C_A_is_skew_symmetric():
    M = added_mass(load_vehicle('remus100')).M_A
    rng = np.random.default_rng(1)
    for _ in range(20):
        nu = rng.normal(size=6)
        C = coriolis_added_mass(M, nu)
        assert np.allclose(C, -C.T, atol=0)
        assert abs(nu @ C @ nu) < 1e-12 * np.abs(C).max() * (nu @ nu)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match='A >= b'):
        lamb_factors(1.0, 2.0)
    with pytest.raises(ValueError, match='semi-axes'):
        lamb_factors(0.0, 1.0)
    p = load_vehicle('remus100')
    with pytest.raises(ValueError, match='elongation_correction'):
        hull_added_mass(HullGeometry(p.hull), 1000.0, 'pabsst')
