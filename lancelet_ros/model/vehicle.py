"""The vehicle: rigid body + water + thrusters composed into x_dot = f(t, x, u) (DESIGN.md 3).

    (M_RB + M_A) nu_dot = tau_thr + tau_hydro(nu_r, delta) - C_RB(nu) nu - g(q)
                          - M_A [omega x v_c; 0]

with the free surface at z = 0 (lancelet_ros.model.surface): near it, g(q) holds the buoyancy
of the submerged part of the hull only, at its own centre, and tau_hydro the strips' damping
scaled by their submerged fractions plus the wave radiation of the strips piercing it.
A vehicle without a hull (`lumped:`, lancelet_ros.model.lumped) has lumped added mass and
damping and a level-prism free surface; both kinds take `coefficients:` overrides
(lancelet_ros.model.overrides), and both run the same numba kernels.

tau_hydro is everything the water does besides the added-mass inertia (-C_A(nu_r) nu_r,
damping, lift, fins; lancelet_ros.model.hydrodynamics). nu_r = nu - [R^T v_c; 0] with the ENU
current v_c; the last term is M_A acting on the relative acceleration (nu_r_dot = nu_dot +
[omega x R^T v_c; 0] for a constant current), so the motion relative to the water does not
depend on a uniform current. State and input layouts: /tmp/model_api.md, repeated in
`Vehicle.__doc__`.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lancelet_ros.model import fast, integrators, terms
from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.hydrodynamics import water_model
from lancelet_ros.model.params import VehicleFileError, VehicleParams
from lancelet_ros.model.restoring import restoring_force, weight_and_buoyancy
from lancelet_ros.model.rigid_body import coriolis_matrix, mass_matrix
from lancelet_ros.model.thrusters import ThrusterSet
from lancelet_ros.model.types import SimulationError, Trajectory


class Vehicle:
    """x = [p_ENU (3), q (4, w first), nu (6), s (n_thr)]; u = [duties (n_thr), fins (rad)].

    Constant matrices (M = M_RB + M_A and its inverse, the allocation matrix, W and B) are
    computed here once; `derivatives` is the clear numpy reference, `step`/`simulate` the
    numba path (lancelet_ros.model.fast), which agrees with it to 1e-9.
    """

    def __init__(self, params: VehicleParams):
        self.params = params
        self.actuators: list[str] = list(params.actuators)
        self.n_thrusters = len(params.thrusters)
        self.n_fins = len(self.actuators) - self.n_thrusters
        self.n_state = fast.N_BASE + self.n_thrusters
        self.n_u = len(self.actuators)
        ma = params.mass
        self.m, self.r_G, self.I_o = ma.m, np.asarray(ma.r_G, float), np.asarray(ma.inertia, float)
        # HydroModel, or LumpedModel without a hull; it, the mass matrices and the thruster set
        # are shared with every vehicle made of the same sections (_shared)
        self.hydro = _shared(('water', params.source, tuple(t.name for t in params.thrusters),
                              tuple(params.coefficients.items())),
                             (params.hull, params.lumped, params.hydro, params.fluid,
                              params.appendages), lambda: water_model(params))
        self.M_A = np.asarray(self.hydro.M_A, dtype=float)
        self.M_RB, self.M, self.M_inv = _shared(
            ('inertia', params.source), (params.mass, self.hydro),
            lambda: _inertia(self.m, self.r_G, self.I_o, self.M_A, params.source))
        self.W, self.B = weight_and_buoyancy(params)
        self.thrusters = _shared(('thrusters', params.environment.supply_voltage),
                                 (*params.thrusters, params.fluid), lambda: ThrusterSet(params))
        self.current = np.asarray(params.environment.current, dtype=float)
        # saturation of each fin input: the tightest of its fins (0 in the file: no limit)
        self.fin_max = np.array([min((a.max_deflection for a in params.appendages
                                      if a.actuator == name and a.max_deflection > 0.0),
                                     default=np.inf)
                                 for name in self.actuators[self.n_thrusters:]], dtype=float)
        self.arrays = pack(self)
        self.n_strips = len(self.hydro.strip_x)
        self._work: tuple | None = None     # step's scratch arrays, on its first call

    # ---- states and inputs -------------------------------------------------------------

    def initial_state(self, position=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0),
                      nu=None) -> np.ndarray:
        """x at the ENU position (m), ZYX roll-pitch-yaw (rad) and body velocity nu (6,)."""
        x = np.zeros(self.n_state)
        x[0:3] = position
        x[3:7] = quat.from_euler(*rpy)
        if nu is not None:
            x[7:13] = nu
        return x

    def _check(self, t: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.shape != (self.n_state,):
            raise ValueError(f'state must have shape ({self.n_state},), got {x.shape}')
        if u.shape != (self.n_u,):
            raise ValueError(f'input must have shape ({self.n_u},) for {self.actuators}, '
                             f'got {u.shape}')
        if not np.all(np.isfinite(u)):
            raise SimulationError('non-finite input', t, x, u)
        if not fast.state_ok_nb(x):
            raise SimulationError('non-finite or diverged state', t, x, u)
        return x, u

    # ---- reference path (clear numpy) --------------------------------------------------

    def _reference(self, x: np.ndarray, u: np.ndarray):
        n_thr = self.n_thrusters
        q = x[3:7]
        nu = x[7:13]
        s = x[13:]
        R = quat.to_rotation_matrix(q / np.linalg.norm(q))
        v_c = R.T @ self.current                          # current in body axes
        nu_r = nu - np.concatenate([v_c, np.zeros(3)])
        duty = u[:n_thr]
        level = self.thrusters.effective_level(duty, s)
        T = self.thrusters.thrust(level, nu_r)
        tau_thr = self.thrusters.wrench(T)
        delta = np.clip(u[n_thr:], -self.fin_max, self.fin_max)
        # free surface z = 0: submerged fractions, buoyancy of the submerged part, radiation
        up = R[2]                                         # R^T e_z, earth up in body axes
        f, wet, x_B, b = self.hydro.surface.state(x[2], up)
        tau_h = (self.hydro.wrench(nu_r, delta, f, wet)
                 + self.hydro.drag_scale * self.hydro.surface.radiation(nu_r, up, b))
        C_RB = coriolis_matrix(self.m, self.r_G, self.I_o, nu)
        g = restoring_force(q / np.linalg.norm(q), self.W, self.B * wet, self.r_G, x_B)
        omega = nu[3:]
        current_term = self.M_A @ np.concatenate([np.cross(omega, v_c), np.zeros(3)])
        nu_dot = self.M_inv @ (tau_thr + tau_h - C_RB @ nu - g - current_term)
        x_dot = np.concatenate([R @ nu[:3], quat.derivative(q, omega), nu_dot,
                                self.thrusters.level_rate(duty, s)])
        return x_dot, nu_dot, T, nu_r

    def derivatives(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_dot (n_state,): the reference implementation of the model, in numpy."""
        x, u = self._check(t, x, u)
        return self._reference(x, u)[0]

    # ---- fast path (numba) -------------------------------------------------------------

    def derivatives_fast(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_dot from the numba kernel (same model as `derivatives`)."""
        x, u = self._check(t, x, u)
        out = np.empty(self.n_state)
        fast.derivatives_nb(x, u, *self.arrays, out, np.empty(self.n_thrusters), np.empty(6),
                            np.empty(6), np.empty(self.n_fins), np.empty(6 + self.n_strips))
        return out

    def accelerations(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nu_dot (6,), thrust (n_thr,)) at state x under input u: for sensors and logging."""
        x, u = self._check(0.0, x, u)
        out, T, nu_r, nu_dot = (np.empty(self.n_state), np.empty(self.n_thrusters),
                                np.empty(6), np.empty(6))
        fast.derivatives_nb(x, u, *self.arrays, out, T, nu_r, nu_dot, np.empty(self.n_fins),
                            np.empty(6 + self.n_strips))
        return nu_dot, T

    def accelerations_many(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """nu_dot (N, 6) at states X (N, n_state) under inputs U (N, n_u): `accelerations`
        for many samples in one compiled loop."""
        X = np.ascontiguousarray(X, dtype=float)
        U = np.ascontiguousarray(U, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_state or U.shape != (len(X), self.n_u):
            raise ValueError(f'X must be (N, {self.n_state}) and U (N, {self.n_u}), got '
                             f'{X.shape} and {U.shape}')
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            raise ValueError('X and U must be finite')
        out = np.empty((len(X), 6))
        fast.nu_dot_rows_nb(X, U, *self.arrays, out)
        return out

    def step(self, x: np.ndarray, u: np.ndarray, dt: float, t: float = 0.0) -> np.ndarray:
        """One fixed RK4 step of dt (s) with u held; q renormalised. Returns a new state."""
        x, u = self._check(t, x, u)
        out = np.empty(self.n_state)
        if self._work is None:
            self._work = fast.workspace(self.n_state, self.n_thrusters, self.n_fins,
                                        self.n_strips)
        fast.rk4_step_nb(x, u, float(dt), *self.arrays, out, *self._work)
        if not fast.state_ok_nb(out):
            raise SimulationError('diverging state after a step', t + dt, out, u)
        return out

    def simulate(self, x0: np.ndarray, u: np.ndarray | Callable, dt: float,
                 steps: int | None = None, t_end: float | None = None,
                 method: str = 'rk4') -> Trajectory:
        """Simulate from x0 with u (steps, n_u) held per step, or u(t, x) -> (n_u,) sampled
        every dt; `method` 'rk4' (fixed step, numba) or 'scipy' (adaptive solve_ivp per step).
        """
        return integrators.simulate(self, x0, u, dt, steps=steps, t_end=t_end, method=method)


# Parts built once per distinct set of the sections they are made of. An identification or a
# diagnosis builds a Vehicle per parameter set (~150 in a Haizhe diagnosis), and those differ
# in a section or two: ident.parameters.ValueSetter's documents share every section none of
# their values is in, and vehicle_from_dict(like=) keeps those sections' very objects (frozen
# dataclasses; thruster units one by one). A section is known by its identity here (a key by
# value cost as much as the building it saved); `coefficients`, a dict that a document without
# them makes anew, by its items. Nothing changes a water model, a thruster set or the mass
# matrices once built.
_SHARED: dict[tuple, tuple] = {}


def _shared(tag: tuple, sections: tuple, build: Callable[[], object]):
    """build(), or what it gave for the same tag and the very same section objects."""
    key = tag + tuple(id(s) for s in sections)
    hit = _SHARED.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], sections)):
        return hit[1]
    if len(_SHARED) >= 64:
        del _SHARED[next(iter(_SHARED))]         # the oldest
    value = build()
    _SHARED[key] = (sections, value)            # the sections kept alive: their ids stay theirs
    return value


def _inertia(m: float, r_G: np.ndarray, I_o: np.ndarray, M_A: np.ndarray, source: str
             ) -> tuple[np.ndarray, ...]:
    """(M_RB, M = M_RB + M_A, M^-1); VehicleFileError unless M is positive definite."""
    M_RB = mass_matrix(m, r_G, I_o)
    M = M_RB + M_A
    if np.linalg.eigvalsh(M)[0] <= 0.0:
        raise VehicleFileError(f'{source}: M_RB + M_A is not positive definite '
                               f'(eigenvalues {np.linalg.eigvalsh(M)}): check '
                               '`mass` and the added mass (`lumped`, `coefficients`)')
    return M_RB, M, np.linalg.inv(M)


def pack(vehicle: Vehicle) -> tuple:
    """The model as the flat arrays the numba kernels take (see lancelet_ros.model.fast)."""
    p = vehicle.params
    rb = np.zeros(fast.RB_N)
    rb[fast.RB_M] = vehicle.m
    rb[fast.RB_RG:fast.RB_RG + 3] = vehicle.r_G
    rb[fast.RB_I:fast.RB_I + 9] = vehicle.I_o.ravel()
    rb[fast.RB_W] = vehicle.W
    rb[fast.RB_B] = vehicle.B
    rb[fast.RB_DRAG] = p.hydro.drag_scale
    rb[fast.RB_CUR:fast.RB_CUR + 3] = vehicle.current
    rb[fast.RB_ZDEEP] = vehicle.hydro.surface.z_deep
    rb[fast.RB_H] = p.lumped.height if p.lumped is not None else 0.0
    rb[fast.RB_COEF:fast.RB_COEF + terms.N_DAMPING] = vehicle.hydro.coef
    rb[fast.RB_HAS_COEF] = float(np.any(vehicle.hydro.coef != 0.0))
    thr, curves, n_curve = vehicle.thrusters.packed()
    packed = tuple(np.ascontiguousarray(a, dtype=float) for a in vehicle.hydro.packed)
    return (np.ascontiguousarray(vehicle.M_inv), np.ascontiguousarray(vehicle.M_A), rb, thr,
            vehicle.fin_max, curves, n_curve, packed)
