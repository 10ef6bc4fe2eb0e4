"""A vehicle without a hull: lumped added mass and damping per degree of freedom (Fossen's ROV
form, Fossen 2011 ch. 6-7), as open-frame vehicles are modelled:

    tau_hydro = -M_A nu_r_dot - C_A(nu_r) nu_r - D_L nu_r - D_Q |nu_r| nu_r

M_A = -diag(X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot), D_L = -diag(X_u, ..., N_r),
D_Q = -diag(X_uu, ..., N_rr) from the vehicle file's `lumped:` section (values as derivatives,
<= 0). D_L and D_Q are the diagonal linear and quadratic terms of lancelet_ros.model.terms, so
`coefficients:` adds cross terms (Y_r, M_w, Y_uv, N_uv, ...) and added-mass couplings in the
same way as for a hull (overrides.py), and the derivative table prints them.

Free surface: the vehicle is taken as a level prism of height h (`lumped.height`) centred on
the CB, so its submerged fraction is f = clip((depth of the CB + h/2) / h, 0, 1) and the
buoyancy is f B at the CB: it floats with its CB at depth h (W/B - 1/2) and leaves the water
linearly. Added mass and damping keep their submerged values (the heave damping damps the
bobbing of a floating vehicle; there is no wave radiation), and the attitude does not change
f. Simple on purpose: what a tank trial starting at the surface needs.
"""
from __future__ import annotations

import math

import numpy as np

from lancelet_ros.model.hydrodynamics import WaterModel
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.model.terms import LINEAR_DIAGONAL, N_DAMPING, QUADRATIC_DIAGONAL


class LumpedSurface:
    """The level-prism free surface (module docstring), with FreeSurface's interface."""

    def __init__(self, height: float):
        self.height = float(height)
        self.z_deep = -0.5 * self.height        # below this CB height: fully submerged

    def fraction(self, z: float) -> float:
        """Submerged fraction at CB height z (m, ENU: the depth is -z)."""
        return min(max((0.5 * self.height - z) / self.height, 0.0), 1.0)

    def state(self, z: float, up: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray]:
        """(f (0,), wet, x_B = 0, b (0,)) as FreeSurface.state: no strips, B wet at the CB."""
        return np.ones(0), self.fraction(z), 0.0, np.zeros(0)

    def radiation(self, nu_r: np.ndarray, up: np.ndarray, b: np.ndarray) -> np.ndarray:
        """No wave radiation: (6,) zeros."""
        return np.zeros(6)


class LumpedModel(WaterModel):
    """The water's forces on a vehicle without a hull (HydroModel's interface).

    .M_A (6, 6); .wrench(nu_r) -> (6,) = -C_A(nu_r) nu_r - D_L nu_r - D_Q |nu_r| nu_r plus any
    `coefficients:` terms, N and N m; no fins (`delta` must be empty).
    """
    kind = 'lumped'

    def __init__(self, params: VehicleParams, trim_speed: float | None = None):
        lu = params.lumped
        if lu is None:
            raise ValueError(f'{params.source}: LumpedModel needs a `lumped` section')
        self.params = params
        self.lumped = lu
        self.trim_speed = params.hydro.trim_speed if trim_speed is None else float(trim_speed)
        if not self.trim_speed > 0:
            raise ValueError(f'trim speed must be > 0 m/s, got {self.trim_speed!r}')
        # the derivative table's rate steps are U / (l/2): the sphere of the same volume
        self.length = 2.0 * (3.0 * lu.volume / (4.0 * math.pi)) ** (1.0 / 3.0)
        self.drag_scale = params.hydro.drag_scale
        self.fin_inputs: list[str] = []
        self.strip_x = np.zeros(0)
        self.surface = LumpedSurface(lu.height)
        # the numba kernels' hull arrays, empty: no strips, no body lift, no fins
        self.packed = (np.zeros(0), np.zeros((3, 0)), np.zeros(5), np.zeros((0, 12)),
                       np.zeros((0, 7)), np.zeros((8, 0)))
        coef = np.zeros(N_DAMPING)
        coef[LINEAR_DIAGONAL] = lu.linear_damping
        coef[QUADRATIC_DIAGONAL] = lu.quadratic_damping
        self._finish(-np.diag(lu.added_mass), coef)

    def _own_damping(self, nu_r, delta, f, wet) -> np.ndarray:
        return np.zeros(6)            # all of it is in the coefficient terms
