"""Integrators, kept apart from the model (a function x_dot = f(t, x, u)).

`rk4_step` is the classic fixed-step Runge-Kutta for any such f; `simulate` runs a Vehicle with
fixed-step RK4 (the numba path when u is an array) or scipy's adaptive `solve_ivp`, holding u
constant over each step (zero-order hold, as a digital controller does). The quaternion is
renormalised after every step.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from lancelet_ros.model import fast
from lancelet_ros.model.quaternion import to_rotation_matrix
from lancelet_ros.model.types import SimulationError, Trajectory

Deriv = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


def normalize_state(x: np.ndarray) -> np.ndarray:
    """A copy of x with the quaternion x[3:7] scaled to unit norm (sign kept: no jumps)."""
    x = np.array(x, dtype=float)
    x[3:7] /= np.linalg.norm(x[3:7])
    return x


def rk4_step(f: Deriv, t: float, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One RK4 step of x_dot = f(t, x, u) with u held; the quaternion renormalised after it."""
    k1 = f(t, x, u)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1, u)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2, u)
    k4 = f(t + dt, x + dt * k3, u)
    return normalize_state(x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))


def reference_rk4(vehicle, x0: np.ndarray, U: np.ndarray, dt: float) -> np.ndarray:
    """RK4 over the rows of U with the numpy reference derivative: X (steps + 1, n_state)."""
    X = np.empty((len(U) + 1, vehicle.n_state))
    X[0] = x0
    lag_free = vehicle.thrusters.time_constant <= 0.0
    for k, uk in enumerate(U):
        X[k + 1] = rk4_step(vehicle.derivatives, k * dt, X[k], uk, dt)
        # a thruster without lag follows its duty: its level is the (clipped) command
        X[k + 1, 13:][lag_free] = np.clip(uk[:vehicle.n_thrusters], -1.0, 1.0)[lag_free]
    return X


def _steps(u, dt: float, steps: int | None, t_end: float | None) -> int:
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f'dt must be a positive number of seconds, got {dt}')
    if steps is None and t_end is not None:
        steps = round(t_end / dt)
    if steps is None and not callable(u):
        steps = len(u)
    if steps is None:
        raise ValueError('give steps or t_end when u is a function u(t, x)')
    if steps < 1:
        raise ValueError(f'steps must be at least 1, got {steps}')
    return int(steps)


def simulate(vehicle, x0: np.ndarray, u, dt: float, steps: int | None = None,
             t_end: float | None = None, method: str = 'rk4') -> Trajectory:
    """See `Vehicle.simulate`. Returns a Trajectory of steps + 1 samples."""
    if method not in ('rk4', 'scipy'):
        raise ValueError(f"method must be 'rk4' or 'scipy', got {method!r}")
    steps = _steps(u, dt, steps, t_end)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (vehicle.n_state,):
        raise ValueError(f'x0 must have shape ({vehicle.n_state},), got {x0.shape}')
    x0 = normalize_state(x0) if np.all(np.isfinite(x0)) else x0
    n, n_u = vehicle.n_state, vehicle.n_u
    t = np.arange(steps + 1) * dt
    X = np.zeros((steps + 1, n))
    NU_DOT = np.zeros((steps + 1, 6))
    THRUST = np.zeros((steps + 1, vehicle.n_thrusters))
    NU_R = np.zeros((steps + 1, 6))
    if callable(u):
        U = np.zeros((steps + 1, n_u))
    else:
        U = np.asarray(u, dtype=float)
        if U.ndim != 2 or U.shape[1] != n_u or len(U) < steps:
            raise ValueError(f'u must be an array (steps={steps}, n_u={n_u}) for '
                             f'{vehicle.actuators}, got shape {U.shape}')
        U = np.concatenate([U[:steps], U[steps - 1:steps]])

    if method == 'rk4' and not callable(u):
        bad = fast.simulate_nb(x0, U[:steps], float(dt), *vehicle.arrays, X, NU_DOT, THRUST,
                               NU_R)
        if bad >= 0:
            what = 'non-finite input' if not np.all(np.isfinite(U[bad])) else \
                'non-finite or diverging state'
            raise SimulationError(what, t[bad], X[bad], U[bad])
        return Trajectory(t=t, x=X, u=U, nu_dot=NU_DOT, thrust=THRUST, nu_r=NU_R)

    X[0] = x0
    for k in range(steps + 1):
        if callable(u):
            U[k] = np.asarray(u(t[k], X[k].copy()), dtype=float).reshape(n_u)
        nu_dot, T = vehicle.accelerations(X[k], U[k]) if _ok(vehicle, t[k], X[k], U[k]) else (0, 0)
        NU_DOT[k], THRUST[k] = nu_dot, T
        NU_R[k] = _nu_r(vehicle, X[k])
        if k == steps:
            break
        if method == 'rk4':
            X[k + 1] = vehicle.step(X[k], U[k], dt, t=t[k])
        else:
            X[k + 1] = _scipy_step(vehicle, t[k], X[k], U[k], dt)
    return Trajectory(t=t, x=X, u=U, nu_dot=NU_DOT, thrust=THRUST, nu_r=NU_R)


def _ok(vehicle, t: float, x: np.ndarray, u: np.ndarray) -> bool:
    vehicle._check(t, x, u)          # raises SimulationError naming t and the state
    return True


def _nu_r(vehicle, x: np.ndarray) -> np.ndarray:
    R = to_rotation_matrix(x[3:7] / np.linalg.norm(x[3:7]))
    return x[7:13] - np.concatenate([R.T @ vehicle.current, np.zeros(3)])


def _scipy_step(vehicle, t: float, x: np.ndarray, u: np.ndarray, dt: float,
                rtol: float = 1e-9, atol: float = 1e-11) -> np.ndarray:
    """Adaptive RK45 over one hold interval (the input is discontinuous between them)."""
    sol = solve_ivp(lambda tt, xx: vehicle.derivatives_fast(tt, xx, u), (t, t + dt), x,
                    method='RK45', rtol=rtol, atol=atol)
    if not sol.success:
        raise SimulationError(f'solve_ivp failed ({sol.message})', t, x, u)
    x_new = normalize_state(sol.y[:, -1])
    lag_free = vehicle.thrusters.time_constant <= 0.0
    x_new[13:][lag_free] = np.clip(u[:vehicle.n_thrusters], -1.0, 1.0)[lag_free]
    if not fast.state_ok_nb(x_new):
        raise SimulationError('diverging state', t + dt, x_new, u)
    return x_new
