"""Bounded thrust allocation: desired wrench tau (6,) -> per-jet thrust T (n,) -> duty (n,).

The jets give tau = B T (model/thrusters.py, DESIGN.md 3.1.2). Each jet's thrust is boxed,
T_i in [-reverse_max_i, forward_max_i], and the layout reaches only some DOFs (the 4-jet Lancelet:
surge X, pitch M, yaw N; roll K only with pump reaction torque). The allocator solves

    min_T  || W (B_c T - tau_c) ||^2 + eps || T ||^2     s.t.  lo <= T <= hi

over the controllable rows c: W weights the DOFs (moments first: a saturated request gives up
surge before pitch and yaw), eps picks the smallest thrust among equal wrenches (the 4-jet's
null space). It is a strictly convex box-constrained QP; `solve_box_qp` is a primal active-set
method (Nocedal & Wright, Numerical Optimization, algorithm 16.3, for bounds), warm-started from
the previous active set, which finishes in one or two linear solves at the loop rate.
`scipy.optimize.lsq_linear` solves the same problem as the reference in the tests.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

DOF_NAMES = ('X', 'Y', 'Z', 'K', 'M', 'N')


def _allocate_step(G, nu, bounds, P, dofs, B, tau, u_in, lo, hi, x, wrench):
    """JetAllocator.allocate's per-step arithmetic, compiled (`_compiled`): the axial inflow
    u_in = G nu, the thrust box (lo, hi) at that inflow, the unconstrained optimum x = P tau_c
    and, when x lies in the box, its wrench B x (outputs written in place). Returns 1 when x is inside,
    0 when the box saturates it (the active set solves it), -1 when tau or the box is not
    finite. The same sums in the same order as the float path (`_allocate_floats_reference`),
    Python's max(a, b) included (b only when b > a: signed zeros and NaN as Python's), so the
    same numbers bit for bit (tested)."""
    n = G.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += G[i, j] * nu[j]
        u_in[i] = acc
    ok = True
    for i in range(n):
        for side in range(2):          # 0: full forward duty (upper), 1: full reverse (lower)
            sign, k, Vj = bounds[i, side, 0], bounds[i, side, 1], bounds[i, side, 2]
            if sign == 0.0:
                v = 0.0
            else:
                # Python's max(a, 0.0), spelled out: numba's max need not keep its signed
                # zeros and NaN
                a = sign * u_in[i]
                m = 0.0 if 0.0 > a else a  # noqa: FURB136
                d = Vj - m
                v = k * (0.0 if 0.0 > d else d)  # noqa: FURB136
            if side == 0:
                hi[i] = v
            else:
                lo[i] = v
        if not (math.isfinite(lo[i]) and math.isfinite(hi[i])) or lo[i] > hi[i]:
            ok = False
    for j in range(6):
        if not math.isfinite(tau[j]):
            ok = False
    if not ok:
        return -1
    inside = True
    for i in range(n):
        acc = 0.0
        for c in range(dofs.shape[0]):
            acc += P[i, c] * tau[dofs[c]]
        x[i] = acc
        if not (lo[i] <= acc <= hi[i]):
            inside = False
    if not inside:
        return 0
    for r in range(6):
        acc = 0.0
        for i in range(n):
            acc += B[r, i] * x[i]
        wrench[r] = acc
    return 1


_allocate_nb = None


def _compiled():
    """`_allocate_step` through numba (nopython, cached), compiled at the first allocator:
    importing this module (the CLI's parser does) imports no numba."""
    global _allocate_nb
    if _allocate_nb is None:
        import numba
        _allocate_nb = numba.njit(cache=True, error_model='numpy')(_allocate_step)
    return _allocate_nb


def solve_box_qp(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 x0: np.ndarray | None = None, max_iter: int = 100,
                 tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray, int]:
    """min 1/2 x'Hx - g'x subject to lo <= x <= hi, H symmetric positive definite.

    Returns (x, state, iterations): state_i is -1 at the lower bound, +1 at the upper, 0 free.
    x0 (feasible after clipping) warm-starts the working set.
    """
    n = g.shape[0]
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    np.clip(x, lo, hi, out=x)
    state = np.zeros(n, dtype=np.int8)
    state[x <= lo] = -1
    state[x >= hi] = 1
    state[lo >= hi] = 1                  # a pinned variable stays fixed
    scale = max(float(np.max(np.abs(np.diag(H)))), 1e-300)
    for it in range(1, max_iter + 1):
        free = state == 0
        if free.any():
            fx = ~free
            rhs = g[free] - H[np.ix_(free, fx)] @ x[fx] if fx.any() else g[free]
            target = np.linalg.solve(H[np.ix_(free, free)], rhs)
            p = target - x[free]
        else:
            p = np.zeros(0)
        if not p.size or np.max(np.abs(p)) <= 1e-13 * (1.0 + np.max(np.abs(x))):
            # stationary on the working set: check the bound multipliers (the gradient's sign)
            grad = H @ x - g
            lam = np.where(state == -1, grad, -grad)
            lam[state == 0] = np.inf
            lam[lo >= hi] = np.inf
            j = int(np.argmin(lam))
            if lam[j] >= -tol * scale * (1.0 + np.max(np.abs(x))):
                return x, state, it
            state[j] = 0                  # release the most violated bound
            continue
        # step toward the working-set optimum until the first bound blocks it
        idx = np.flatnonzero(free)
        xf = x[idx]
        with np.errstate(divide='ignore', invalid='ignore'):
            room = np.where(p > 0, (hi[idx] - xf) / p, np.where(p < 0, (lo[idx] - xf) / p,
                                                                 np.inf))
        k = int(np.argmin(room))
        if room[k] >= 1.0:
            x[idx] = target
        else:
            alpha = max(float(room[k]), 0.0)
            x[idx] = xf + alpha * p
            j = idx[k]
            state[j] = 1 if p[k] > 0 else -1
            x[j] = hi[j] if p[k] > 0 else lo[j]
    raise RuntimeError(f'box QP did not converge in {max_iter} iterations')


@dataclass(frozen=True)
class Allocation:
    """One allocation: thrust (N), the wrench it makes, and which jets sit on a bound."""
    thrust: np.ndarray          # (n,) N
    wrench: np.ndarray          # (6,) B T, N and N m, body FLU
    saturated: np.ndarray       # (n,) bool
    iterations: int


class Allocator:
    """Weighted, box-bounded least-squares allocation for a fixed B (6, n).

    weights: (6,) per-DOF weight on the wrench error (1/N for forces, 1/(N m) for moments);
    eps: thrust regularisation relative to the largest squared weighted column norm.
    """

    def __init__(self, B: np.ndarray, weights: Sequence[float], eps: float = 1e-9,
                 tol_rows: float = 1e-9):
        B = np.asarray(B, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6 or B.shape[1] < 1 or not np.all(np.isfinite(B)):
            raise ValueError(f'B must be a finite (6, n) matrix, got shape {B.shape}')
        w = np.asarray(weights, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f'weights must be 6 non-negative finite numbers, got {weights!r}')
        if not (np.isfinite(eps) and eps > 0):
            raise ValueError(f'eps must be positive, got {eps!r}')
        self.B = B
        self.n = B.shape[1]
        # the DOFs this layout can push at all: rows of B that are not zero
        self.dofs = np.flatnonzero(np.max(np.abs(B), axis=1) > tol_rows * np.max(np.abs(B)))
        self.weights = w
        Bc = B[self.dofs]
        WB = w[self.dofs, None] * Bc
        self._WB = WB
        self._W2B_T = (w[self.dofs, None] * WB).T        # B_c' W^2, (n, k)
        self.eps = float(eps) * max(float(np.max(np.sum(WB * WB, axis=0))), 1e-300)
        self.H = WB.T @ WB + self.eps * np.eye(self.n)
        # unconstrained optimum through the pseudo-inverse of the stacked least-squares matrix
        # [W B_c; sqrt(eps) I]: better conditioned than inverting H (its square)
        A = np.vstack([WB, np.sqrt(self.eps) * np.eye(self.n)])
        self._P = np.linalg.pinv(A)[:, :len(self.dofs)] * w[self.dofs]   # T = P tau_c
        self._x: np.ndarray | None = None
        # the same matrices as float lists for `allocate_floats`
        self._dofs_l = self.dofs.tolist()
        self._P_l = self._P.tolist()
        self._B_l = B.tolist()

    @property
    def dof_names(self) -> list[str]:
        return [DOF_NAMES[i] for i in self.dofs]

    def least_squares_form(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) with the same optimum: min ||A T - b||^2 (for scipy.optimize.lsq_linear)."""
        tau = np.asarray(tau, dtype=float)
        A = np.vstack([self._WB, np.sqrt(self.eps) * np.eye(self.n)])
        b = np.concatenate([self.weights[self.dofs] * tau[self.dofs], np.zeros(self.n)])
        return A, b

    def allocate(self, tau: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> Allocation:
        """Thrust (n,) for the desired wrench tau (6,) within lower <= T <= upper (N)."""
        tau = np.asarray(tau, dtype=float)
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        if tau.shape != (6,) or not np.all(np.isfinite(tau)):
            raise ValueError(f'wrench must be 6 finite numbers, got {tau!r}')
        if lo.shape != (self.n,) or hi.shape != (self.n,) or not (
                np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo > hi):
            raise ValueError(f'thrust bounds must be {self.n} finite pairs with lower <= upper, '
                             f'got {lower!r}, {upper!r}')
        x = self._P @ tau[self.dofs]
        if np.all(x >= lo) and np.all(x <= hi):
            # inside the box the unconstrained optimum is the answer: one product
            self._x = None
            return Allocation(thrust=x, wrench=self.B @ x, saturated=np.zeros(self.n, bool),
                              iterations=0)
        # saturated: warm start from the last saturated set, else from the clipped optimum
        g = self._W2B_T @ tau[self.dofs]
        x, state, it = solve_box_qp(self.H, g, lo, hi, x0=x if self._x is None else self._x)
        x = np.clip(x, lo, hi)              # exact bounds whatever the rounding
        self._x = x
        return Allocation(thrust=x, wrench=self.B @ x, saturated=state != 0, iterations=it)

    def allocate_floats(self, tau: list[float], lower: list[float], upper: list[float]
                        ) -> Allocation:
        """`allocate` for float lists (the control loop's per-step path): inside the box the
        unconstrained optimum and its wrench in plain floats, the same sums as the matrix
        products to rounding (tested to 1e-12); a saturated request goes to `allocate`."""
        isfinite = math.isfinite
        if len(tau) != 6 or len(lower) != self.n or len(upper) != self.n or not (
                all(map(isfinite, tau)) and all(map(isfinite, lower))
                and all(map(isfinite, upper))) or any(a > b for a, b in zip(lower, upper)):
            return self.allocate(np.asarray(tau, dtype=float), np.asarray(lower, dtype=float),
                                 np.asarray(upper, dtype=float))      # raises, naming it
        t = [tau[d] for d in self._dofs_l]
        x = [sum(p * v for p, v in zip(row, t)) for row in self._P_l]
        if all(lo <= xi <= hi for lo, xi, hi in zip(lower, x, upper)):
            self._x = None
            return Allocation(thrust=np.array(x),
                              wrench=np.array([sum(b * xi for b, xi in zip(row, x))
                                               for row in self._B_l]),
                              saturated=np.zeros(self.n, bool), iterations=0)
        return self.allocate(np.array(tau), np.array(lower), np.array(upper))

    def reset(self) -> None:
        """Forget the warm start (after a stop)."""
        self._x = None


def default_weights(B: np.ndarray, moment_priority: float = 30.0) -> np.ndarray:
    """Per-DOF weights: forces 1/N, moments moment_priority / arm (1/(N m)).

    arm is the largest moment per newton of one jet, so a moment error is weighed as the
    jet force that would make it, times the priority: pitch and yaw win over surge.
    """
    B = np.asarray(B, dtype=float)
    arm = float(np.max(np.linalg.norm(B[3:], axis=0)))
    if not arm > 0.0:
        arm = 1.0
    return np.array([1.0, 1.0, 1.0] + [moment_priority / arm] * 3)


class JetAllocator:
    """Allocation for a vehicle file's thrusters: wrench -> thrust -> duty, through the
    thruster law of model/thrusters.py (B, the reach of each curve at the current inflow, and
    the inverse curve)."""

    def __init__(self, params, weights: Sequence[float] | None = None,
                 moment_priority: float = 30.0, eps: float = 1e-9):
        from lancelet_ros.model import thrusters as thr
        self._thr = thr
        self.params = params
        self.thrusters = thr.ThrusterSet(params)
        self.n = self.thrusters.n
        B = self.thrusters.B
        w = default_weights(B, moment_priority) if weights is None else weights
        self.allocator = Allocator(B, w, eps=eps)
        self.B = B
        self.dofs = self.allocator.dofs
        ts = self.thrusters.thrusters
        V = self.thrusters.supply_voltage
        # static thrust at full forward and full reverse duty: the reach at zero inflow
        self._F0_fwd = np.array([thr.static_thrust(t, 1.0, V) for t in ts])
        self._F0_rev = np.array([thr.static_thrust(t, -1.0, V) for t in ts])
        self._G = np.array([np.concatenate([t.direction, np.cross(t.position, t.direction)])
                            for t in ts]).reshape(self.n, 6)
        self._G_l = self._G.tolist()
        # thrust_bounds' constants per jet: the jet speed V_j of the static thrust at full
        # forward and reverse duty and the factor sign rho A V_j of T = sign rho A V_j (V_j - u)
        self._bounds = []
        rho = self.thrusters.rho
        for t, f, r in zip(ts, self._F0_fwd.tolist(), self._F0_rev.tolist()):
            area = thr.inflow_coefficient(t, rho) / rho
            self._bounds.append(tuple(
                (0.0, 0.0, 0.0) if F0 == 0.0 else
                ((1.0 if F0 > 0.0 else -1.0),
                 (1.0 if F0 > 0.0 else -1.0) * rho * area * math.sqrt(abs(F0) / (rho * area)),
                 math.sqrt(abs(F0) / (rho * area)))
                for F0 in (f, r)))
        self.thrust_floor = 1e-6 * float(np.max(self.thrust_bounds()[1]))
        self._bounds_a = np.array(self._bounds, dtype=float).reshape(self.n, 2, 3)
        self._dofs_a = self.dofs.astype(np.int64)
        self._step = _compiled()
        # compiled (or loaded from numba's cache) now, not in the first control step: on the
        # wall clock a step that waits for the compiler trips the stale-estimate failsafe
        self.allocate(np.zeros(6))

    def pure_capacity(self, u_in: float = 0.0) -> dict[int, tuple[float, float]]:
        """Per controllable DOF, the (most negative, most positive) value it reaches on its own
        with the other DOFs held at zero (N or N m), within the thrust bounds at inflow u_in.

        Controllers use these as output limits: beyond them a request can only be met by
        giving up another DOF (the 3-jet pitches nose up with a surge it was not asked for).
        """
        lo, hi = self.thrust_bounds(u_in)
        reach = np.abs(self.B) @ np.maximum(np.abs(lo), hi)
        out = {}
        for dof in self.dofs:
            # the other DOFs weigh 1e4 times more: they stay at zero to about 1e-4 relative
            w = np.where(np.arange(6) == dof, 1.0, 1e4) * self.allocator.weights
            al = Allocator(self.B, w, eps=1e-12)
            vals = []
            for sign in (-1.0, 1.0):
                tau = np.zeros(6)
                tau[dof] = sign * 10.0 * reach[dof]
                vals.append(float(al.allocate(tau, lo, hi).wrench[dof]))
            out[int(dof)] = (min(vals[0], 0.0), max(vals[1], 0.0))
        return out

    def inflow(self, nu_r: np.ndarray | None) -> np.ndarray:
        """Axial inflow (n,) m/s at each jet for the body velocity relative to the water.

        d_i . (v + omega x r_i) = d_i . v + omega . (r_i x d_i): one (n, 6) product, the same
        as thrusters.axial_inflow jet by jet (the tests hold them to 1e-12).
        """
        if nu_r is None:
            return np.zeros(self.n)
        return self._G @ np.asarray(nu_r, dtype=float)

    def thrust_bounds(self, u_in: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) reachable thrust (n,), N: full reverse and full forward duty at the
        axial inflow u_in (m/s), by the thruster law's momentum correction."""
        u_in = np.broadcast_to(np.asarray(u_in, dtype=float), (self.n,)).tolist()
        lo, hi = self._bounds_floats(u_in)
        return np.array(lo), np.array(hi)

    def _bounds_floats(self, u_in: list[float]) -> tuple[list[float], list[float]]:
        lo, hi = [], []
        # thrusters.inflow_thrust of the full-duty static thrusts, its constants precomputed
        # (the thruster's own inflow law, jet momentum or propeller K_T(J), as an area)
        for u_i, bounds in zip(u_in, self._bounds):
            for out, (sign, k, Vj) in zip((hi, lo), bounds):
                out.append(0.0 if sign == 0.0 else k * max(Vj - max(sign * u_i, 0.0), 0.0))
        return lo, hi

    def allocate(self, tau: np.ndarray, nu_r: np.ndarray | None = None
                 ) -> tuple[np.ndarray, Allocation]:
        """(duty (n,) in [-1, 1], the allocation) for the desired wrench tau (6,)."""
        # compiled (a control step's path): the inflow G nu_r, the bounds, the optimum in the
        # box and its wrench in one call; a saturated request goes to the active set
        al, n = self.allocator, self.n
        tau_a = np.asarray(tau, dtype=float).reshape(-1)
        nu = np.zeros(6) if nu_r is None else np.asarray(nu_r, dtype=float).reshape(-1)
        if tau_a.shape != (6,) or nu.shape != (6,):
            return self._allocate_floats_reference(tau, nu_r)       # raises, naming it
        u_in, lo, hi, x, wrench = (np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                                   np.empty(6))
        inside = self._step(self._G, nu, self._bounds_a, al._P, self._dofs_a, al.B, tau_a,
                              u_in, lo, hi, x, wrench)
        u_l = u_in.tolist()
        if inside == 1:
            al._x = None
            a = Allocation(thrust=x, wrench=wrench, saturated=np.zeros(n, bool), iterations=0)
        elif inside == 0:
            a = al.allocate(tau_a.copy(), lo, hi)
        else:
            a = al.allocate_floats(tau_a.tolist(), lo.tolist(), hi.tolist())   # raises
        return self._duty(a, u_l)

    def _duty(self, a: Allocation, u_in: list[float]) -> tuple[np.ndarray, Allocation]:
        # a rounding residue (1e-14 N) is no request: it must not lift the duty to the deadband
        floor = self.thrust_floor
        T = [0.0 if abs(v) < floor else v for v in a.thrust.tolist()]
        duty = self.thrusters.duty_for_thrust(T, u_in)
        # np.clip's values without its dispatch (a third of the cost on 4 jets)
        return np.minimum(np.maximum(duty, -1.0), 1.0), a

    def _allocate_floats_reference(self, tau: np.ndarray, nu_r: np.ndarray | None = None
                                   ) -> tuple[np.ndarray, Allocation]:
        """`allocate` in Python floats: the reference of its compiled path (tested equal)."""
        if nu_r is None:
            u_in = [0.0] * self.n
        else:
            nu = [float(v) for v in nu_r]
            u_in = [sum(g * v for g, v in zip(row, nu)) for row in self._G_l]
        lo, hi = self._bounds_floats(u_in)
        a = self.allocator.allocate_floats([float(v) for v in tau], lo, hi)
        return self._duty(a, u_in)

    def reset(self) -> None:
        self.allocator.reset()
