"""Myring hull geometry against closed forms (DESIGN.md appendix A)."""
import dataclasses
import math

import numpy as np
import pytest

from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.params import Hull, load_vehicle

# an untrimmed hull whose pieces have closed-form integrals: n = 2 makes the nose half a
# spheroid (volume 2/3 pi r^2 a, side area pi r a / 2 per side)
BASE = Hull(a=0.08, a_offset=0.0, b=0.30, c=0.12, c_offset=0.0, n=2.0, theta=0.30, d=0.07,
            x_cb=0.25, strips=40)


def _tail_poly(h: Hull) -> np.polynomial.Polynomial:
    t2 = 3 * h.d / (2 * h.c**2) - math.tan(h.theta) / h.c
    t3 = h.d / h.c**3 - math.tan(h.theta) / h.c**2
    return np.polynomial.Polynomial([h.d / 2, 0.0, -t2, t3])


def test_profile_points():
    g = HullGeometry(BASE)
    r = BASE.d / 2
    # nose tip, end of nose, mid-body, tail end (body x = x_cb - distance from nose)
    x = np.array([0.25, 0.25 - 0.08, 0.25 - 0.2, 0.25 - 0.5])
    assert np.allclose(g.radius(x), [0.0, r, r, 0.0], atol=1e-12)
    # nose at half its length: r sqrt(1 - 1/4)
    assert g.radius(np.array([0.25 - 0.04]))[0] == pytest.approx(r * math.sqrt(0.75))
    # tail slope at its end is -tan(theta): the half-angle the file asks for
    tail = _tail_poly(BASE).deriv()
    assert tail(BASE.c) == pytest.approx(-math.tan(BASE.theta))
    assert g.radius(np.array([1.0, -1.0])).tolist() == [0.0, 0.0]   # off the hull


def test_volume_and_areas_closed_form():
    g = HullGeometry(BASE)
    r, a, b, c = BASE.d / 2, BASE.a, BASE.b, BASE.c
    tail = _tail_poly(BASE)
    V = 2 / 3 * math.pi * r**2 * a + math.pi * r**2 * b + math.pi * (tail**2).integ()(c)
    Ap = math.pi * r * a / 2 + 2 * r * b + 2 * tail.integ()(c)
    assert g.volume == pytest.approx(V, rel=1e-10)
    # 2R has a square-root end at the nose tip: Gauss-Legendre is good to ~1e-7 there
    assert g.planform_area == pytest.approx(Ap, rel=1e-6)
    assert g.frontal_area == pytest.approx(math.pi * r**2)
    assert g.length == pytest.approx(0.5)


def test_wetted_area_of_cylinder_with_hemispherical_ends():
    # an n = 2 nose with a = d/2 is a hemisphere (2 pi r^2), the mid-body a cylinder
    # (2 pi r b); the tail by its own surface integral
    r = 0.05
    h = Hull(a=r, a_offset=0.0, b=0.4, c=0.3, c_offset=0.0, n=2.0, theta=0.2, d=2 * r,
             x_cb=0.3, strips=40)
    g = HullGeometry(h)
    # tail surface independently: 2 pi integral R sqrt(1 + R'^2)
    tail = _tail_poly(h)
    t = np.linspace(0, h.c, 200001)
    f = 2 * math.pi * tail(t) * np.sqrt(1 + tail.deriv()(t) ** 2)
    tail_area = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))
    expected = 2 * math.pi * r**2 + 2 * math.pi * r * 0.4 + tail_area
    assert g.wetted_area == pytest.approx(expected, rel=1e-4)


def test_trimmed_ends_shorten_the_hull():
    h = dataclasses.replace(BASE, a_offset=0.01, c_offset=0.02, x_cb=0.2)
    g = HullGeometry(h)
    assert g.length == pytest.approx(0.47)
    # the trimmed nose face has the untrimmed profile's radius at xi = a_offset
    r0 = BASE.d / 2 * math.sqrt(1 - ((0.01 - BASE.a) / BASE.a) ** 2)
    assert g.radius(np.array([g.x_nose - 1e-12]))[0] == pytest.approx(r0, rel=1e-6)
    assert g.x_nose - g.x_tail == pytest.approx(0.47)


def test_strips_cover_the_hull():
    g = HullGeometry(BASE)
    s = g.strips(40)
    assert s.dx.sum() == pytest.approx(g.length)
    assert s.x[0] < g.x_nose and s.x[-1] > g.x_tail and np.all(np.diff(s.x) < 0)
    # midpoint-rule volume from the strips is within 0.5 % of the exact one
    assert np.sum(math.pi * s.R**2 * s.dx) == pytest.approx(g.volume, rel=5e-3)


def test_cb_error_is_zero_at_the_centroid():
    g = HullGeometry(BASE)
    # centroid from the nose, computed independently by fine trapezoid on the profile
    xi = np.linspace(0, 0.5, 400001)
    R = g.radius(BASE.x_cb - xi)
    A = math.pi * R**2
    c0 = np.trapezoid(xi * A, xi) / np.trapezoid(A, xi)
    assert g.cb_error() == pytest.approx(BASE.x_cb - c0, abs=1e-6)
    g2 = HullGeometry(dataclasses.replace(BASE, x_cb=c0))
    assert abs(g2.cb_error()) < 1e-6


def test_remus_cb_agrees_with_its_profile():
    # Prestero's x_cb (0.611 m from the nose) vs the centroid of the Myring profile: within
    # 1 cm (0.75 % of the length), i.e. the file's origin is the CB
    g = HullGeometry(load_vehicle('remus100').hull)
    assert abs(g.cb_error()) < 0.01
    assert g.length == pytest.approx(1.3327)


@pytest.mark.parametrize('change, word', [
    ({'theta': 1.2}, 'theta'),          # tail cubic bulges beyond d/2
    ({'theta': 1.6}, 'theta'),          # beyond 90 degrees
    ({'n': 0.0}, 'n'),
    ({'d': -0.1}, 'd'),
    ({'a_offset': 0.09}, 'a_offset'),
    ({'c_offset': 0.2}, 'c_offset'),
    ({'x_cb': 0.6}, 'x_cb'),
])
def test_bad_geometry_raises(change, word):
    with pytest.raises(ValueError, match=word):
        HullGeometry(dataclasses.replace(BASE, **change))
