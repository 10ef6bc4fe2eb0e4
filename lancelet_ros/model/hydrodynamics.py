"""Hydrodynamic forces other than the added-mass inertia: C_A, damping, body lift, fins (2.5.3).

Vector-based damping (DESIGN.md 3): each component (hull strip, body-lift point, fin) sees the
local relative velocity V_i = v_r + omega x r_i and produces its force in its own normal-force
axes, summed in body FLU with moments r_i x F_i.  No angle is ever computed: every law is
written in velocity components (|V|^2 sin(alpha) = |V| V_perp and so on), so it holds at any
angle of attack, backing up, and at zero speed, where it gives zero force.

- hull strips: viscous crossflow, dF = -1/2 rho C_dc 2R dx |V_perp| V_perp (Allen-Perkins);
- hull axial: X = -1/2 rho A_f C_d u|u|, C_d from Myring's formula (coefficients.py), lumped;
- body lift (Hoerner's viscous correction to slender-body theory) at the centre of pressure:
  F = -1/2 rho d^2 C_ydbeta |V_x| V_perp, i.e. |V|^2 sin(alpha)|cos(alpha)|: zero at 90 degrees,
  where crossflow drag takes over, and resisting sideslip when backing up too;
- fins, in the plane normal to the span (spanwise flow makes no force): normal force
  C_N = C_Lalpha sin(a)|cos(a)| + C_D90 sin(a)|sin(a)| (Jorgensen's form: the lift slope at
  small angles, the flat plate's C_D90 at 90 degrees), chordwise C_A = C_D0 cos(a)|cos(a)|;
  a deflection input turns the chord and the normal about the span axis;
- roll: K = K_pp p|p| plus what the fins give through omega x r.

On top of these, the `coefficients:` overrides of the vehicle file (overrides.py): added-mass
entries replace those of M_A, damping terms add (value - own) phi(nu_r) on their basis function
(terms.py), so that the model's derivative at trim is the file's value.

`HydroModel.wrench` is the reference (clear numpy); `hydro_wrench_nb` is the same law as a numba
kernel for the fast RK4 and batch paths, with M_A and drag_scale as arguments (batch runs vary
them per vehicle), and `damping_wrench_add_nb` the coefficient terms' kernel (the coefficient
vector is per vehicle too).  They agree to round-off (test/test_model_hydro_kernel.py).
A vehicle without a hull has a LumpedModel (lumped.py) with the same interface: see
`water_model`.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from lancelet_ros.model.added_mass import AddedMass, added_mass, coriolis_added_mass
from lancelet_ros.model.coefficients import Coefficients, empirical_coefficients, fin_chord_axis
from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.overrides import Override, override_added_mass, override_damping
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.model.surface import FreeSurface
from lancelet_ros.model.terms import N_DAMPING, damping_wrench

# numba fast-math subset that keeps inf/nan semantics (the state checks rely on them):
# reordered sums (so reductions vectorise), fused multiply-add, reciprocals
FASTMATH = {'reassoc', 'contract', 'arcp'}

# layout of packed[2] (scalars) and of the per-fin rows packed[3] (geometry), packed[4] (coefs)
_S_KX, _S_KBL, _S_XCP, _S_XCPR, _S_KPP = range(5)
_F_POS, _F_SPAN, _F_NORM, _F_CHORD = 0, 3, 6, 9
_C_QS, _C_CLA, _C_D90, _C_D0, _C_IDX, _C_SIGN, _C_MAX = range(7)


def water_model(params: VehicleParams, trim_speed: float | None = None) -> WaterModel:
    """The water's forces on a vehicle: HydroModel (hull) or LumpedModel (no hull)."""
    if params.lumped is not None:
        from lancelet_ros.model.lumped import LumpedModel
        return LumpedModel(params, trim_speed)
    return HydroModel(params, trim_speed)


class WaterModel:
    """What the hull and the lumped model share: M_A, C_A, the coefficient terms, the wrench.

    Subclasses set params, fin_inputs, drag_scale, trim_speed (m/s), length (m), strip_x,
    surface, packed, and call `_finish(M_A_nominal, coef)`; they define `_own_damping`.
    .M_A (6, 6); .coef (terms.N_DAMPING,) the coefficient terms' vector (unscaled);
    .overrides {name: Override} the `coefficients:` entries applied.
    """
    kind = ''

    def _own_damping(self, nu_r, delta, f, wet) -> np.ndarray:
        """The model's own damping and lift, unscaled, without the coefficient terms."""
        raise NotImplementedError

    def _finish(self, M_A_nominal: np.ndarray, coef: np.ndarray) -> None:
        p = self.params
        M_A, am = override_added_mass(M_A_nominal, p.coefficients, p.source)
        zero = np.zeros(len(self.fin_inputs))

        def own(nu):
            return (-coriolis_added_mass(M_A, nu) @ nu + self._own_damping(nu, zero, None, 1.0)
                    + damping_wrench(coef, nu))
        self.coef, dm = override_damping(own, coef, p.coefficients, self.trim_speed,
                                         self.length)
        self.M_A = p.hydro.added_mass_scale * M_A
        self.overrides: dict[str, Override] = {**am, **dm}

    def _check(self, nu_r, delta) -> tuple[np.ndarray, np.ndarray]:
        nu_r = np.asarray(nu_r, dtype=float)
        if nu_r.shape != (6,):
            raise ValueError(f'nu_r must have shape (6,), got {nu_r.shape}')
        if delta is None:
            delta = np.zeros(len(self.fin_inputs))
        delta = np.asarray(delta, dtype=float)
        if delta.shape != (len(self.fin_inputs),):
            raise ValueError(f'delta must hold {len(self.fin_inputs)} fin inputs '
                             f'{self.fin_inputs}, got shape {delta.shape}')
        return nu_r, delta

    def C_A(self, nu_r: np.ndarray) -> np.ndarray:
        """Added-mass Coriolis-centripetal matrix C_A(nu_r), (6, 6)."""
        return coriolis_added_mass(self.M_A, np.asarray(nu_r, dtype=float))

    def damping(self, nu_r, delta=None, f=None, wet: float = 1.0) -> np.ndarray:
        """Damping and lift (C_A excluded) with the coefficient terms, times drag_scale, (6,).

        At the free surface, f (n_strips,) are the strips' submerged fractions and wet the
        hull's submerged volume fraction (FreeSurface.state); the coefficient terms do not
        change at the surface. Defaults: fully submerged.
        """
        nu_r, delta = self._check(nu_r, delta)
        return self.drag_scale * (self._own_damping(nu_r, delta, f, wet)
                                  + damping_wrench(self.coef, nu_r))

    def wrench(self, nu_r, delta=None, f=None, wet: float = 1.0) -> np.ndarray:
        """-C_A(nu_r) nu_r + damping + lift + fins, (6,): all but -M_A nu_dot."""
        nu_r, delta = self._check(nu_r, delta)
        return -self.C_A(nu_r) @ nu_r + self.damping(nu_r, delta, f, wet)

    def wrench_fast(self, nu_r, delta=None) -> np.ndarray:
        """`wrench` (fully submerged) through the numba kernels."""
        nu_r, delta = self._check(nu_r, delta)
        out = hydro_wrench_nb(nu_r, delta, self.M_A, self.drag_scale, self.packed)
        damping_wrench_add_nb(self.coef, nu_r, self.drag_scale, out)
        return out


class HydroModel(WaterModel):
    """The water's forces on one hull vehicle, built once from its parameters.

    .M_A (6, 6) added mass; .wrench(nu_r, delta) -> (6,) = -C_A(nu_r) nu_r + damping + lift +
    fins, in body FLU about the CB (N, N m); the -M_A nu_dot term is not included.
    `delta` holds the fin deflection inputs (rad) in the order of .fin_inputs.
    """
    kind = 'hull'

    def __new__(cls, params: VehicleParams, trim_speed: float | None = None):
        # a lumped vehicle's HydroModel(params) is its LumpedModel (the same interface), so
        # code written for hull vehicles runs unchanged; water_model() says it explicitly
        if params.lumped is not None:
            from lancelet_ros.model.lumped import LumpedModel
            return LumpedModel(params, trim_speed)
        return super().__new__(cls)

    def __init__(self, params: VehicleParams, trim_speed: float | None = None):
        self.params = params
        self.geometry = HullGeometry(params.hull)
        self.coefficients: Coefficients = empirical_coefficients(params, self.geometry,
                                                                 trim_speed)
        self.trim_speed = self.coefficients.trim_speed
        self.length = self.geometry.length
        self.added: AddedMass = added_mass(params, self.geometry)
        self.drag_scale = params.hydro.drag_scale
        thr = {t.name for t in params.thrusters}
        self.fin_inputs = [a for a in params.actuators if a not in thr]
        rho = params.fluid.density
        co = self.coefficients
        g = self.geometry
        st = g.strips()
        self.strip_x = st.x
        self.strip_k = 0.5 * rho * co.C_dc * 2.0 * st.R * st.dx        # kg/m per strip
        self.surface = FreeSurface(st, rho, params.fluid.gravity)
        self.k_axial = -co.X_uu_hull                                   # kg/m
        self.k_lift = 0.5 * rho * params.hull.d**2 * co.C_ydbeta       # kg/m
        self.K_pp = params.hydro.K_pp
        fins = [a for a in params.appendages if a.type == 'fin']
        geo = np.zeros((len(fins), 12))
        coef = np.zeros((len(fins), 7))
        for i, (f, cla) in enumerate(zip(fins, co.fin_C_Lalpha)):
            geo[i] = np.concatenate([f.position, f.span_axis, f.normal, fin_chord_axis(f)])
            idx = self.fin_inputs.index(f.actuator) if f.actuator else -1
            coef[i] = [0.5 * rho * f.area, cla, f.C_D90, f.C_D0, idx, f.deflection_sign,
                       f.max_deflection]
        self.fin_geometry, self.fin_coefficients = geo, coef
        scal = np.zeros(5)
        scal[[_S_KX, _S_KBL, _S_XCP, _S_XCPR, _S_KPP]] = (
            self.k_axial, self.k_lift, co.x_cp, co.x_cp_reverse, self.K_pp)
        # the kernel sums k_i |V_perp,i| with weights 1, x_i, x_i^2 (see hydro_wrench_into_nb)
        c = (self.strip_k, self.strip_k * st.x, self.strip_k * st.x**2)
        self.packed = (np.ascontiguousarray(self.strip_x), np.ascontiguousarray(np.stack(c)),
                       scal, np.ascontiguousarray(geo), np.ascontiguousarray(coef),
                       self.surface.packed)
        # M_A before scales.added_mass: the overrides replace entries of this one
        nominal = self.added.hull.M_A + sum(self.added.fins, np.zeros((6, 6)))
        self._finish(0.5 * (nominal + nominal.T), np.zeros(N_DAMPING))

    def _own_damping(self, nu_r, delta, f, wet) -> np.ndarray:
        return (self.crossflow(nu_r, f) + wet * (self.axial(nu_r) + self.body_lift(nu_r))
                + self.roll(nu_r) + self.fins(nu_r, delta))

    # ---- components (reference path) ---------------------------------------------------------

    def crossflow(self, nu_r: np.ndarray, f: np.ndarray | None = None) -> np.ndarray:
        """Hull strips' viscous crossflow wrench, unscaled, (6,); f: submerged fractions."""
        _u, v, w, _p, q, r = nu_r
        x = self.strip_x
        vy, vz = v + r * x, w - q * x                  # lateral velocity of each strip
        vp = np.hypot(vy, vz)
        k = self.strip_k if f is None else self.strip_k * f
        Fy, Fz = -k * vp * vy, -k * vp * vz
        # r_i x F_i with r_i = (x, 0, 0)
        return np.array([0.0, Fy.sum(), Fz.sum(), 0.0, -(x * Fz).sum(), (x * Fy).sum()])

    def axial(self, nu_r: np.ndarray) -> np.ndarray:
        """Hull axial drag (skin friction + form), unscaled, (6,)."""
        return np.array([-self.k_axial * nu_r[0] * abs(nu_r[0]), 0, 0, 0, 0, 0])

    def body_lift(self, nu_r: np.ndarray) -> np.ndarray:
        """Viscous body lift at the centre of pressure, unscaled, (6,)."""
        u, v, w, _p, q, r = nu_r
        co = self.coefficients
        x = co.x_cp if u >= 0.0 else co.x_cp_reverse   # F = 0 at u = 0: the switch is smooth
        vy, vz = v + r * x, w - q * x
        Fy, Fz = -self.k_lift * abs(u) * vy, -self.k_lift * abs(u) * vz
        return np.array([0.0, Fy, Fz, 0.0, -x * Fz, x * Fy])

    def roll(self, nu_r: np.ndarray) -> np.ndarray:
        """Hull roll damping K_pp p|p|, unscaled, (6,)."""
        return np.array([0, 0, 0, self.K_pp * nu_r[3] * abs(nu_r[3]), 0, 0])

    def fin_axes(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deflected normals and chord axes of every fin, (F, 3) each."""
        geo, coef = self.fin_geometry, self.fin_coefficients
        s, n, c = geo[:, 3:6], geo[:, 6:9], geo[:, 9:12]
        idx = coef[:, _C_IDX].astype(int)
        d = np.where(idx >= 0, delta[np.maximum(idx, 0)] if len(delta) else 0.0, 0.0)
        lim = coef[:, _C_MAX]
        d = np.where(lim > 0.0, np.clip(d, -lim, lim), d) * coef[:, _C_SIGN]
        cd, sd = np.cos(d)[:, None], np.sin(d)[:, None]
        # rotation about the span axis s (Rodrigues; n and c are perpendicular to s)
        return n * cd + np.cross(s, n) * sd, c * cd + np.cross(s, c) * sd

    def fins(self, nu_r: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """All fins' wrench, unscaled, (6,)."""
        if len(self.fin_geometry) == 0:
            return np.zeros(6)
        geo, coef = self.fin_geometry, self.fin_coefficients
        pos = geo[:, 0:3]
        n, c = self.fin_axes(delta)
        V = nu_r[:3] + np.cross(nu_r[3:], pos)         # local velocity at each fin
        Vn, Vc = np.sum(V * n, axis=1), np.sum(V * c, axis=1)
        qS, cla, cd90, cd0 = (coef[:, k] for k in (_C_QS, _C_CLA, _C_D90, _C_D0))
        F = (-qS * (cla * np.abs(Vc) + cd90 * np.abs(Vn)) * Vn)[:, None] * n \
            - (qS * cd0 * np.abs(Vc) * Vc)[:, None] * c
        return np.concatenate([F.sum(axis=0), np.cross(pos, F).sum(axis=0)])


@numba.njit(cache=True, error_model='numpy')
def hydro_wrench_nb(nu_r, delta, M_A, drag_scale, packed):
    """HydroModel.wrench fully submerged without the coefficient terms (damping_wrench_add_nb),
    (6,) (allocating; kernels use the _into form).

    nu_r (6,), delta (n_fin_inputs,) rad, M_A (6, 6), drag_scale float,
    packed = HydroModel.packed.
    """
    out = np.empty(6)
    hydro_wrench_into_nb(nu_r, delta, M_A, drag_scale, packed, packed[0], 1.0, False, out)
    return out


@numba.njit(cache=True, error_model='numpy', fastmath=FASTMATH)
def hydro_wrench_into_nb(nu_r, delta, M_A, drag_scale, packed, f, wet, surfaced, out):
    """Numba kernel of HydroModel.wrench into out (6,): -C_A(nu_r) nu_r + drag_scale * damping.

    f (n_strips,) submerged fractions and wet (hull fraction) are used only when `surfaced`
    (else the hull is fully submerged: f = 1, wet = 1). Allocates nothing.
    """
    sx, sk, sc, fg, fc = packed[0], packed[1], packed[2], packed[3], packed[4]
    u, v, w, p, q, r = nu_r[0], nu_r[1], nu_r[2], nu_r[3], nu_r[4], nu_r[5]
    # -C_A nu = [p1 x omega; p1 x v + p2 x omega], p1 = A11 v + A12 w, p2 = A21 v + A22 w
    a0 = (M_A[0, 0] * u + M_A[0, 1] * v + M_A[0, 2] * w + M_A[0, 3] * p + M_A[0, 4] * q
          + M_A[0, 5] * r)
    a1 = (M_A[1, 0] * u + M_A[1, 1] * v + M_A[1, 2] * w + M_A[1, 3] * p + M_A[1, 4] * q
          + M_A[1, 5] * r)
    a2 = (M_A[2, 0] * u + M_A[2, 1] * v + M_A[2, 2] * w + M_A[2, 3] * p + M_A[2, 4] * q
          + M_A[2, 5] * r)
    a3 = (M_A[3, 0] * u + M_A[3, 1] * v + M_A[3, 2] * w + M_A[3, 3] * p + M_A[3, 4] * q
          + M_A[3, 5] * r)
    a4 = (M_A[4, 0] * u + M_A[4, 1] * v + M_A[4, 2] * w + M_A[4, 3] * p + M_A[4, 4] * q
          + M_A[4, 5] * r)
    a5 = (M_A[5, 0] * u + M_A[5, 1] * v + M_A[5, 2] * w + M_A[5, 3] * p + M_A[5, 4] * q
          + M_A[5, 5] * r)
    # hull crossflow: F_i = -k_i |V_i| V_i with V_i = (v + r x_i, w - q x_i), so the wrench
    # needs only S_m = sum k_i x_i^m |V_i| (m = 0, 1, 2): Y = -(v S0 + r S1),
    # Z = -(w S0 - q S1), M = w S1 - q S2, N = -(v S1 + r S2)
    S0 = 0.0
    S1 = 0.0
    S2 = 0.0
    n_strip = sx.shape[0]
    if surfaced:
        for i in range(n_strip):
            x = sx[i]
            vy = v + r * x
            vz = w - q * x
            s = f[i] * np.sqrt(vy * vy + vz * vz)
            S0 += sk[0, i] * s
            S1 += sk[1, i] * s
            S2 += sk[2, i] * s
    else:
        for i in range(n_strip):
            x = sx[i]
            vy = v + r * x
            vz = w - q * x
            s = np.sqrt(vy * vy + vz * vz)
            S0 += sk[0, i] * s
            S1 += sk[1, i] * s
            S2 += sk[2, i] * s
    Y = -(v * S0 + r * S1)
    Z = -(w * S0 - q * S1)
    M = w * S1 - q * S2
    N = -(v * S1 + r * S2)
    hull = wet if surfaced else 1.0
    X = -hull * sc[0] * u * abs(u)
    x = sc[2] if u >= 0.0 else sc[3]
    vy = v + r * x
    vz = w - q * x
    k = hull * sc[1] * abs(u)
    Y -= k * vy
    Z -= k * vz
    M += x * k * vz
    N -= x * k * vy
    K = sc[4] * p * abs(p)
    for i in range(fg.shape[0]):
        px, py, pz = fg[i, 0], fg[i, 1], fg[i, 2]
        s0, s1, s2 = fg[i, 3], fg[i, 4], fg[i, 5]
        n0, n1, n2 = fg[i, 6], fg[i, 7], fg[i, 8]
        c0, c1, c2 = fg[i, 9], fg[i, 10], fg[i, 11]
        idx = int(fc[i, 4])
        if idx >= 0:
            d = delta[idx]
            lim = fc[i, 6]
            if lim > 0.0:
                d = min(max(d, -lim), lim)
            d *= fc[i, 5]
            cd = math.cos(d)
            sd = math.sin(d)
            # rotate n and c about s: x cos d + (s x x) sin d
            m0 = n0 * cd + (s1 * n2 - s2 * n1) * sd
            m1 = n1 * cd + (s2 * n0 - s0 * n2) * sd
            m2 = n2 * cd + (s0 * n1 - s1 * n0) * sd
            e0 = c0 * cd + (s1 * c2 - s2 * c1) * sd
            e1 = c1 * cd + (s2 * c0 - s0 * c2) * sd
            e2 = c2 * cd + (s0 * c1 - s1 * c0) * sd
            n0, n1, n2, c0, c1, c2 = m0, m1, m2, e0, e1, e2
        V0 = u + q * pz - r * py
        V1 = v + r * px - p * pz
        V2 = w + p * py - q * px
        Vn = V0 * n0 + V1 * n1 + V2 * n2
        Vc = V0 * c0 + V1 * c1 + V2 * c2
        qS = fc[i, 0]
        kn = -qS * (fc[i, 1] * abs(Vc) + fc[i, 2] * abs(Vn)) * Vn
        kc = -qS * fc[i, 3] * abs(Vc) * Vc
        F0 = kn * n0 + kc * c0
        F1 = kn * n1 + kc * c1
        F2 = kn * n2 + kc * c2
        X += F0
        Y += F1
        Z += F2
        K += py * F2 - pz * F1
        M += pz * F0 - px * F2
        N += px * F1 - py * F0
    out[0] = a1 * r - a2 * q + drag_scale * X
    out[1] = a2 * p - a0 * r + drag_scale * Y
    out[2] = a0 * q - a1 * p + drag_scale * Z
    out[3] = a1 * w - a2 * v + a4 * r - a5 * q + drag_scale * K
    out[4] = a2 * u - a0 * w + a5 * p - a3 * r + drag_scale * M
    out[5] = a0 * v - a1 * u + a3 * q - a4 * p + drag_scale * N


@numba.njit(cache=True, error_model='numpy', fastmath=FASTMATH)
def surface_nb(z, up0, up1, up2, nu_r, surf, f):
    """The free surface in one pass over the strips (FreeSurface.state and .radiation).

    z: CB height (m, ENU); up = R^T e_z; surf = FreeSurface.packed. Fills f (n,) with the
    submerged fractions and returns (surfaced, wet, arm, Fs, Fx): arm = -sum w_i (1 - f_i) l_i
    (m; the buoyancy moment is B arm e_x x up), Fs and Fx the radiation force along up and its
    first moment sum x_i F_i. (False, 1, 0, 0, 0) and f untouched when fully submerged.
    """
    if z <= surf[7, 0]:
        return False, 1.0, 0.0, 0.0, 0.0
    u, v, w, q, r = nu_r[0], nu_r[1], nu_r[2], nu_r[4], nu_r[5]
    ux2 = up0 * up0
    dry = 0.0
    arm = 0.0
    Fs = 0.0
    Fx = 0.0
    for i in range(surf.shape[1]):
        x = surf[0, i]
        a = np.sqrt(surf[1, i] * (1.0 - ux2) + surf[2, i] * ux2)
        t = min(max(-(z + up0 * x) / a, -1.0), 1.0)
        s2 = 1.0 - t * t
        fi = 0.5 + (math.asin(t) + t * np.sqrt(s2)) / math.pi
        f[i] = fi
        g = surf[3, i] * (1.0 - fi)
        dry += g
        arm -= g * surf[4, i]
        b = surf[6, i] * np.sqrt(2.0 * a) * surf[5, i] * s2 / a
        F = -b * (up0 * u + up1 * (v + r * x) + up2 * (w - q * x))
        Fs += F
        Fx += F * x
    return True, 1.0 - dry, arm, Fs, Fx


@numba.njit(cache=True, error_model='numpy')
def damping_wrench_add_nb(c, nu_r, scale, out):
    """out (6,) += scale * damping_wrench(c, nu_r): the same sum written out (order DAMPING)."""
    u, v, w, p, q, r = nu_r[0], nu_r[1], nu_r[2], nu_r[3], nu_r[4], nu_r[5]
    au = abs(u)
    out[0] += scale * (c[0] * u + c[10] * u * au)
    out[1] += scale * (c[1] * v + c[6] * r + c[11] * v * abs(v) + c[16] * r * abs(r)
                       + au * (c[20] * v + c[24] * r))
    out[2] += scale * (c[2] * w + c[7] * q + c[12] * w * abs(w) + c[17] * q * abs(q)
                       + au * (c[21] * w + c[25] * q))
    out[3] += scale * (c[3] * p + c[13] * p * abs(p))
    out[4] += scale * (c[4] * q + c[8] * w + c[14] * q * abs(q) + c[18] * w * abs(w)
                       + au * (c[22] * w + c[26] * q))
    out[5] += scale * (c[5] * r + c[9] * v + c[15] * r * abs(r) + c[19] * v * abs(v)
                       + au * (c[23] * v + c[27] * r))


def surge_mass_and_drag(params: VehicleParams, speed: float = 0.5) -> tuple[float, float]:
    """The surge equation m u_dot = X - c u |u| of the vehicle's model: (m, c) with
    m = m - X_udot (kg) and c = -X(u) / u^2 at `speed` (m/s; kg/m, at least 0), the water's
    whole surge force at that speed (a lumped vehicle's model included)."""
    hydro = HydroModel(params)
    mass = float(params.mass.m + hydro.M_A[0, 0])
    drag = -float(hydro.wrench(np.array([speed, 0.0, 0.0, 0.0, 0.0, 0.0]))[0]) / speed ** 2
    return mass, max(drag, 0.0)
