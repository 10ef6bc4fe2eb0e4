"""Rigid-body mass and Coriolis matrices about the CB origin (Fossen 2011, section 3.3).

The body origin is the centre of buoyancy; the CG sits at r_G from it, and the inertia tensor
is given about the origin (the CB), as the vehicle file states it.
"""
from __future__ import annotations

import numpy as np


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]],
                     [a[2], 0.0, -a[0]],
                     [-a[1], a[0], 0.0]])


def mass_matrix(m: float, r_G: np.ndarray, I_o: np.ndarray) -> np.ndarray:
    """M_RB (6, 6), kg and kg m^2: [[m I, -m S(r_G)], [m S(r_G), I_o]] (Fossen eq. 3.44)."""
    S = skew(np.asarray(r_G, dtype=float))
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[:3, 3:] = -m * S
    M[3:, :3] = m * S
    M[3:, 3:] = np.asarray(I_o, dtype=float)
    return M


def coriolis_matrix(m: float, r_G: np.ndarray, I_o: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C_RB(nu) (6, 6), skew-symmetric and independent of the linear velocity.

    Fossen (2011) eq. 3.57: [[m S(w), -m S(w) S(r_G)], [m S(r_G) S(w), -S(I_o w)]], w = nu[3:6].
    """
    w = np.asarray(nu, dtype=float)[3:6]
    Sw = skew(w)
    Sr = skew(np.asarray(r_G, dtype=float))
    C = np.zeros((6, 6))
    C[:3, :3] = m * Sw
    C[:3, 3:] = -m * Sw @ Sr
    C[3:, :3] = m * Sr @ Sw
    C[3:, 3:] = -skew(np.asarray(I_o, dtype=float) @ w)
    return C
