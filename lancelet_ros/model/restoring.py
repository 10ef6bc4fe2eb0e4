"""Gravity and buoyancy, g(q) in body axes from the attitude quaternion (DESIGN.md section 3).

    f_g = R^T [0, 0, -W],  f_b = R^T [0, 0, B],  g(q) = -[f_g + f_b; r_G x f_g + r_B x f_b]

with r_B = 0 (the body origin is the CB) under water; at the free surface B and r_B are those
of the submerged part (surface.py). ENU: z up, so the weight points along -z.
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.model.params import VehicleParams


def displaced_volume(params: VehicleParams) -> float:
    """The displaced volume (m^3): a lumped vehicle's `lumped.volume`, else the hull's."""
    if params.lumped is not None:
        return params.lumped.volume
    from lancelet_ros.model.hull import HullGeometry
    return float(HullGeometry(params.hull).volume)


def weight_and_buoyancy(params: VehicleParams) -> tuple[float, float]:
    """(W, B) in N: W = m g - buoyancy_offset; B = the file's buoyancy, else rho (V + the
    appendages' volumes) g.

    The offset (`--inject buoyancy_offset=N`, B - W grows by N) is a change of weight at the
    CG, not of displaced volume: an added or lost weight pulls as hard with the vehicle at the
    surface as below it, where buoyancy scales with the submerged part."""
    g = params.fluid.gravity
    W = params.mass.m * g - params.mass.buoyancy_offset
    if params.mass.buoyancy is not None:
        B = params.mass.buoyancy
    else:
        V_app = sum(a.volume for a in params.appendages)
        B = params.fluid.density * (displaced_volume(params) + V_app) * g
    return W, B


def restoring_force(q: np.ndarray, W: float, B: float, r_G: np.ndarray,
                    x_B: float = 0.0) -> np.ndarray:
    """g(q) (6,), N and N m, for a unit scalar-first quaternion q (body -> ENU).

    B acts at r_B = (x_B, 0, 0): 0 (the CB) when submerged; at the free surface B and x_B are
    those of the submerged part (lancelet_ros.model.surface).
    """
    w, x, y, z = q
    # third row of R (body -> ENU) is R^T e_z: the earth's up axis in body coordinates
    up = np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])
    f_g = -W * up
    f_b = B * up
    out = np.empty(6)
    out[:3] = -(f_g + f_b)
    out[3:] = -(np.cross(r_G, f_g) + np.cross([x_B, 0.0, 0.0], f_b))
    return out
