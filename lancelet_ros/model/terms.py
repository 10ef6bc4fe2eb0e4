"""The named hydrodynamic terms (Prestero/Fossen notation) and the wrench of the damping terms.

A vehicle file's `coefficients:` section and a lumped vehicle's damping name these terms; the
derivative table (derivatives.py, `lancelet model coefficients`) prints them. Body FLU, SI,
rates per rad, signs as derivatives (a damping term that takes energy out is negative).

- Added mass, entries of M_A: `X_udot = -M_A[0, 0]`, ..., `Y_rdot = -M_A[1, 5]` (= N_vdot,
  M_A is symmetric), `Z_qdot = -M_A[2, 4]` (= M_wdot).
- Damping, each term c with a basis function phi of nu_r = [u, v, w, p, q, r] on one force
  component F_i (the column `force` of DAMPING), so F_i = c phi:
  * 'linear'    phi = x           (X_u, Y_v, ..., Y_r, N_v: Fossen's D_L; at rest, nu_r = 0)
  * 'quadratic' phi = x |x|       (X_uu, Y_vv, Y_rr, M_ww, ...: Fossen's D_Q and couplings)
  * 'speed'     phi = |u| x       (Y_uv, M_uq, ...: lift, proportional to the forward speed;
                                   |u| so that it damps backing up as going forward)
  The derivative table measures each term so that it is exactly c for its own basis function
  and exactly 0 for every other one (derivatives.py), so `c * phi` added to any model changes
  that one entry of the table by c and nothing else.
"""
from __future__ import annotations

import numpy as np

_U, _V, _W, _P, _Q, _R = range(6)

ADDED_MASS = {'X_udot': (0, 0), 'Y_vdot': (1, 1), 'Z_wdot': (2, 2), 'K_pdot': (3, 3),
              'M_qdot': (4, 4), 'N_rdot': (5, 5), 'Y_rdot': (1, 5), 'Z_qdot': (2, 4),
              'M_wdot': (4, 2), 'N_vdot': (5, 1)}
# the same entry of the symmetric M_A under two names
ADDED_MASS_PAIRS = (('Y_rdot', 'N_vdot'), ('Z_qdot', 'M_wdot'))

# (name, force index, velocity index, kind): the order of the coefficient vector `c`
DAMPING = (
    ('X_u', 0, _U, 'linear'), ('Y_v', 1, _V, 'linear'), ('Z_w', 2, _W, 'linear'),
    ('K_p', 3, _P, 'linear'), ('M_q', 4, _Q, 'linear'), ('N_r', 5, _R, 'linear'),
    ('Y_r', 1, _R, 'linear'), ('Z_q', 2, _Q, 'linear'), ('M_w', 4, _W, 'linear'),
    ('N_v', 5, _V, 'linear'),
    ('X_uu', 0, _U, 'quadratic'), ('Y_vv', 1, _V, 'quadratic'), ('Z_ww', 2, _W, 'quadratic'),
    ('K_pp', 3, _P, 'quadratic'), ('M_qq', 4, _Q, 'quadratic'), ('N_rr', 5, _R, 'quadratic'),
    ('Y_rr', 1, _R, 'quadratic'), ('Z_qq', 2, _Q, 'quadratic'), ('M_ww', 4, _W, 'quadratic'),
    ('N_vv', 5, _V, 'quadratic'),
    ('Y_uv', 1, _V, 'speed'), ('Z_uw', 2, _W, 'speed'), ('M_uw', 4, _W, 'speed'),
    ('N_uv', 5, _V, 'speed'), ('Y_ur', 1, _R, 'speed'), ('Z_uq', 2, _Q, 'speed'),
    ('M_uq', 4, _Q, 'speed'), ('N_ur', 5, _R, 'speed'),
)
N_DAMPING = len(DAMPING)
DAMPING_INDEX = {name: k for k, (name, _i, _j, _kind) in enumerate(DAMPING)}
# a lumped vehicle's linear_damping and quadratic_damping lists are these slices of c
LINEAR_DIAGONAL = slice(0, 6)        # X_u, Y_v, Z_w, K_p, M_q, N_r
QUADRATIC_DIAGONAL = slice(10, 16)   # X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr

NAMES = tuple(ADDED_MASS) + tuple(name for name, *_ in DAMPING)

# terms whose positive value adds energy to any motion along their own velocity (no
# conservative part contributes to them): they must be <= 0; the diagonal added mass too
DISSIPATIVE = ('X_u', 'Y_v', 'Z_w', 'K_p', 'M_q', 'N_r', 'X_uu', 'Y_vv', 'Z_ww', 'K_pp',
               'M_qq', 'N_rr', 'Y_uv', 'Z_uw')
DIAGONAL_ADDED_MASS = ('X_udot', 'Y_vdot', 'Z_wdot', 'K_pdot', 'M_qdot', 'N_rdot')

UNITS = {'X_udot': 'kg', 'Y_vdot': 'kg', 'Z_wdot': 'kg', 'K_pdot': 'kg m^2',
         'M_qdot': 'kg m^2', 'N_rdot': 'kg m^2', 'Y_rdot': 'kg m', 'Z_qdot': 'kg m',
         'M_wdot': 'kg m', 'N_vdot': 'kg m',
         'X_u': 'kg/s', 'Y_v': 'kg/s', 'Z_w': 'kg/s', 'K_p': 'kg m^2/s', 'M_q': 'kg m^2/s',
         'N_r': 'kg m^2/s', 'Y_r': 'kg m/s', 'Z_q': 'kg m/s', 'M_w': 'kg m/s', 'N_v': 'kg m/s',
         'X_uu': 'kg/m', 'Y_vv': 'kg/m', 'Z_ww': 'kg/m',
         'Y_rr': 'kg m', 'Z_qq': 'kg m', 'M_ww': 'kg', 'N_vv': 'kg', 'M_qq': 'kg m^2',
         'N_rr': 'kg m^2', 'K_pp': 'kg m^2', 'Y_uv': 'kg/m', 'Z_uw': 'kg/m', 'M_uw': 'kg',
         'N_uv': 'kg', 'Y_ur': 'kg', 'Z_uq': 'kg', 'M_uq': 'kg m', 'N_ur': 'kg m'}


def basis(kind: str, u: float, x: float) -> float:
    """phi of a damping term of `kind` at surge speed u and its own velocity x."""
    if kind == 'linear':
        return x
    if kind == 'quadratic':
        return x * abs(x)
    if kind == 'speed':
        return abs(u) * x
    raise ValueError(f"term kind must be linear, quadratic or speed, got {kind!r}")


def damping_wrench(c: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
    """sum_k c_k phi_k(nu_r) on its force component, (6,) N and N m (reference path; the
    numba kernel is hydrodynamics.damping_wrench_add_nb)."""
    nu_r = np.asarray(nu_r, dtype=float)
    out = np.zeros(6)
    for k, (_name, i, j, kind) in enumerate(DAMPING):
        out[i] += c[k] * basis(kind, nu_r[0], nu_r[j])
    return out

