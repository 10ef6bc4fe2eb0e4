"""Hydrodynamic derivatives by Taylor expansion of the force model itself (thesis 2.6).

About straight, level motion nu0 = [U, 0, 0, 0, 0, 0] at the trim speed U, by numerical
differences of `HydroModel.wrench` ('total': C_A included, as Prestero's combined table) or
`HydroModel.damping` ('damping': damping and lift alone).  No derivative is written by hand:
change the force model and the table follows.  Prestero's (2001) notation and definitions, SI:

- added mass (from M_A, which neither wrench contains): X_udot = -M_A[0, 0], ...,
  Y_rdot = -M_A[1, 5], Z_qdot = -M_A[2, 4], M_wdot = -M_A[4, 2], N_vdot = -M_A[5, 1];
- quadratic, F = F_xx x|x|: F_xx = 1/2 d2F/dx2 at x = 0+ (one-sided second difference, so an
  odd term a x + b x|x| gives b exactly); X_uu = 1/2 d2X/du2 at u = U (X = X_uu u|u|);
- linear in u, F = F_ux u x: F_ux = (dF/dx at x = 0) / U (central difference).

Signs: FLU and Prestero's FRD give the same numbers for a body of revolution (both flip
v, w, q, r and Y, Z, M, N: each derivative here has an even number of flipped symbols, e.g.
Z_uq: Z and q flip, u does not), so the table compares directly.
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.model.hydrodynamics import HydroModel

# (name, force index, velocity index) ----------------------------------------------------------
_U, _V, _W, _P, _Q, _R = range(6)
ADDED_MASS = {'X_udot': (0, 0), 'Y_vdot': (1, 1), 'Z_wdot': (2, 2), 'K_pdot': (3, 3),
              'M_qdot': (4, 4), 'N_rdot': (5, 5), 'Y_rdot': (1, 5), 'Z_qdot': (2, 4),
              'M_wdot': (4, 2), 'N_vdot': (5, 1)}
QUADRATIC = {'Y_vv': (1, _V), 'Z_ww': (2, _W), 'Y_rr': (1, _R), 'Z_qq': (2, _Q),
             'M_ww': (4, _W), 'N_vv': (5, _V), 'M_qq': (4, _Q), 'N_rr': (5, _R),
             'K_pp': (3, _P)}
LINEAR_U = {'Y_uv': (1, _V), 'Z_uw': (2, _W), 'M_uw': (4, _W), 'N_uv': (5, _V),
            'Y_ur': (1, _R), 'Z_uq': (2, _Q), 'M_uq': (4, _Q), 'N_ur': (5, _R)}
KEYS = (list(ADDED_MASS) + ['X_uu'] + list(QUADRATIC) + list(LINEAR_U))

UNITS = {'X_udot': 'kg', 'Y_vdot': 'kg', 'Z_wdot': 'kg', 'K_pdot': 'kg m^2',
         'M_qdot': 'kg m^2', 'N_rdot': 'kg m^2', 'Y_rdot': 'kg m', 'Z_qdot': 'kg m',
         'M_wdot': 'kg m', 'N_vdot': 'kg m', 'X_uu': 'kg/m', 'Y_vv': 'kg/m', 'Z_ww': 'kg/m',
         'Y_rr': 'kg m', 'Z_qq': 'kg m', 'M_ww': 'kg', 'N_vv': 'kg', 'M_qq': 'kg m^2',
         'N_rr': 'kg m^2', 'K_pp': 'kg m^2', 'Y_uv': 'kg/m', 'Z_uw': 'kg/m', 'M_uw': 'kg',
         'N_uv': 'kg', 'Y_ur': 'kg', 'Z_uq': 'kg', 'M_uq': 'kg m', 'N_ur': 'kg m'}

# Prestero (2001), REMUS 100, table 4.2 ("combined" nonlinear maneuvering coefficients, FRD,
# SI; per rad where rates appear); also quoted in Fossen's remus100 models
PRESTERO_REMUS100 = {
    'X_udot': -0.93, 'Y_vdot': -35.5, 'Z_wdot': -35.5, 'K_pdot': -1.41e-2, 'M_qdot': -4.88,
    'N_rdot': -4.88, 'Y_rdot': 1.93, 'Z_qdot': -1.93, 'M_wdot': -1.93, 'N_vdot': 1.93,
    'X_uu': -1.62, 'Y_vv': -131.0, 'Z_ww': -131.0, 'Y_rr': 0.632, 'Z_qq': -0.632,
    'M_ww': 3.18, 'N_vv': -3.18, 'M_qq': -9.40, 'N_rr': -9.40, 'K_pp': -1.30e-3,
    'Y_uv': -28.6, 'Z_uw': -28.6, 'M_uw': 24.0, 'N_uv': -24.0,
    'Y_ur': 5.22, 'Z_uq': -5.22, 'M_uq': -2.00, 'N_ur': -2.00,
}

PARTS = ('total', 'damping')


def derivatives(model: HydroModel, speed: float | None = None, part: str = 'total',
                rel_step: float = 0.02) -> dict[str, float]:
    """The derivative table {Prestero key: value, SI} of `model` about surge at `speed`.

    speed: trim U in m/s (default the model's trim speed); part: 'total' or 'damping';
    rel_step: difference step as a fraction of U (rates: of U / (l/2)).
    """
    if part not in PARTS:
        raise ValueError(f"part must be 'total' or 'damping', got {part!r}")
    U = model.coefficients.trim_speed if speed is None else float(speed)
    if not U > 0:
        raise ValueError(f'trim speed must be > 0 m/s, got {U!r}')
    if not 0 < rel_step < 0.5:
        raise ValueError(f'rel_step must be in (0, 0.5), got {rel_step!r}')
    force = model.wrench if part == 'total' else model.damping
    half_length = 0.5 * model.geometry.length
    steps = np.array([U, U, U, U / half_length, U / half_length, U / half_length]) * rel_step
    nu0 = np.array([U, 0.0, 0.0, 0.0, 0.0, 0.0])

    def F(k: int, x: float) -> np.ndarray:
        nu = nu0.copy()
        nu[k] += x
        return force(nu)

    out: dict[str, float] = {}
    for name, (i, j) in ADDED_MASS.items():
        out[name] = -float(model.M_A[i, j])
    h = steps[_U]
    out['X_uu'] = float((F(_U, h)[0] - 2.0 * F(_U, 0.0)[0] + F(_U, -h)[0]) / (2.0 * h**2))
    for name, (i, k) in QUADRATIC.items():
        h = steps[k]
        f0, f1, f2 = F(k, 0.0)[i], F(k, h)[i], F(k, 2.0 * h)[i]
        out[name] = float((f0 - 2.0 * f1 + f2) / (2.0 * h**2))
    for name, (i, k) in LINEAR_U.items():
        h = 1e-3 * steps[k] / rel_step          # small: the quadratic parts cancel anyway
        out[name] = float((F(k, h)[i] - F(k, -h)[i]) / (2.0 * h) / U)
    return {k: out[k] for k in KEYS}


def derivative_table(model: HydroModel, speed: float | None = None) -> dict:
    """{'speed': U, 'total': {...}, 'damping': {...}} for the CLI and its JSON."""
    U = model.coefficients.trim_speed if speed is None else float(speed)
    return {'speed': U, 'total': derivatives(model, U, 'total'),
            'damping': derivatives(model, U, 'damping')}
