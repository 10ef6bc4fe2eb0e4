"""Hydrodynamic derivatives by Taylor expansion of the force model itself (thesis 2.6).

By numerical differences of a model's `wrench` ('total': C_A included, as Prestero's combined
table) or `damping` ('damping': damping and lift alone), about straight, level motion
nu0 = [U, 0, 0, 0, 0, 0] at the trim speed U, or about rest for the linear terms. No derivative
is written by hand: change the force model and the table follows. The terms and their basis
functions are those of lancelet_ros.model.terms; Prestero's (2001) notation, SI:

- added mass (from M_A, which neither wrench contains): X_udot = -M_A[0, 0], ...,
  Y_rdot = -M_A[1, 5], Z_qdot = -M_A[2, 4], M_wdot = -M_A[4, 2], N_vdot = -M_A[5, 1];
- linear, F = F_x x (X_u, Y_v, ..., N_v): dF/dx at rest, nu_r = 0 (Fossen's D_L; zero for a
  hull, whose damping is quadratic or grows with u);
- quadratic, F = F_xx x|x|: F_xx = 1/2 d2F/dx2 at x = 0+ about trim (one-sided second
  difference, so an odd term a x + b x|x| gives b exactly); X_uu = 1/2 d2X/du2 at u = U;
- speed, F = F_ux |u| x: F_ux = (dF/dx at trim - dF/dx at rest) / U; the linearised derivative
  at the trim speed, what a linear manoeuvring model or a regression about U measures, is
  F_x + U F_ux.
Slopes are central differences with one Richardson step (2 D(h) - D(2h)), exact for
a x + b x|x|: so each term of terms.py's basis gives exactly its own coefficient and zero for
every other term (to round-off), which is what lets `coefficients:` overrides be exact.

Signs: FLU and Prestero's FRD give the same numbers for a body of revolution (both flip
v, w, q, r and Y, Z, M, N: each derivative here has an even number of flipped symbols, e.g.
Z_uq: Z and q flip, u does not), so the table compares directly.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from lancelet_ros.model.terms import ADDED_MASS, DAMPING, UNITS  # noqa: F401 (re-exported)

_U, _V, _W, _P, _Q, _R = range(6)
_KIND = {name: (i, j, kind) for name, i, j, kind in DAMPING}
LINEAR = {name: (i, j) for name, i, j, kind in DAMPING if kind == 'linear'}
QUADRATIC = {'Y_vv': (1, _V), 'Z_ww': (2, _W), 'Y_rr': (1, _R), 'Z_qq': (2, _Q),
             'M_ww': (4, _W), 'N_vv': (5, _V), 'M_qq': (4, _Q), 'N_rr': (5, _R),
             'K_pp': (3, _P)}
LINEAR_U = {'Y_uv': (1, _V), 'Z_uw': (2, _W), 'M_uw': (4, _W), 'N_uv': (5, _V),
            'Y_ur': (1, _R), 'Z_uq': (2, _Q), 'M_uq': (4, _Q), 'N_ur': (5, _R)}
KEYS = list(ADDED_MASS) + list(LINEAR) + ['X_uu'] + list(QUADRATIC) + list(LINEAR_U)

# Prestero (2001), REMUS 100, table 4.2 ("combined" nonlinear maneuvering coefficients, FRD,
# SI; per rad where rates appear); also quoted in Fossen's remus100 models. His table has no
# linear terms at rest (the keys of LINEAR).
PRESTERO_REMUS100 = {
    'X_udot': -0.93, 'Y_vdot': -35.5, 'Z_wdot': -35.5, 'K_pdot': -1.41e-2, 'M_qdot': -4.88,
    'N_rdot': -4.88, 'Y_rdot': 1.93, 'Z_qdot': -1.93, 'M_wdot': -1.93, 'N_vdot': 1.93,
    'X_uu': -1.62, 'Y_vv': -131.0, 'Z_ww': -131.0, 'Y_rr': 0.632, 'Z_qq': -0.632,
    'M_ww': 3.18, 'N_vv': -3.18, 'M_qq': -9.40, 'N_rr': -9.40, 'K_pp': -1.30e-3,
    'Y_uv': -28.6, 'Z_uw': -28.6, 'M_uw': 24.0, 'N_uv': -24.0,
    'Y_ur': 5.22, 'Z_uq': -5.22, 'M_uq': -2.00, 'N_ur': -2.00,
}

PARTS = ('total', 'damping')


def term_values(force: Callable[[np.ndarray], np.ndarray], names: Iterable[str], U: float,
                length: float, rel_step: float = 0.02) -> dict[str, float]:
    """{name: value} of the damping terms `names` (terms.DAMPING) of `force(nu_r) -> (6,)`.

    U: trim speed, m/s (> 0); length: the vehicle's length, m (rate steps are U / (l/2));
    rel_step: the quadratic terms' difference step as a fraction of U (rates: of U / (l/2)).
    """
    if not U > 0:
        raise ValueError(f'trim speed must be > 0 m/s, got {U!r}')
    if not 0 < rel_step < 0.5:
        raise ValueError(f'rel_step must be in (0, 0.5), got {rel_step!r}')
    scale = np.array([U, U, U, 2.0 * U / length, 2.0 * U / length, 2.0 * U / length])
    trim = np.array([U, 0.0, 0.0, 0.0, 0.0, 0.0])
    rest = np.zeros(6)
    memo: dict = {}

    def F(base: np.ndarray, k: int, x: float) -> np.ndarray:
        key = (base[0], k, x)
        if key not in memo:
            nu = base.copy()
            nu[k] += x
            memo[key] = np.asarray(force(nu), dtype=float)
        return memo[key]

    def slope(base: np.ndarray, i: int, k: int) -> float:
        h = 1e-3 * scale[k]                     # small: Richardson removes the x|x| part

        def d(s):
            return (F(base, k, s)[i] - F(base, k, -s)[i]) / (2.0 * s)
        return 2.0 * d(h) - d(2.0 * h)

    out = {}
    for name in names:
        if name not in _KIND:
            raise ValueError(f'{name!r} is not a damping term; known: {", ".join(_KIND)}')
        i, k, kind = _KIND[name]
        h = rel_step * scale[k]
        if kind == 'linear':
            out[name] = float(slope(rest, i, k))
        elif kind == 'speed':
            out[name] = float((slope(trim, i, k) - slope(rest, i, k)) / U)
        elif name == 'X_uu':
            out[name] = float((F(trim, k, h)[i] - 2.0 * F(trim, k, 0.0)[i]
                               + F(trim, k, -h)[i]) / (2.0 * h**2))
        else:
            out[name] = float((F(trim, k, 0.0)[i] - 2.0 * F(trim, k, h)[i]
                               + F(trim, k, 2.0 * h)[i]) / (2.0 * h**2))
    return out


def derivatives(model, speed: float | None = None, part: str = 'total',
                rel_step: float = 0.02) -> dict[str, float]:
    """The derivative table {key: value, SI} of `model` (a HydroModel or LumpedModel).

    speed: trim U in m/s (default the model's trim speed); part: 'total' or 'damping';
    rel_step: difference step as a fraction of U (rates: of U / (l/2)).
    """
    if part not in PARTS:
        raise ValueError(f"part must be 'total' or 'damping', got {part!r}")
    U = model.trim_speed if speed is None else float(speed)
    if not U > 0:
        raise ValueError(f'trim speed must be > 0 m/s, got {U!r}')
    force = model.wrench if part == 'total' else model.damping
    out = {name: -float(model.M_A[i, j]) for name, (i, j) in ADDED_MASS.items()}
    out.update(term_values(force, [k for k in KEYS if k not in ADDED_MASS], U, model.length,
                           rel_step))
    return {k: out[k] for k in KEYS}


def derivative_table(model, speed: float | None = None) -> dict:
    """{'speed': U, 'total': {...}, 'damping': {...}} for the CLI and its JSON."""
    U = model.trim_speed if speed is None else float(speed)
    return {'speed': U, 'total': derivatives(model, U, 'total'),
            'damping': derivatives(model, U, 'damping')}
