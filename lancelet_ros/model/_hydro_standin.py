"""TEMPORARY stand-in for lancelet_ros.model.hydrodynamics (being written by another helper).

Same interface (HydroModel(params).M_A, .wrench, .packed; hydro_wrench_nb) with a crude diagonal
added mass and linear + quadratic damping, so the vehicle can be built and tested before the
real water forces land. Delete once hydrodynamics.py exists.
"""
from __future__ import annotations

import numba as nb
import numpy as np


class HydroModel:
    def __init__(self, params):
        m = params.mass.m
        I = np.diag(params.mass.inertia)
        self.M_A = np.diag([0.05 * m, 0.9 * m, 0.9 * m, 0.0, 0.9 * I[1], 0.9 * I[2]])
        self.drag_scale = params.hydro.drag_scale
        self.packed = (np.array([0.5, 2.0, 2.0, 1e-3, 0.02, 0.02]),
                       np.array([1.5, 20.0, 20.0, -params.hydro.K_pp, 0.05, 0.05]))

    def wrench(self, nu_r, delta):
        return hydro_wrench_nb(np.asarray(nu_r, float), np.asarray(delta, float), self.M_A,
                               self.drag_scale, self.packed)


@nb.njit(cache=True)
def hydro_wrench_nb(nu_r, delta, M_A, drag_scale, packed):
    Dl, Dq = packed
    a = M_A @ nu_r
    out = np.empty(6)
    # -C_A(nu_r) nu_r with C_A from M_A (Fossen's m2c form)
    v, w, a1, a2 = nu_r[:3], nu_r[3:], a[:3], a[3:]
    out[:3] = np.cross(a1, w)
    out[3:] = np.cross(a1, v) + np.cross(a2, w)
    for i in range(6):
        out[i] -= drag_scale * (Dl[i] * nu_r[i] + Dq[i] * abs(nu_r[i]) * nu_r[i])
    return out
