"""Myring hull geometry (thesis 3.1.1, DESIGN.md appendix A): radius, strips, areas, volume.

Coordinates: `xi` runs aft from the tip of the *untrimmed* Myring profile, so the nose and tail
formulas read as published; the physical hull occupies `a_offset <= xi <= a + b + c - c_offset`.
Body x (FLU, origin at the CB) is `x = x_cb - x_from_nose` with `x_from_nose = xi - a_offset`,
so the nose is at positive x and the tail at negative x.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lancelet_ros.model.params import Hull

# Gauss-Legendre nodes per hull section (nose, mid-body, tail): the profiles are smooth inside
# each section, so 64 nodes integrate R^2, x R^2, x^2 R^2 to round-off for n = 2.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)


@dataclass(frozen=True)
class HullStrips:
    """Equal-width hull strips for damping: centres (body x, m), widths (m), radii (m)."""
    x: np.ndarray
    dx: np.ndarray
    R: np.ndarray


class HullGeometry:
    """The Myring profile of a `Hull` record in body coordinates, with its integral properties.

    Raises ValueError naming the parameter when the profile is not a valid hull (a tail whose
    cubic leaves [0, d/2], a nose exponent <= 0, offsets longer than their sections).
    """

    def __init__(self, hull: Hull):
        self.hull = hull
        h = hull
        for name in ('a', 'c', 'd', 'n'):
            if not getattr(h, name) > 0.0:
                raise ValueError(f'hull.{name} must be > 0, got {getattr(h, name)!r}')
        if h.b < 0.0:
            raise ValueError(f'hull.b must be >= 0, got {h.b!r}')
        if not 0.0 <= h.a_offset < h.a:
            raise ValueError(f'hull.a_offset must be in [0, a = {h.a}), got {h.a_offset!r}')
        if not 0.0 <= h.c_offset < h.c:
            raise ValueError(f'hull.c_offset must be in [0, c = {h.c}), got {h.c_offset!r}')
        if not 0.0 <= h.theta < math.pi / 2:
            raise ValueError(f'hull.theta must be in [0, pi/2), got {h.theta!r}')
        self.length = h.a + h.b + h.c - h.a_offset - h.c_offset
        if not 0.0 < h.x_cb < self.length:
            raise ValueError(f'hull.x_cb must lie on the hull (0, {self.length:.4g}) m, '
                             f'got {h.x_cb!r}')
        # Myring tail coefficients: r = d/2 - t2 xi_t^2 + t3 xi_t^3 (appendix A)
        tan_t = math.tan(h.theta)
        self._t2 = 3.0 * h.d / (2.0 * h.c**2) - tan_t / h.c
        self._t3 = h.d / h.c**3 - tan_t / h.c**2
        xt = np.linspace(0.0, h.c - h.c_offset, 401)
        rt = h.d / 2 - self._t2 * xt**2 + self._t3 * xt**3
        if np.any(rt < -1e-12) or np.any(rt > h.d / 2 * (1 + 1e-9)):
            raise ValueError(
                f'hull.theta = {h.theta:.4g} rad with c = {h.c:.4g} m, d = {h.d:.4g} m makes the '
                f'Myring tail radius leave [0, d/2] (min {rt.min():.4g}, max {rt.max():.4g} m)')
        # ends of the three sections in xi, trimmed
        self._xi0 = h.a_offset
        self._xi1 = h.a
        self._xi2 = h.a + h.b
        self._xi3 = h.a + h.b + h.c - h.c_offset
        self.x_nose = h.x_cb                  # body x of the nose tip, m
        self.x_tail = h.x_cb - self.length    # body x of the (trimmed) tail end, m

    # ---- profile ------------------------------------------------------------------------------

    def xi_of_x(self, x):
        """Untrimmed-profile coordinate xi (m from the virtual Myring tip) of body x."""
        return self.hull.x_cb - np.asarray(x, dtype=float) + self.hull.a_offset

    def radius_xi(self, xi) -> np.ndarray:
        """Myring radius R(xi), m; zero off the hull."""
        h = self.hull
        xi = np.asarray(xi, dtype=float)
        R = np.zeros_like(xi)
        nose = (xi >= self._xi0) & (xi < self._xi1)
        g = np.clip(1.0 - ((xi[nose] - h.a) / h.a) ** 2, 0.0, 1.0)
        R[nose] = 0.5 * h.d * g ** (1.0 / h.n)
        mid = (xi >= self._xi1) & (xi <= self._xi2)
        R[mid] = 0.5 * h.d
        tail = (xi > self._xi2) & (xi <= self._xi3)
        t = xi[tail] - self._xi2
        R[tail] = np.maximum(0.5 * h.d - self._t2 * t**2 + self._t3 * t**3, 0.0)
        return R

    def radius(self, x) -> np.ndarray:
        """Hull radius R at body x (m), zero off the hull."""
        return self.radius_xi(self.xi_of_x(x))

    def _slope_xi(self, xi: np.ndarray) -> np.ndarray:
        """dR/dxi, analytic; infinite at an untrimmed nose tip (callers use R dR/dxi there)."""
        h = self.hull
        s = np.zeros_like(xi)
        nose = (xi >= self._xi0) & (xi < self._xi1)
        u = (xi[nose] - h.a) / h.a
        g = np.maximum(1.0 - u**2, 1e-300)
        s[nose] = 0.5 * h.d / h.n * g ** (1.0 / h.n - 1.0) * (-2.0 * u / h.a)
        tail = (xi > self._xi2) & (xi <= self._xi3)
        t = xi[tail] - self._xi2
        s[tail] = -2.0 * self._t2 * t + 3.0 * self._t3 * t**2
        return s

    # ---- integrals ----------------------------------------------------------------------------

    def _nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """Quadrature nodes (xi) and weights over the three trimmed sections."""
        xs, ws = [], []
        for lo, hi in ((self._xi0, self._xi1), (self._xi1, self._xi2), (self._xi2, self._xi3)):
            if hi > lo:
                xs.append(0.5 * (hi - lo) * _GL_X + 0.5 * (hi + lo))
                ws.append(0.5 * (hi - lo) * _GL_W)
        return np.concatenate(xs), np.concatenate(ws)

    def integrate(self, f) -> float:
        """Integral over the hull length of f(x_body, R) dx, by Gauss-Legendre per section."""
        xi, w = self._nodes()
        x = self.hull.x_cb + self.hull.a_offset - xi
        return float(np.sum(w * f(x, self.radius_xi(xi))))

    @property
    def volume(self) -> float:
        """Displaced volume, m^3."""
        return self.integrate(lambda x, R: math.pi * R**2)

    @property
    def planform_area(self) -> float:
        """Projected side area, integral of 2 R dx, m^2."""
        return self.integrate(lambda x, R: 2.0 * R)

    @property
    def frontal_area(self) -> float:
        """Largest cross-section, pi d^2 / 4, m^2."""
        return math.pi * self.hull.d**2 / 4.0

    @property
    def wetted_area(self) -> float:
        """Surface area of revolution plus the flat trimmed ends, m^2."""
        xi, w = self._nodes()
        R = self.radius_xi(xi)
        RdR = R * self._slope_xi(xi)           # finite even where dR/dxi is not
        side = float(np.sum(w * 2.0 * math.pi * np.sqrt(R**2 + RdR**2)))
        ends = math.pi * (self.radius_xi(np.array([self._xi0]))[0] ** 2
                          + self.radius_xi(np.array([self._xi3]))[0] ** 2)
        return side + ends

    def side_area(self, xi_lo: float, xi_hi: float) -> float:
        """Surface area of revolution between xi_lo and xi_hi (m, untrimmed-profile
        coordinates) within one of the nose, mid-body and tail, m^2; no flat ends."""
        if not xi_hi > xi_lo:
            return 0.0
        xi = 0.5 * (xi_hi - xi_lo) * _GL_X + 0.5 * (xi_hi + xi_lo)
        w = 0.5 * (xi_hi - xi_lo) * _GL_W
        R = self.radius_xi(xi)
        RdR = R * self._slope_xi(xi)           # finite even where dR/dxi is not
        return float(np.sum(w * 2.0 * math.pi * np.sqrt(R**2 + RdR**2)))

    @property
    def x_centroid(self) -> float:
        """Body x of the centroid of volume, m; 0 when x_cb is at the centroid."""
        return self.integrate(lambda x, R: x * math.pi * R**2) / self.volume

    def cb_error(self) -> float:
        """How far the file's x_cb is from the centroid of volume, m (+: x_cb is aft of it).

        The body origin is meant to be the CB, i.e. the centroid of the displaced volume; a
        nonzero value means the file's x_cb disagrees with its own hull by that much.
        """
        return self.x_centroid

    @property
    def fineness(self) -> float:
        """Length over diameter, l/d."""
        return self.length / self.hull.d

    def surface_triangles(self, n_x: int = 48, n_around: int = 24) -> np.ndarray:
        """The hull surface as triangles (n, 3 vertices, xyz) in body FLU, m: the Myring
        profile revolved about x at `n_x` stations (cosine-spaced, finer at the ends) and
        `n_around` angles; for drawing (a visualization_msgs/Marker TRIANGLE_LIST)."""
        if n_x < 2 or n_around < 3:
            raise ValueError(f'surface_triangles needs n_x >= 2 and n_around >= 3, got '
                             f'{n_x}, {n_around}')
        s = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n_x)))
        x = self.x_nose - s * self.length
        r = self.radius(x)
        phi = np.linspace(0.0, 2.0 * np.pi, n_around + 1)
        ring = np.stack([np.broadcast_to(x[:, None], (n_x, n_around + 1)),
                         r[:, None] * np.cos(phi), r[:, None] * np.sin(phi)], axis=-1)
        a, b = ring[:-1, :-1], ring[:-1, 1:]          # station i, angles j and j + 1
        c, d = ring[1:, :-1], ring[1:, 1:]            # station i + 1
        tris = np.concatenate([np.stack([a, c, b], axis=-2), np.stack([b, c, d], axis=-2)])
        return tris.reshape(-1, 3, 3)

    def strips(self, n: int | None = None) -> HullStrips:
        """`n` equal-width strips over the hull (default hull.strips), nose first."""
        n = self.hull.strips if n is None else int(n)
        if n < 1:
            raise ValueError(f'strip count must be >= 1, got {n}')
        edges = np.linspace(self.x_nose, self.x_tail, n + 1)
        x = 0.5 * (edges[:-1] + edges[1:])
        dx = np.full(n, self.length / n)
        return HullStrips(x=x, dx=dx, R=self.radius(x))
