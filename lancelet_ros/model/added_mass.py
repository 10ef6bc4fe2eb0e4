"""Added mass M_A of a Myring hull with fins (thesis 2.4), and the Coriolis-like C_A(nu).

Hull: transverse terms by plane sections (strip theory), section added mass rho pi R^2 with
weights 1, x, x^2 about the CB, times an elongation correction for finite l/d; axial term
from the prolate spheroid of the hull's length and diameter (Lamb's k1, see
equivalent_spheroid). Fins: their own section terms, added by component composition (2.4.3,
method 2). Body FLU, origin at the CB, SI units.

Signs (FLU and FRD alike): a point at body x moves sideways with v + x r and vertically with
w - x q (omega x r), so the strip kinetic energy 1/2 integral m'(v + x r)^2 + m'(w - x q)^2 gives
M_A[v, r] = +integral x m' dx and M_A[w, q] = -integral x m' dx.  In Prestero's notation
(added mass as negative derivatives, M_A = -[X_udot ...]) Y_rdot = N_vdot = -integral x m' and
Z_qdot = M_wdot = +integral x m': Y_rdot = -Z_qdot.  FRD -> FLU (180 degrees about x) flips
v, w, q, r and Y, Z, M, N together, so every one of these keeps its sign (DESIGN.md 2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.params import Appendage, VehicleParams


def skew(a: np.ndarray) -> np.ndarray:
    """Cross-product matrix S(a), S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def lamb_factors(A: float, b: float) -> tuple[float, float, float]:
    """Lamb's k1 (axial), k2 (transverse), k' (rotation) of a prolate spheroid, semi-axes A >= b.

    Appendix A formulas; the sphere limit (A = b) is 1/2, 1/2, 0.
    """
    if not (A > 0 and b > 0):
        raise ValueError(f'spheroid semi-axes must be > 0, got A={A!r}, b={b!r}')
    if b > A:
        raise ValueError(f'prolate spheroid needs A >= b, got A={A!r}, b={b!r}')
    e = math.sqrt(1.0 - (b / A) ** 2)
    if e < 1e-4:
        return 0.5, 0.5, 0.0
    L = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e**2) / e**3 * (0.5 * L - e)
    beta0 = 1.0 / e**2 - (1.0 - e**2) / (2.0 * e**3) * L
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    kp = e**4 * (beta0 - alpha0) / ((2.0 - e**2) * (2.0 * e**2 - (2.0 - e**2) * (beta0 - alpha0)))
    return k1, k2, kp


def equivalent_spheroid(geom: HullGeometry, match: str = 'diameter') -> tuple[float, float]:
    """Semi-axes (A, b) of the equivalent prolate spheroid, m: the hull's length and either its
    diameter (`match='diameter'`, same fineness l/d: Prestero's and Blevins' choice, used here)
    or its volume (`match='volume'`, the alternative DESIGN.md names; docs/model.md compares).
    """
    A = 0.5 * geom.length
    if match == 'diameter':
        b = 0.5 * geom.hull.d
    elif match == 'volume':
        b = math.sqrt(3.0 * geom.volume / (4.0 * math.pi * A))
    else:
        raise ValueError(f"spheroid match must be 'diameter' or 'volume', got {match!r}")
    return A, min(b, A)


def elongation_correction(geom: HullGeometry, method: str) -> tuple[float, float]:
    """Correction ratios (translation, rotation) applied to strip theory, 2.4.3.

    Strip theory over a prolate spheroid gives m_s for sway and m_s A^2 / 5 for yaw, where
    Lamb's exact values are k2 m_s and k' m_s (A^2 + b^2) / 5: so the ratios are k2 and
    k' (1 + b^2/A^2) of the spheroid with the hull's fineness l/d (a function of l/d only,
    as Pabst's factor is).  'pabst' (the thesis's experimental factor by
    l/d) is not tabulated in any source we hold: it uses this documented alternative too.
    'none' gives the uncorrected strip theory.
    """
    if method == 'none':
        return 1.0, 1.0
    if method not in ('lamb', 'pabst'):
        raise ValueError(f'elongation_correction must be pabst, lamb or none, got {method!r}')
    A, b = equivalent_spheroid(geom)
    _, k2, kp = lamb_factors(A, b)
    return k2, kp * (1.0 + (b / A) ** 2)


@dataclass(frozen=True)
class HullAddedMass:
    """Strip-theory integrals of the hull and the corrected hull matrix."""
    m0: float          # integral rho pi R^2 dx, kg
    m1: float          # integral x rho pi R^2 dx, kg m
    m2: float          # integral x^2 rho pi R^2 dx, kg m^2
    c_trans: float     # elongation correction, translation
    c_rot: float       # elongation correction, rotation about the added-mass centroid
    X_udot: float      # -k1 m_s of the spheroid of the hull's length and diameter, kg
    X_udot_volume: float   # the same with the spheroid of the hull's length and volume, kg
    M_A: np.ndarray    # (6, 6) hull only, corrected
    M_A_uncorrected: np.ndarray


def hull_added_mass(geom: HullGeometry, rho: float, method: str = 'lamb') -> HullAddedMass:
    """Hull M_A by strip theory with the elongation correction and Lamb's axial term."""
    def sec(x, R):
        return rho * math.pi * R**2
    m0 = geom.integrate(sec)
    m1 = geom.integrate(lambda x, R: x * sec(x, R))
    m2 = geom.integrate(lambda x, R: x**2 * sec(x, R))
    # axial: Lamb's k1 times the spheroid's mass (Prestero 2001 and Blevins use the spheroid
    # of the hull's length and diameter; the same-volume one is reported beside it)
    X_udot, X_udot_volume = (
        -lamb_factors(A, b)[0] * 4.0 / 3.0 * math.pi * rho * A * b**2
        for A, b in (equivalent_spheroid(geom, 'diameter'), equivalent_spheroid(geom, 'volume')))
    c_t, c_r = elongation_correction(geom, method)

    def assemble(ct: float, cr: float) -> np.ndarray:
        # correct the rotation about the added-mass centroid x_a = m1/m0, then move it to the
        # CB with the (corrected) translational mass: keeps the matrix positive definite
        x_a = m1 / m0
        I_c = m2 - m0 * x_a**2
        M0, M1, M2 = ct * m0, ct * m1, cr * I_c + ct * m0 * x_a**2
        M = np.zeros((6, 6))
        M[0, 0] = -X_udot
        M[1, 1] = M[2, 2] = M0
        M[1, 5] = M[5, 1] = M1          # v_local = v + x r
        M[2, 4] = M[4, 2] = -M1         # w_local = w - x q
        M[4, 4] = M[5, 5] = M2
        return M

    return HullAddedMass(m0, m1, m2, c_t, c_r, X_udot, X_udot_volume, assemble(c_t, c_r),
                         assemble(1.0, 1.0))


def fin_root_radius(geom: HullGeometry, fin: Appendage) -> float:
    """Hull radius at the fin's axial position, m (the fin's root)."""
    return float(geom.radius(np.array([fin.position[0]]))[0])


def fin_added_mass(geom: HullGeometry, fin: Appendage, rho: float) -> np.ndarray:
    """(6, 6) added mass of one fin on the hull, rank one (positive semi-definite).

    Translation along the fin normal: half the increment of a wing-body section over the bare
    body, rho pi (s^2 - R^2 + R^4/s^2) - rho pi R^2 with tip radius s = R + span (slender-body
    cruciform section; Prestero 2001 uses the same section), times the chord.  It acts at the
    fin's centre with lever r x n for pitch and yaw.  Roll: a quarter of Blevins' cruciform
    rotational added mass (2/pi) rho s^4 per unit chord, put into the same rank-one vector so
    the fin's sway-roll coupling keeps the matrix semi-definite.
    """
    R = fin_root_radius(geom, fin)
    s = R + fin.span
    chord = fin.area / fin.span
    m_f = 0.5 * rho * math.pi * (s**2 - 2.0 * R**2 + R**4 / s**2) * chord
    I_roll = 0.25 * (2.0 / math.pi) * rho * s**4 * chord
    n = fin.normal
    lever = np.cross(fin.position, n)
    g = np.concatenate([n, lever])
    sign = 1.0 if lever[0] >= 0.0 else -1.0
    g[3] = sign * math.sqrt(I_roll / m_f)
    return m_f * np.outer(g, g)


@dataclass(frozen=True)
class AddedMass:
    """The vehicle's M_A and its parts."""
    M_A: np.ndarray                 # (6, 6), corrected, fins included, scale applied
    M_A_uncorrected: np.ndarray     # (6, 6), no elongation correction, fins included, scaled
    hull: HullAddedMass
    fins: tuple[np.ndarray, ...]    # (6, 6) each, unscaled
    scale: float


def added_mass(params: VehicleParams, geom: HullGeometry | None = None) -> AddedMass:
    """M_A of the vehicle (hull + fins), times hydro.added_mass_scale.

    Symmetric; positive definite with fins. A bare body of revolution has no roll added mass
    in ideal flow, so without appendages M_A is semi-definite (M_RB + M_A stays definite).
    """
    geom = HullGeometry(params.hull) if geom is None else geom
    rho = params.fluid.density
    hull = hull_added_mass(geom, rho, params.hydro.elongation_correction)
    fins = tuple(fin_added_mass(geom, a, rho) for a in params.appendages if a.type == 'fin')
    extra = sum(fins, np.zeros((6, 6)))
    k = params.hydro.added_mass_scale
    M_A = k * (hull.M_A + extra)
    M_u = k * (hull.M_A_uncorrected + extra)
    return AddedMass(M_A=0.5 * (M_A + M_A.T), M_A_uncorrected=0.5 * (M_u + M_u.T), hull=hull,
                     fins=fins, scale=k)


def coriolis_added_mass(M_A: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
    """C_A(nu_r), Fossen's skew-symmetric form (2011, eq. 6.43), velocity-independent M_A.

    With p1 = A11 v + A12 w and p2 = A21 v + A22 w:
    C_A = [[0, -S(p1)], [-S(p1), -S(p2)]], so nu . C_A nu = 0 (no work).
    """
    v, w = nu_r[:3], nu_r[3:]
    p1 = M_A[:3, :3] @ v + M_A[:3, 3:] @ w
    p2 = M_A[3:, :3] @ v + M_A[3:, 3:] @ w
    C = np.zeros((6, 6))
    C[:3, 3:] = -skew(p1)
    C[3:, :3] = -skew(p1)
    C[3:, 3:] = -skew(p2)
    return C
