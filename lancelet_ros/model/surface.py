"""The free surface z = 0 (ENU): buoyancy of the submerged part only, waves radiated at it.

Per hull strip i (body x_i, radius R_i, width dx_i, volume V_i = pi R_i^2 dx_i):

- its centre is at depth d_i = -(z + up_x x_i), up = R^T e_z the earth's up axis in body axes;
- its submerged fraction is the circle-segment area fraction of an effective circle of radius
  a_i = sqrt(R_i^2 (1 - up_x^2) + (dx_i/2)^2 up_x^2): the section itself when the hull is
  level, a slab of the strip's width when it is vertical, smooth in between. With
  t = clip(d_i / a_i, -1, 1): f_i = 1/2 + (asin t + t sqrt(1 - t^2)) / pi (C1 in depth);
- buoyancy B_sub = B sum w_i f_i with w_i = V_i / sum V, acting along up through the strip
  centre (pressure on a circular section passes through its centre), at the lever
  l_i = x_i - sum w_j x_j, so a fully submerged hull has exactly B at the CB (the file's x_cb)
  and a surfacing one loses the buoyancy of the strips that leave the water;
- the crossflow drag of each strip is scaled by f_i, the hull's axial drag and body lift by
  the submerged volume fraction (hydrodynamics.py);
- wave radiation: a strip piercing the surface radiates waves when it moves vertically, a
  linear damping on its vertical velocity, dF = -b_i (up . V_i) along up, with
  b_i = C_RAD rho sqrt(2 g a_i) (2/pi) V_i (1 - t^2) / a_i: at half submergence the strip's
  waterplane area (2/pi) V_i sqrt(1 - t^2) / a_i times sqrt(g chord); the waterplane factor is
  squared, (1 - t^2) instead of sqrt(1 - t^2), so that b is smooth (Lipschitz) in depth where
  the strip just leaves or enters the water. C_RAD = 0.45 gives a half-submerged circular
  section about 0.25 of critical damping in heave (with its added mass equal to its
  displaced mass), the order of Ursell's (1949) semicircle at resonance.
  Without it only the quadratic crossflow drag damps a floating hull, so it bobs for minutes.

Not modelled: added mass and C_A near the surface (kept at their deep-water values), the
thrusters' and fins' emergence, waves arriving from elsewhere.
"""
from __future__ import annotations

import math

import numpy as np

from lancelet_ros.model.hull import HullStrips

C_RAD = 0.45


class FreeSurface:
    """Submergence of the hull strips and the forces that follow from it (reference path).

    .packed (SURF_N rows, n) feeds the numba kernels: see SURF_* for its rows.
    """

    def __init__(self, strips: HullStrips, density: float, gravity: float):
        x, dx, R = (np.asarray(a, dtype=float) for a in (strips.x, strips.dx, strips.R))
        V = math.pi * R**2 * dx
        self.x, self.R2, self.h2 = x, R**2, (0.5 * dx) ** 2
        self.w = V / V.sum()
        self.lever = x - float(self.w @ x)
        self.k_area = 2.0 / math.pi * V                     # A_i = k_area sqrt(1-t^2) / a_i
        self.k_rad = C_RAD * density * math.sqrt(gravity)
        # below this CB height every strip is under water whatever the attitude
        self.z_deep = -float(np.max(np.abs(x)) + math.sqrt(np.max(self.R2) + np.max(self.h2)))
        self.packed = np.ascontiguousarray(np.stack([
            self.x, self.R2, self.h2, self.w, self.lever, self.k_area,
            np.full_like(x, self.k_rad), np.full_like(x, self.z_deep)]))

    def state(self, z: float, up: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray]:
        """(f (n,), wet, x_B, b (n,)) at CB height z (m, ENU) and body up axis `up` (3,).

        f: each strip's submerged fraction; wet = sum w_i f_i (1 exactly when submerged);
        x_B: body x of the submerged buoyancy's line of action, m; b: radiation damping, kg/s.
        """
        n = len(self.x)
        if z <= self.z_deep:
            return np.ones(n), 1.0, 0.0, np.zeros(n)
        ux = float(up[0])
        a = np.sqrt(self.R2 * (1.0 - ux * ux) + self.h2 * ux * ux)
        d = -(z + ux * self.x)
        t = np.clip(d / a, -1.0, 1.0)
        s = np.sqrt(1.0 - t * t)
        f = 0.5 + (np.arcsin(t) + t * s) / math.pi
        dry = self.w * (1.0 - f)
        wet = 1.0 - float(dry.sum())
        x_B = -float(dry @ self.lever) / wet if wet > 0.0 else 0.0
        b = self.k_rad * np.sqrt(2.0 * a) * self.k_area * (1.0 - t * t) / a
        return f, wet, x_B, b

    def radiation(self, nu_r: np.ndarray, up: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Wave-radiation damping wrench (6,) of the strips with coefficients b (kg/s)."""
        u, v, w, _p, q, r = nu_r
        x = self.x
        vz = up[0] * u + up[1] * (v + r * x) + up[2] * (w - q * x)   # up . (v + omega x r_i)
        F = -b * vz                                                   # along up, per strip
        Fs, Fx = float(F.sum()), float((F * x).sum())
        # sum of r_i x (F_i up) with r_i = (x_i, 0, 0)
        return np.array([Fs * up[0], Fs * up[1], Fs * up[2], 0.0, -Fx * up[2], Fx * up[1]])
