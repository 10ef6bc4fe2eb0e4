"""Static and pitot pressure ports on the hull (thesis 3.2.2), absolute pressure in Pa.

A port at body position r_p sits at depth -(z + (R r_p)_z) (DESIGN.md appendix A); out of the
water it reads the atmosphere. The pitot port adds the dynamic pressure 1/2 rho V^2 of the
forward flow at the port, V = max(0, (v_r + omega x r_p)_x) (flow from behind raises nothing).
The readings back to trial channels: `depth_from_static`, `speed_from_pitot`.
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.model import quaternion as Q
from lancelet_ros.sensors.noise import Sensor, spec_vector


def port_depth(eta: np.ndarray, r_port: np.ndarray) -> np.ndarray:
    """Depth (m, positive down) of a body point r_port: -(z + (R r_p)_z)."""
    eta = np.asarray(eta, dtype=float)
    return -(eta[..., 2] + Q.rotate(eta[..., 3:7], r_port)[..., 2])


def hydrostatic_pressure(depth: np.ndarray, p_atm: float, rho: float, g: float) -> np.ndarray:
    """p_atm + rho g depth, the atmosphere above the surface, Pa."""
    return p_atm + rho * g * np.maximum(np.asarray(depth, dtype=float), 0.0)


def port_forward_flow(nu_r: np.ndarray, r_port: np.ndarray) -> np.ndarray:
    """Forward (body x) water velocity past a port, m/s: (v_r + omega x r_p)_x."""
    nu_r = np.asarray(nu_r, dtype=float)
    return (nu_r[..., :3] + np.cross(nu_r[..., 3:6], r_port))[..., 0]


class StaticPort(Sensor):
    """Absolute static pressure at the port's `position`, Pa."""

    dim = 1
    unit = 'Pa'

    def __init__(self, name: str, spec: dict, rng: np.random.Generator, p_atm: float,
                 rho: float, gravity: float):
        super().__init__(name, spec, rng)
        self.position = spec_vector(spec, 'position', name, 3)
        self.p_atm, self.rho, self.gravity = float(p_atm), float(rho), float(gravity)

    def truth(self, eta, nu_r, nu, nu_dot):
        d = port_depth(eta, self.position)
        return hydrostatic_pressure(d, self.p_atm, self.rho, self.gravity)[:, None]


class PitotPort(StaticPort):
    """Total pressure at a forward-facing port: static at the port + 1/2 rho V^2, Pa."""

    def truth(self, eta, nu_r, nu, nu_dot):
        d = port_depth(eta, self.position)
        V = np.maximum(port_forward_flow(nu_r, self.position), 0.0)
        # out of the water there is no water dynamic pressure either
        q_dyn = np.where(d > 0.0, 0.5 * self.rho * V * V, 0.0)
        return (hydrostatic_pressure(d, self.p_atm, self.rho, self.gravity) + q_dyn)[:, None]


def depth_from_static(p_static: np.ndarray, p_atm: float, rho: float, g: float,
                      q: np.ndarray | None = None,
                      r_port: np.ndarray | None = None) -> np.ndarray:
    """Depth of the CB (m) from static pressure; with the attitude q, the port offset removed.

    depth_CB = -z = depth_port + (R r_p)_z. Without q the port is taken at the CB.
    """
    d = (np.asarray(p_static, dtype=float) - p_atm) / (rho * g)
    if q is not None and r_port is not None:
        d = d + Q.rotate(q, r_port)[..., 2]
    return d


def speed_from_pitot(p_total: np.ndarray, p_static: np.ndarray, rho: float,
                     g: float | None = None, q: np.ndarray | None = None,
                     r_pitot: np.ndarray | None = None,
                     r_static: np.ndarray | None = None) -> np.ndarray:
    """Speed through the water (m/s, >= 0): V = sqrt(2 max(0, p_t - p_s) / rho).

    The two ports sit at different heights, so p_t - p_s also holds rho g times their depth
    difference (3.5 cm on lancelet_4jet: 340 Pa, the dynamic pressure of 0.8 m/s). Given g, the
    attitude q and both port positions, that hydrostatic part is removed first.
    """
    dp = np.asarray(p_total, dtype=float) - np.asarray(p_static, dtype=float)
    if g is not None and q is not None and r_pitot is not None and r_static is not None:
        dz = Q.rotate(q, np.asarray(r_pitot, float) - np.asarray(r_static, float))[..., 2]
        dp = dp - rho * g * (-dz)      # the pitot port is -dz deeper than the static port
    return np.sqrt(2.0 * np.maximum(dp, 0.0) / rho)
