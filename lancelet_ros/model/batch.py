"""Many vehicles or parameter sets at once (identification, Monte Carlo): one numba kernel.

Everything a candidate effect or an identification can change is per vehicle (M^-1 and M_A, so
added-mass scale, added-mass overrides and CG; mass and inertia; W and B; r_G; thruster gain,
lag, dead zone, curves and supply voltage; current; drag_scale; the coefficient terms, i.e.
`coefficients:` overrides and a lumped vehicle's damping; a lumped vehicle's volume and
height). The hydrodynamic model's geometry arrays (`HydroModel.packed`) are shared: the
vehicles in one batch have the same hull and appendages, or are all lumped.
"""
from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np

from lancelet_ros.model import fast
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.model.vehicle import SimulationError, Vehicle


@nb.njit(cache=True, parallel=True, error_model='numpy')
def _simulate_batch_nb(X0, U, dt, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed, X,
                       status):
    """RK4 for each vehicle i over U[i] (steps, n_u); status[i] = first bad sample or -1."""
    N = X0.shape[0]
    steps = U.shape[1]
    for i in nb.prange(N):
        K, thrust, nu_r, nu_dot, delta, ws = fast.workspace(X0.shape[1], thr.shape[1],
                                                            fin_max.shape[1],
                                                            packed[0].shape[0])
        Minv_i, M_A_i, rb_i, thr_i = Minv[i], M_A[i], rb[i], thr[i]
        fin_i, curves_i, n_curve_i, X_i, U_i = fin_max[i], curves[i], n_curve[i], X[i], U[i]
        status[i] = -1
        X_i[0] = X0[i]
        for k in range(steps):
            uk = U_i[k]
            ok = True
            for j in range(uk.shape[0]):
                if not np.isfinite(uk[j]):
                    ok = False
            if not ok or not fast.state_ok_nb(X_i[k]):
                status[i] = k
                break
            fast.rk4_step_nb(X_i[k], uk, dt, Minv_i, M_A_i, rb_i, thr_i, fin_i, curves_i,
                             n_curve_i, packed, X_i[k + 1], K, thrust, nu_r, nu_dot, delta,
                             ws)
        if status[i] < 0 and not fast.state_ok_nb(X_i[steps]):
            status[i] = steps


# the Batch arrays that differ from vehicle to vehicle (first axis: the vehicle), in the
# kernel's order; `packed`, the hydrodynamic geometry, is one for the batch
PER_VEHICLE = ('Minv', 'M_A', 'rb', 'thr', 'fin_max', 'curves', 'n_curve')


class Batch:
    """N vehicles packed for the batch kernel; build once, simulate many times."""

    def __init__(self, params_list: Sequence[VehicleParams]):
        if len(params_list) == 0:
            raise ValueError('params_list must hold at least one VehicleParams')
        self.vehicles = [Vehicle(p) for p in params_list]
        v0 = self.vehicles[0]
        self.n_state, self.n_u = v0.n_state, v0.n_u
        packs = [v.arrays for v in self.vehicles]
        for i, (v, a) in enumerate(zip(self.vehicles[1:], packs[1:]), start=1):
            if v.actuators != v0.actuators:
                raise ValueError(f'params_list[{i}] has actuators {v.actuators}, '
                                 f'params_list[0] has {v0.actuators}')
            if v.params.kind != v0.params.kind:
                raise ValueError(f'params_list[{i}] is a {v.params.kind} vehicle, '
                                 f'params_list[0] a {v0.params.kind} one: batch them separately')
            if len(a[7]) != len(packs[0][7]) or not all(
                    np.array_equal(x, y) for x, y in zip(a[7], packs[0][7])):
                raise ValueError(f'params_list[{i}] has a different fluid, hull or appendage '
                                 'geometry than params_list[0]: batch them separately')
        K = max(a[5].shape[2] for a in packs)

        def pad(c):
            if c.shape[2] == K:
                return c
            out = np.zeros(c.shape[:2] + (K, 3))
            out[:, :, :c.shape[2]] = c
            return out

        def stacked(k, f=lambda c: c):
            # one vehicle: a copy with the vehicle axis (np.stack's result, at a fraction of
            # its cost: an identification builds a batch per parameter set)
            if len(packs) == 1:
                return f(packs[0][k])[None].copy()
            return np.stack([f(a[k]) for a in packs])
        self.Minv, self.M_A, self.rb, self.thr, self.fin_max = (stacked(k) for k in range(5))
        self.curves = stacked(5, pad)
        self.n_curve = stacked(6)
        self.packed = packs[0][7]

    def __len__(self) -> int:
        return len(self.vehicles)

    def simulate(self, x0: np.ndarray, U: np.ndarray, dt: float,
                 steps: int | None = None) -> np.ndarray:
        """X (N, steps + 1, n_state). x0 (n_state,) or (N, n_state); U (steps, n_u) shared or
        (N, steps, n_u), held over each step. Raises SimulationError for a bad vehicle."""
        N = len(self)
        X0 = np.asarray(x0, dtype=float)
        X0 = np.broadcast_to(X0, (N, self.n_state)) if X0.ndim == 1 else X0
        if X0.shape != (N, self.n_state):
            raise ValueError(f'x0 must have shape ({self.n_state},) or ({N}, {self.n_state}), '
                             f'got {np.shape(x0)}')
        U = np.asarray(U, dtype=float)
        if U.ndim == 2:
            U = np.broadcast_to(U, (N,) + U.shape)
        if U.ndim != 3 or U.shape[0] != N or U.shape[2] != self.n_u:
            raise ValueError(f'U must have shape (steps, {self.n_u}) or (N={N}, steps, '
                             f'{self.n_u}), got {np.shape(U)}')
        steps = U.shape[1] if steps is None else int(steps)
        if not 1 <= steps <= U.shape[1]:
            raise ValueError(f'steps must be in [1, {U.shape[1]}], got {steps}')
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f'dt must be a positive number of seconds, got {dt}')
        U = np.ascontiguousarray(U[:, :steps])
        return self.run(self.arrays(), X0, U, dt)

    def arrays(self, index: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """The per-vehicle arrays (PER_VEHICLE order), or their rows `index` (copies: a
        caller may scale its own rows' thrust)."""
        if index is None:
            return tuple(getattr(self, name) for name in PER_VEHICLE)
        return tuple(getattr(self, name)[index] for name in PER_VEHICLE)

    def run(self, arrays: tuple[np.ndarray, ...], X0: np.ndarray, U: np.ndarray,
            dt: float) -> np.ndarray:
        """X (N, steps + 1, n_state) of the kernel on per-vehicle `arrays` (from `arrays`,
        N rows) with this batch's geometry; X0 (N, n_state), U (N, steps, n_u) C-contiguous,
        unchecked (`simulate` checks them). Raises SimulationError for a bad row."""
        X0 = np.array(X0, dtype=float)
        X0[:, 3:7] /= np.linalg.norm(X0[:, 3:7], axis=1, keepdims=True)
        if not U.flags.writeable:
            # a read-only view (a broadcast row) is another signature: a second compiled
            # kernel to load (15 ms, more than copying the commands)
            U = U.copy()
        N, steps = U.shape[0], U.shape[1]
        X = np.empty((N, steps + 1, self.n_state))
        status = np.empty(N, dtype=np.int64)
        _simulate_batch_nb(X0, U, float(dt), *arrays, self.packed, X, status)
        bad = np.flatnonzero(status >= 0)
        if bad.size:
            i = int(bad[0])
            k = int(status[i])
            raise SimulationError(f'vehicle {i} of the batch: non-finite input or diverging '
                                  'state', k * dt, X[i, k], U[i, min(k, steps - 1)])
        return X


def simulate_batch(params_list: Sequence[VehicleParams], x0: np.ndarray, U: np.ndarray,
                   dt: float, steps: int | None = None) -> np.ndarray:
    """X (N, steps + 1, n_state) for N parameter sets: see `Batch.simulate`."""
    return Batch(params_list).simulate(x0, U, dt, steps)
